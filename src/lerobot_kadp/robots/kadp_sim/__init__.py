"""``kadp_sim``: gym_kadp's simulated arm as a LeRobot robot (``--robot.type=kadp_sim``)."""
