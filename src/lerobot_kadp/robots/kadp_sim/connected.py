"""The kadp_sim robots connected in this process: how the ``kadp_expert`` teleoperator finds its env.

LeRobot hands a teleoperator nothing of the robot it drives; a ``kadp_expert`` plans on the
simulation of a ``kadp_sim`` robot of the same program, which it looks up here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lerobot_kadp.robots.kadp_sim.kadp_sim import KADPSimRobot

CONNECTED: list[KADPSimRobot] = []
"""kadp_sim robots connected in this process, in connection order: the in-process link
through which the ``kadp_expert`` teleoperator finds the env it plans on (LeRobot hands a
teleoperator nothing of the robot it drives)."""


def connected_robot(robot_id: str | None = None) -> KADPSimRobot:
    """The connected kadp_sim robot of this process with ``--robot.id`` ``robot_id``.

    None accepts any id, as long as only one robot is connected. LookupError says what is
    connected when there is no such robot or several.
    """
    found = [robot for robot in CONNECTED if robot_id is None or robot.id == robot_id]
    if len(found) == 1:
        return found[0]
    connected = [robot.id for robot in CONNECTED]
    if not found:
        wanted = "a kadp_sim robot" if robot_id is None else f"a kadp_sim robot with id {robot_id!r}"
        raise LookupError(
            f"{wanted} must be connected in this process; connected kadp_sim ids: {connected}. The kadp_expert "
            "teleoperator plans on the simulation of a kadp_sim robot (--robot.type=kadp_sim) in the same program."
        )
    raise LookupError(f"several kadp_sim robots are connected (ids {connected}); give the teleoperator a robot_id")
