"""The LeRobot env type ``kadp`` (``--env.type=kadp``): the gym_kadp suite in lerobot-train and lerobot-eval."""
