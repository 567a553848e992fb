"""Settings of ``kadp_expert``: gym_kadp's scripted expert as a LeRobot teleoperator.

``lerobot-record`` only records what a teleoperator commands. ``--teleop.type=kadp_expert``
resolves to :class:`KADPExpertTeleopConfig` once the plugin is imported; LeRobot then builds
the teleoperator from the class of the same name without ``Config`` in
:mod:`lerobot_kadp.teleoperators.kadp_expert.kadp_expert`. Kept light (no gym_kadp, no MuJoCo), as every LeRobot
CLI imports it.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig

TELEOP_TYPE = "kadp_expert"


@TeleoperatorConfig.register_subclass(TELEOP_TYPE)
@dataclass(kw_only=True)
class KADPExpertTeleopConfig(TeleoperatorConfig):
    """The task's scripted expert, commanding a ``kadp_sim`` robot of the same program.

    The expert has no device of its own: it plans each episode from the simulation of the
    kadp_sim robot it drives (the task and the episode come from that robot), so it works
    only with ``--robot.type=kadp_sim`` in the same process.

    Attributes:
        robot_id: the ``--robot.id`` of the kadp_sim robot to drive; None (default) drives
            the only kadp_sim robot connected.
    """

    robot_id: str | None = None
