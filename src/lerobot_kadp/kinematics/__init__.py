"""Kinematics core of KADP: robot descriptions, node sets, FK (torch), IK (mink), IK-MLP."""

from lerobot_kadp.kinematics.description import NodeSpec, RobotDescription
from lerobot_kadp.kinematics.ik import IKOptions, IKResult
from lerobot_kadp.kinematics.registry import known_node_sets, known_robots
from lerobot_kadp.kinematics.robot import RobotKinematics, load_robot

__all__ = [
    "IKOptions",
    "IKResult",
    "NodeSpec",
    "RobotDescription",
    "RobotKinematics",
    "known_node_sets",
    "known_robots",
    "load_robot",
]
