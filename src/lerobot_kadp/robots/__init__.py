"""LeRobot robot types of this plugin, one folder per device with its config beside it."""
