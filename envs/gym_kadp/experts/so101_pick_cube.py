"""Expert for SO101PickCube-v0: jaws pointing down across the cube, close, lift, hold.

The SO-101 has five arm joints; pointing the gripper straight down is reachable
anywhere in the task's square (the pan turns the arm's plane, the roll the jaws), up to
about 7 cm above the table, where the wrist meets its limit: the pre-grasp and the lift
stay below that. The plan is made in radians and gripper commands, then sent in the
env's SO-101 convention (degrees, gripper 0-100), as a teleoperator's recording would be.
"""

from __future__ import annotations

import numpy as np

from gym_kadp.experts.base import GRIPPER_CLOSE_COMMAND, GRIPPER_OPEN_COMMAND, ScriptedExpert, Segment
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


def down_rotation(closing: np.ndarray) -> np.ndarray:
    """The site's orientation with the gripper pointing down and the jaws closing along ``closing``."""
    x = np.array([0.0, 0.0, -1.0])
    z = closing / np.linalg.norm(closing)
    return np.column_stack([x, np.cross(z, x), z])


class SO101PickCubeExpert(ScriptedExpert):
    def __init__(self, planner: ArmPlanner | None = None) -> None:
        super().__init__(planner or ArmPlanner("so101", end_effector_site=SITE))

    def reset(self, env) -> None:
        super().reset(env)
        task = env.unwrapped
        self._actions = task.convention_action(self._actions[:, :-1], self._actions[:, -1])

    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        planner, plan = self.planner, Segment()
        cube = env.cube_position
        closing = CLOSING_DIRECTION
        rotation = down_rotation(closing)
        offset = PAD_FROM_SITE[0] * closing + np.array([0.0, 0.0, PAD_FROM_SITE[2]])
        pad = cube - (CUBE_HALF_SIZE + PAD_HALF_THICKNESS + GAP) * closing
        grasp = np.array([pad[0], pad[1], CUBE_HALF_SIZE + 0.002]) - offset
        home = env.joint_positions
        above = np.array([grasp[0], grasp[1], PREGRASP_HEIGHT])
        q_above = planner.solve_pose(above, rotation, home, posture=home)
        q = plan.add(planner.joint_move(home, q_above, minimum_seconds=1.0), GRIPPER_OPEN_COMMAND)
        q = plan.add(planner.linear_move(q, grasp, rotation, seconds=1.0, posture=q_above), GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 2, GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 8, GRIPPER_CLOSE_COMMAND)
        lift = np.array([grasp[0], grasp[1], LIFT_TO])
        q = plan.add(planner.linear_move(q, lift, rotation, seconds=1.2, posture=q_above), GRIPPER_CLOSE_COMMAND)
        plan.hold(q, 5, GRIPPER_CLOSE_COMMAND)
        return plan.arrays()
