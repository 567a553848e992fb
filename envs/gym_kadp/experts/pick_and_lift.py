"""The pick-and-lift plan both cube experts follow (Panda and SO-101), each with its own poses and timing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gym_kadp.experts.base import GRIPPER_CLOSE_COMMAND, GRIPPER_OPEN_COMMAND, Segment
from gym_kadp.experts.planner import ArmPlanner


@dataclass(frozen=True)
class PickAndLiftTiming:
    """How long each phase takes (seconds of motion, or control steps at rest)."""

    approach_seconds: float
    descent_seconds: float
    settle_steps: int
    close_steps: int
    lift_seconds: float
    hold_steps: int = 5


def pick_and_lift(
    planner: ArmPlanner,
    home: np.ndarray,
    above: np.ndarray,
    grasp: np.ndarray,
    lift: np.ndarray,
    rotation: np.ndarray,
    timing: PickAndLiftTiming,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint targets and gripper commands: from ``home`` to the pre-grasp ``above`` (a joint
    move), straight down to ``grasp``, settle and close, straight up to ``lift``, hold.

    Positions are the end-effector site's in the base frame (metres), all at ``rotation``;
    the straight moves keep the pre-grasp's posture as the IK's regulariser.
    """
    plan = Segment()
    q_above = planner.solve_pose(above, rotation, home, posture=home)
    q = plan.add(planner.joint_move(home, q_above, minimum_seconds=timing.approach_seconds), GRIPPER_OPEN_COMMAND)
    q = plan.add(planner.linear_move(q, grasp, rotation, seconds=timing.descent_seconds, posture=q_above),
                 GRIPPER_OPEN_COMMAND)
    q = plan.hold(q, timing.settle_steps, GRIPPER_OPEN_COMMAND)
    q = plan.hold(q, timing.close_steps, GRIPPER_CLOSE_COMMAND)
    q = plan.add(planner.linear_move(q, lift, rotation, seconds=timing.lift_seconds, posture=q_above),
                 GRIPPER_CLOSE_COMMAND)
    plan.hold(q, timing.hold_steps, GRIPPER_CLOSE_COMMAND)
    return plan.arrays()
