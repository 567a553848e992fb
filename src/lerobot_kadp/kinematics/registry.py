"""Names of the arms and node sets the project knows, and lookup with clear errors."""

from __future__ import annotations

from lerobot_kadp.kinematics.description import END_EFFECTOR_NODE_SET, NodeSpec, RobotDescription
from lerobot_kadp.kinematics.panda import PANDA, PANDA_KITCHEN
from lerobot_kadp.kinematics.so101 import SO101

_ROBOTS: dict[str, RobotDescription] = {robot.name: robot for robot in (PANDA, PANDA_KITCHEN, SO101)}
_BUILT_IN = frozenset(_ROBOTS)


def register_description(description: RobotDescription) -> None:
    """Make ``description`` known by its name, e.g. one read from a JSON file or a checkpoint.

    Registering the same description again is a no-op; another description under a name
    already taken is refused (a built-in arm, or a second arm of the same name), because
    every lookup by name would silently change meaning.
    """
    known = _ROBOTS.get(description.name)
    if known is not None and known != description:
        origin = "a built-in robot" if description.name in _BUILT_IN else "another description"
        raise ValueError(
            f"Robot name {description.name!r} is already taken by {origin}; give the new description another name"
        )
    _ROBOTS[description.name] = description


def known_robots() -> list[str]:
    return sorted(_ROBOTS)


def robot_for_dataset_type(robot_type: str | None) -> str | None:
    """The known arm a dataset's ``robot_type`` names, or None.

    A recording names its arm by the description's name (``panda_kitchen``) or, for an arm
    with a LeRobot joint convention, by LeRobot's robot type (the SO-101's ``so101_follower``).
    """
    if not robot_type:
        return None
    if robot_type in _ROBOTS:
        return robot_type
    for name, description in _ROBOTS.items():
        if description.convention is not None and description.convention.robot_type == robot_type:
            return name
    return None


def known_node_sets(robot: str) -> list[str]:
    return sorted(get_description(robot).node_sets)


def get_description(robot: str) -> RobotDescription:
    """The description registered under ``robot``; ValueError lists the known ones."""
    try:
        return _ROBOTS[robot]
    except KeyError:
        raise ValueError(f"Unknown robot {robot!r}; known robots: {known_robots()}") from None


def get_node_set(robot: str, nodes: str) -> tuple[NodeSpec, ...]:
    """The node set ``nodes`` of ``robot``; ValueError lists the known node sets.

    ``"end_effector"`` names the three points of the arm's gripper frame (see
    :class:`~lerobot_kadp.kinematics.description.EndEffectorFrame`).
    """
    description = get_description(robot)
    if nodes == END_EFFECTOR_NODE_SET:
        if description.end_effector is None:
            raise ValueError(f"Robot {robot!r} describes no end-effector frame")
        return description.end_effector.points()
    try:
        return description.node_sets[nodes]
    except KeyError:
        raise ValueError(
            f"Unknown node set {nodes!r} for robot {robot!r}; "
            f"known node sets: {known_node_sets(robot)}"
        ) from None
