"""Expert for PickCube-v0: top-down grasp, fingers across the cube, lift and hold."""

from __future__ import annotations

import numpy as np

from gym_kadp.experts.base import GRIPPER_CLOSE_COMMAND, GRIPPER_OPEN_COMMAND, ScriptedExpert, Segment
from gym_kadp.experts.planner import top_down_rotation
from gym_kadp.tasks.pick_cube import CUBE_HALF_SIZE

PREGRASP_HEIGHT = 0.15
LIFT_TO = 0.2
# The end_effector site sits about 5 cm above the fingertips: holding it this far above
# the cube's centre puts the finger pads across the cube with the tips clear of the table.
SITE_ABOVE_GRASP = 0.032


class PickCubeExpert(ScriptedExpert):
    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        planner, plan = self.planner, Segment()
        cube = env.cube_position
        rotation = top_down_rotation(0.0)
        home = env.joint_positions
        above = cube + [0.0, 0.0, PREGRASP_HEIGHT]
        q_above = planner.solve_pose(above, rotation, home, posture=home)
        q = plan.add(planner.joint_move(home, q_above, minimum_seconds=1.5), GRIPPER_OPEN_COMMAND)
        grasp = np.array([cube[0], cube[1], CUBE_HALF_SIZE + SITE_ABOVE_GRASP])
        q = plan.add(planner.linear_move(q, grasp, rotation, seconds=1.2, posture=q_above), GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 3, GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 6, GRIPPER_CLOSE_COMMAND)
        lift = np.array([cube[0], cube[1], LIFT_TO])
        q = plan.add(planner.linear_move(q, lift, rotation, seconds=1.5, posture=q_above), GRIPPER_CLOSE_COMMAND)
        plan.hold(q, 5, GRIPPER_CLOSE_COMMAND)
        return plan.arrays()
