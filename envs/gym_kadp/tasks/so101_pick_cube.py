"""SO101PickCube-v0: the SO-101 picks up a 3 cm cube and lifts it.

Randomisation: the cube's centre is uniform in x in [0.17, 0.25], y in [-0.06, 0.06]
(metres, robot base frame: in front of the arm, inside its top-down reach), yaw 0.
Success: the cube's bottom is at least 4 cm above the table while both jaw pads touch it.
The interface is LeRobot's SO-101 convention (degrees, gripper 0-100; see
:mod:`gym_kadp.so101_base`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from gym_kadp.so101_base import PAD_CONTACT_BIT, SO101TaskEnv
from gym_kadp.tasks.cube_lift import CubeLiftTask
from lerobot_kadp.kinematics.so101 import SO101_JAW_BODY

CUBE_HALF_SIZE = 0.015
WORKSPACE_CENTER = np.array([0.21, 0.0])
WORKSPACE_HALF_EXTENT = np.array([0.04, 0.06])
LIFT_HEIGHT = 0.04


class SO101PickCubeEnv(CubeLiftTask, SO101TaskEnv):
    task_description = "Pick up the red cube and lift it."
    max_episode_steps = 80
    cube_half_size = CUBE_HALF_SIZE
    lift_height = LIFT_HEIGHT
    cube_holding_bodies = ("gripper", SO101_JAW_BODY)

    def _build_objects(self, spec: mujoco.MjSpec) -> None:
        self._add_cube(
            spec, tuple(WORKSPACE_CENTER), mass=0.03, friction=[1.5, 0.01, 0.001],
            contype=PAD_CONTACT_BIT, conaffinity=PAD_CONTACT_BIT,
        )

    def _randomize(self, rng: np.random.Generator) -> None:
        xy = WORKSPACE_CENTER + rng.uniform(-WORKSPACE_HALF_EXTENT, WORKSPACE_HALF_EXTENT)
        self._place_cube(xy)
