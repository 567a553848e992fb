"""The cube of the pick-and-lift tasks (PickCube-v0 on the Panda, SO101PickCube-v0): one free
box on the table, placed by its centre, a success once lifted and held."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from gym_kadp.scene import TASK_GROUP

CUBE_BODY = "cube"
CUBE_JOINT = "cube_free"


class CubeLiftTask:
    """Mixed into a task env before its arm's base class.

    A task sets ``cube_half_size`` (metres), ``lift_height`` (metres of the cube's bottom above
    the table for success) and ``cube_holding_bodies`` (the two bodies, fingers or jaws, that
    must both touch the cube), adds the cube with :meth:`_add_cube` when it builds its scene
    and places it with :meth:`_place_cube`.
    """

    cube_half_size: float
    lift_height: float
    cube_holding_bodies: tuple[str, str]
    manipulated_bodies = (CUBE_BODY,)
    model: Any
    data: Any

    def _add_cube(self, spec: mujoco.MjSpec, position: tuple[float, float], **geom: Any) -> None:
        """The cube body at ``position`` (x, y) on the table; ``geom``: its mass, friction, contact bits."""
        cube = spec.worldbody.add_body(name=CUBE_BODY, pos=[*position, self.cube_half_size])
        cube.add_freejoint(name=CUBE_JOINT)
        cube.add_geom(
            name=CUBE_BODY, type=mujoco.mjtGeom.mjGEOM_BOX, size=[self.cube_half_size] * 3,
            rgba=[0.85, 0.15, 0.15, 1.0], group=TASK_GROUP, **geom,
        )

    @property
    def _cube_qpos(self) -> int:
        return int(self.model.jnt_qposadr[self.model.joint(CUBE_JOINT).id])

    def _place_cube(self, xy: np.ndarray) -> None:
        """Put the cube's centre at ``xy`` (metres, base frame), resting on the table, yaw 0."""
        self.data.qpos[self._cube_qpos : self._cube_qpos + 7] = [xy[0], xy[1], self.cube_half_size, 1, 0, 0, 0]

    @property
    def cube_position(self) -> np.ndarray:
        """The cube's centre (metres, base frame)."""
        return self.data.qpos[self._cube_qpos : self._cube_qpos + 3].copy()

    def _is_success(self) -> bool:
        lifted = self.cube_position[2] - self.cube_half_size >= self.lift_height
        held = all(self.body_contact(CUBE_BODY, body) for body in self.cube_holding_bodies)
        return bool(lifted and held)
