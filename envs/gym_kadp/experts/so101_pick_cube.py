"""Expert for SO101PickCube-v0: jaws pointing down across the cube, close, lift, hold.

The SO-101 has five arm joints; pointing the gripper straight down is reachable
anywhere in the task's square (the pan turns the arm's plane, the roll the jaws), up to
about 7 cm above the table, where the wrist meets its limit: the pre-grasp and the lift
stay below that. The plan is made in radians and gripper commands, then sent in the
env's SO-101 convention (degrees, gripper 0-100), as a teleoperator's recording would be.
"""

from __future__ import annotations

import numpy as np

from gym_kadp.experts.base import ScriptedExpert
from gym_kadp.experts.pick_and_lift import PickAndLiftTiming, pick_and_lift
from gym_kadp.experts.planner import ArmPlanner
from gym_kadp.tasks.so101_pick_cube import CUBE_HALF_SIZE

SITE = "gripperframe"
"""The model's gripper frame: at the fixed jaw's pad, x out of the gripper, z from the
fixed jaw towards the moving one."""
PAD_FROM_SITE = np.array([0.00115, 0.0, 0.0009])
"""The fixed pad's centre from the site, in (closing direction, -, up) with the gripper down."""
PAD_HALF_THICKNESS = 0.00525
GAP = 0.004
"""Clearance between the fixed pad and the cube before closing; the moving jaw pushes the
cube across it."""
PREGRASP_HEIGHT = 0.065
LIFT_TO = 0.075
CLOSING_DIRECTION = np.array([1.0, 0.0, 0.0])
TIMING = PickAndLiftTiming(approach_seconds=1.0, descent_seconds=1.0, settle_steps=2, close_steps=8, lift_seconds=1.2)


def down_rotation(closing: np.ndarray) -> np.ndarray:
    """The site's orientation with the gripper pointing down and the jaws closing along ``closing``."""
    x = np.array([0.0, 0.0, -1.0])
    z = closing / np.linalg.norm(closing)
    return np.column_stack([x, np.cross(z, x), z])


class SO101PickCubeExpert(ScriptedExpert):
    revision = 2  # 2: recorded with the jaw at the follower's holding torque (gym_kadp.so101_base)

    def __init__(self, planner: ArmPlanner | None = None) -> None:
        super().__init__(planner or ArmPlanner("so101", end_effector_site=SITE))

    def reset(self, env) -> None:
        super().reset(env)
        task = env.unwrapped
        self._actions = task.convention_action(self._actions[:, :-1], self._actions[:, -1])

    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        cube = env.cube_position
        closing = CLOSING_DIRECTION
        offset = PAD_FROM_SITE[0] * closing + np.array([0.0, 0.0, PAD_FROM_SITE[2]])
        pad = cube - (CUBE_HALF_SIZE + PAD_HALF_THICKNESS + GAP) * closing
        grasp = np.array([pad[0], pad[1], CUBE_HALF_SIZE + 0.002]) - offset
        above = np.array([grasp[0], grasp[1], PREGRASP_HEIGHT])
        lift = np.array([grasp[0], grasp[1], LIFT_TO])
        return pick_and_lift(self.planner, env.joint_positions, above, grasp, lift, down_rotation(closing), TIMING)
