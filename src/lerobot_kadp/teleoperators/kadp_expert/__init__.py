"""``kadp_expert``: the task's scripted expert as a LeRobot teleoperator (``--teleop.type=kadp_expert``)."""
