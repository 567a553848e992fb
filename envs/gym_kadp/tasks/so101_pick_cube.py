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

from gym_kadp.scene import TASK_GROUP
from gym_kadp.so101_base import PAD_CONTACT_BIT, SO101TaskEnv
from lerobot_kadp.kinematics.so101 import SO101_JAW_BODY

CUBE_HALF_SIZE = 0.015
WORKSPACE_CENTER = np.array([0.21, 0.0])
WORKSPACE_HALF_EXTENT = np.array([0.04, 0.06])
LIFT_HEIGHT = 0.04


class SO101PickCubeEnv(SO101TaskEnv):
    task_description = "Pick up the red cube and lift it."
    max_episode_steps = 80
    manipulated_bodies = ("cube",)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._cube_qpos = self.model.jnt_qposadr[self.model.joint("cube_free").id]

    def _build_objects(self, spec: mujoco.MjSpec) -> None:
        cube = spec.worldbody.add_body(name="cube", pos=[*WORKSPACE_CENTER, CUBE_HALF_SIZE])
        cube.add_freejoint(name="cube_free")
        cube.add_geom(
            name="cube", type=mujoco.mjtGeom.mjGEOM_BOX, size=[CUBE_HALF_SIZE] * 3, mass=0.03,
            rgba=[0.85, 0.15, 0.15, 1.0], group=TASK_GROUP, friction=[1.5, 0.01, 0.001],
            contype=PAD_CONTACT_BIT, conaffinity=PAD_CONTACT_BIT,
        )

    def _randomize(self, rng: np.random.Generator) -> None:
        xy = WORKSPACE_CENTER + rng.uniform(-WORKSPACE_HALF_EXTENT, WORKSPACE_HALF_EXTENT)
        self.data.qpos[self._cube_qpos : self._cube_qpos + 7] = [xy[0], xy[1], CUBE_HALF_SIZE, 1, 0, 0, 0]

    @property
    def cube_position(self) -> np.ndarray:
        return self.data.qpos[self._cube_qpos : self._cube_qpos + 3].copy()

    def _is_success(self) -> bool:
        lifted = self.cube_position[2] - CUBE_HALF_SIZE >= LIFT_HEIGHT
        held = self.body_contact("cube", "gripper") and self.body_contact("cube", SO101_JAW_BODY)
        return bool(lifted and held)
