"""``kadp_expert``: the task's scripted expert as the teleoperator of a ``kadp_sim`` robot.

``lerobot-record`` asks a teleoperator for every action it sends and records. A scripted
expert needs the true state of the simulation to plan, which a teleoperator is not given,
so this one reads it from the kadp_sim robot connected in the same process
(:func:`lerobot_kadp.robots.kadp_sim.connected.connected_robot`). The link is made on the first
:meth:`KADPExpertTeleop.get_action`, not in :meth:`~KADPExpertTeleop.connect`, because
lerobot-record connects the teleoperator before the robot.

The robot starts its next episode by itself when one ends (success or step limit); the
expert re-plans whenever the robot's episode (or, after a reconnection, its env) changes.
Actions are the expert's plan, unchanged: the robot's controller rate-limits and clamps
them to the joint limits, and lerobot-record stores the teleoperator's actions.
"""

from __future__ import annotations

import logging
from typing import Any

from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_kadp.teleoperators.kadp_expert.config_kadp_expert import KADPExpertTeleopConfig
from lerobot_kadp.robots.kadp_sim.config_kadp_sim import GRIPPER_ACTION_KEY, JOINT_KEYS
from lerobot_kadp.robots.kadp_sim.connected import connected_robot
from lerobot_kadp.robots.kadp_sim.kadp_sim import KADPSimRobot

logger = logging.getLogger(__name__)

ACTION_KEYS = (*JOINT_KEYS, GRIPPER_ACTION_KEY)


class KADPExpertTeleop(Teleoperator):
    """Commands a kadp_sim robot with its task's scripted expert, one planned step per call.

    Action: ``joint1.pos`` ... ``joint7.pos`` (absolute joint targets, radians) and
    ``gripper_close.pos`` (0 open, 1 closed): the kadp_sim robot's action features.
    """

    config_class = KADPExpertTeleopConfig
    name = "kadp_expert"

    def __init__(self, config: KADPExpertTeleopConfig) -> None:
        super().__init__(config)
        self.config = config
        self._connected = False
        self._robot: KADPSimRobot | None = None  # the robot followed, found on the first get_action
        self._expert: Any = None  # gym_kadp's ScriptedExpert for the robot's task
        self._planned_for: tuple[int, int] | None = None  # (id of the env, episode) planned
        self._last_action: dict[str, float] | None = None

    @property
    def action_features(self) -> dict[str, type]:
        return {key: float for key in ACTION_KEYS}

    @property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True  # a script has nothing to calibrate

    def calibrate(self) -> None:
        """Nothing to calibrate."""

    def configure(self) -> None:
        """Nothing to configure."""

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        """Ready to command; the robot is looked up on the first action (it may connect later)."""
        self._connected = True

    @check_if_not_connected
    def disconnect(self) -> None:
        self._connected = False
        self._robot = self._expert = self._planned_for = self._last_action = None

    def _follow(self) -> KADPSimRobot:
        """The kadp_sim robot to command: the one found before while it stays connected."""
        if self._robot is None or not self._robot.is_connected:
            try:
                robot = connected_robot(self.config.robot_id)
            except LookupError as error:
                raise RuntimeError(f"{self.name} cannot act: {error}") from None
            if self._robot is None or robot.config.task != self._robot.config.task:
                from gym_kadp.experts.registry import make_expert

                self._expert = make_expert(robot.config.task)
            self._robot, self._planned_for = robot, None
        return self._robot

    @check_if_not_connected
    def get_action(self) -> dict[str, float]:
        robot = self._follow()
        if robot.finished and self._last_action is not None:
            return dict(self._last_action)  # the robot holds still; nothing left to plan
        episode = (id(robot.env), robot.episode)
        if episode != self._planned_for:
            if robot.episode_step:
                logger.warning(
                    f"{self.name}: planning episode {robot.episode} after {robot.episode_step} step(s) of it; "
                    "the plan starts from the current state, not the episode's initial one"
                )
            self._expert.reset(robot.env)
            self._planned_for = episode
        action = self._expert.act({})  # the scene tasks' experts replay their plan: no observation read
        self._last_action = {key: float(value) for key, value in zip(ACTION_KEYS, action)}
        return dict(self._last_action)

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        """A script takes no feedback."""
