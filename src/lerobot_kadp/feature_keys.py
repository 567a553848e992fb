"""Names of the dataset and batch features this project adds to LeRobot's.

LeRobot's own keys (``observation.state``, ``observation.images.<camera>``, ``action``)
come from :mod:`lerobot.utils.constants`; this module has none of LeRobot's imports so the
kinematics core, the simulator and the policy can all read it.
"""

POINTCLOUD_KEY = "observation.pointcloud"
"""The point cloud, ``(N, 3)`` float32 per frame, in the robot's base frame (metres)."""
