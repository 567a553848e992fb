"""Expert for PickCube-v0: top-down grasp, fingers across the cube, lift and hold."""

from __future__ import annotations

import numpy as np

from gym_kadp.experts.base import ScriptedExpert
from gym_kadp.experts.pick_and_lift import PickAndLiftTiming, pick_and_lift
from gym_kadp.experts.planner import top_down_rotation
from gym_kadp.tasks.pick_cube import CUBE_HALF_SIZE

PREGRASP_HEIGHT = 0.15
LIFT_TO = 0.2
# The end_effector site sits about 5 cm above the fingertips: holding it this far above
# the cube's centre puts the finger pads across the cube with the tips clear of the table.
SITE_ABOVE_GRASP = 0.032
TIMING = PickAndLiftTiming(approach_seconds=1.5, descent_seconds=1.2, settle_steps=3, close_steps=6, lift_seconds=1.5)


class PickCubeExpert(ScriptedExpert):
    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        cube = env.cube_position
        above = cube + [0.0, 0.0, PREGRASP_HEIGHT]
        grasp = np.array([cube[0], cube[1], CUBE_HALF_SIZE + SITE_ABOVE_GRASP])
        lift = np.array([cube[0], cube[1], LIFT_TO])
        return pick_and_lift(self.planner, env.joint_positions, above, grasp, lift, top_down_rotation(0.0), TIMING)
