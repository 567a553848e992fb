"""PutCubeInCabinet-v0: put a cube deep inside a narrow, low cabinet.

The cabinet is a fixed, open-fronted box standing on the table with its opening facing
the robot. It is built so that the task needs whole-arm reasoning rather than just a
gripper pose: the opening is only a little wider than the open hand, and its interior
is too low for a wrist pointing down (its hand hits the top), so the gripper has to
enter pointing forward and level, with the wrist kept behind the opening and below the
top's height; the level hand has about 2.5 cm of headroom and 1 cm above the floor, so a
wrist tilted by more than a few degrees hits the cabinet.

Dimensions (metres, robot base frame; the table top is z = 0), see :data:`CABINET`:

* opening (front plane) at x = 0.56; interior depth 0.18, so the back wall's inner
  face is at x = 0.74; the back half of the interior is x in [0.65, 0.74];
* interior width 0.25 (y in [-0.125, 0.125]): the open hand is about 0.21 wide;
* floor slab 0.02 thick on the table (floor top z = 0.02); interior height 0.11, so
  the underside of the top is at z = 0.13 (top surface z = 0.15);
* walls, top and back are 0.02 thick.

Randomisation (from ``reset(seed=...)``, deterministic): the 4 cm cube's centre is
uniform in x in [0.38, 0.48], y in [-0.12, 0.12], yaw in [-0.4, 0.4] rad, resting on
the table. The cabinet never moves.

Success: the cube rests in the back half of the cabinet (its centre inside the interior
with x >= 0.65, its bottom on the floor, nearly still) and it is released: neither
finger touches it. The cabinet is a fixture, not a manipulated body, so any contact of
the arm with it counts in ``info["arm_scene_contacts"]`` (and of the hand, in
``info["robot_scene_contacts"]``).

Physics: this task uses elliptic friction cones with ``impratio`` 10 (see
:meth:`PutCubeInCabinetEnv._build_task`) so that a cube held with the gripper level does
not creep out of the grasp.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from gym_kadp.base import PandaTaskEnv
from gym_kadp.scene import DEFAULT_CAMERAS, TASK_GROUP, CameraSpec
from gym_kadp.tasks.pick_cube import CUBE_HALF_SIZE

CUBE_X_RANGE = (0.38, 0.48)
CUBE_Y_RANGE = (-0.12, 0.12)
CUBE_YAW_RANGE = (-0.4, 0.4)
RESTING_TOLERANCE = 0.01
"""How far above the cabinet floor the cube's bottom may be and still count as resting."""
RESTING_SPEED = 0.05
"""Cube speeds (m/s) below this count as at rest: a falling or pushed cube is no success."""
FINGER_BODIES = ("panda0_leftfinger", "panda0_rightfinger")
GRASP_IMPRATIO = 10.0
"""Friction-to-normal impedance ratio: above 1 makes held objects slip less (MuJoCo docs)."""
CABINET_CAMERAS: tuple[CameraSpec, ...] = (
    *DEFAULT_CAMERAS,
    CameraSpec("workspace", (0.2, -0.45, 0.45), (0.5, 0.0, 0.04), 50.0),
)
"""The Panda's cameras and ``workspace``: a fixed RGB camera at the robot's right, above the
table, that sees the cube's whole range and into the cabinet's opening, which the cabinet hides
from ``front`` and ``overview`` shows small (``docs/tasks.md``). The task's camera recipe
records it."""


@dataclass(frozen=True)
class CabinetGeometry:
    """The cabinet's interior box and wall thickness; everything else is derived."""

    front_x: float = 0.56
    depth: float = 0.18
    center_y: float = 0.0
    width: float = 0.25
    floor_z: float = 0.02
    height: float = 0.11
    wall: float = 0.02

    @property
    def back_x(self) -> float:
        """The back wall's inner face."""
        return self.front_x + self.depth

    @property
    def back_half_x(self) -> float:
        """Where the back half of the interior starts."""
        return self.front_x + self.depth / 2

    @property
    def top_z(self) -> float:
        """The underside of the top: the ceiling the arm must stay below."""
        return self.floor_z + self.height

    @property
    def side_y(self) -> tuple[float, float]:
        """Inner faces of the side walls (y_min, y_max)."""
        return self.center_y - self.width / 2, self.center_y + self.width / 2

    def panels(self) -> dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """Name -> (centre, half sizes) of each box panel, in the world frame."""
        w, y, half_height = self.wall, self.center_y, self.height / 2
        # Floor, top and sides run from the opening to the outside of the back wall.
        half_length = (self.depth + w) / 2
        x = self.front_x + half_length
        z = self.floor_z + half_height
        half_outer_width = self.width / 2 + w
        y_min, y_max = self.side_y
        return {
            "floor": ((x, y, self.floor_z / 2), (half_length, half_outer_width, self.floor_z / 2)),
            "top": ((x, y, self.top_z + w / 2), (half_length, half_outer_width, w / 2)),
            "left": ((x, y_max + w / 2, z), (half_length, w / 2, half_height)),
            "right": ((x, y_min - w / 2, z), (half_length, w / 2, half_height)),
            "back": ((self.back_x + w / 2, y, z), (w / 2, self.width / 2, half_height)),
        }


CABINET = CabinetGeometry()


class PutCubeInCabinetEnv(PandaTaskEnv):
    task_description = "Pick up the red cube and put it at the back of the low cabinet."
    max_episode_steps = 200
    manipulated_bodies = ("cube",)
    default_object_point_share = 1.0
    """The cloud is the cube's (the paper's simulated clouds are the segmented objects): the
    cabinet never moves, so it adds nothing a policy can react to, and with it in the cloud
    the policy's grasp ignored where the cube was (``docs/notes/put_cube_in_cabinet_diagnosis.md``)."""

    def __init__(self, **kwargs) -> None:
        self.cabinet = CABINET
        kwargs.setdefault("cameras", CABINET_CAMERAS)
        super().__init__(**kwargs)
        self._cube_qpos = self.model.jnt_qposadr[self.model.joint("cube_free").id]
        self._cube_qvel = self.model.jnt_dofadr[self.model.joint("cube_free").id]

    # ------------------------------------------------------------------ task hooks
    def _build_task(self, spec: mujoco.MjSpec) -> None:
        # The cube is carried with the gripper level, where gravity pulls it along the
        # finger pads; MuJoCo's default soft pyramidal friction lets it creep out of the
        # grasp by over a centimetre. Elliptic cones with a high impedance ratio are
        # MuJoCo's recommended settings for grasps that do not slip.
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = GRASP_IMPRATIO
        cube = spec.worldbody.add_body(name="cube", pos=[0.43, 0.0, CUBE_HALF_SIZE])
        cube.add_freejoint(name="cube_free")
        cube.add_geom(
            name="cube", type=mujoco.mjtGeom.mjGEOM_BOX, size=[CUBE_HALF_SIZE] * 3, mass=0.05,
            rgba=[0.85, 0.15, 0.15, 1.0], group=TASK_GROUP, friction=[1.5, 0.01, 0.001],
        )
        # A static body: fixed in the world, so the point cloud and contacts see it but
        # nothing the robot does can move it.
        cabinet = spec.worldbody.add_body(name="cabinet")
        for name, (centre, half) in self.cabinet.panels().items():
            cabinet.add_geom(
                name=f"cabinet_{name}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(centre), size=list(half),
                rgba=[0.45, 0.55, 0.7, 1.0], group=TASK_GROUP, friction=[1.0, 0.005, 0.0001],
            )

    def _randomize(self, rng: np.random.Generator) -> None:
        x = rng.uniform(*CUBE_X_RANGE)
        y = rng.uniform(*CUBE_Y_RANGE)
        yaw = rng.uniform(*CUBE_YAW_RANGE)
        quat = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        self.set_cube_pose([x, y, CUBE_HALF_SIZE], quat)

    def _is_success(self) -> bool:
        return self.cube_in_back_half() and not self.cube_touches_fingers()

    # ------------------------------------------------------------------ state
    @property
    def cube_position(self) -> np.ndarray:
        return self.data.qpos[self._cube_qpos : self._cube_qpos + 3].copy()

    @property
    def cube_quat(self) -> np.ndarray:
        """Orientation (w, x, y, z)."""
        return self.data.qpos[self._cube_qpos + 3 : self._cube_qpos + 7].copy()

    @property
    def cube_yaw(self) -> float:
        w, x, y, z = self.cube_quat
        return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))

    @property
    def cube_speed(self) -> float:
        return float(np.linalg.norm(self.data.qvel[self._cube_qvel : self._cube_qvel + 3]))

    def set_cube_pose(self, position: Sequence[float], quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> None:
        """Teleport the cube (at rest) and update contacts: for resets and tests."""
        self.data.qpos[self._cube_qpos : self._cube_qpos + 7] = [*position, *quat]
        self.data.qvel[self._cube_qvel : self._cube_qvel + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ success parts
    def cube_in_back_half(self) -> bool:
        """The cube's centre in the back half of the interior, resting on the floor."""
        cab = self.cabinet
        x, y, z = self.cube_position
        y_min, y_max = cab.side_y
        inside = cab.back_half_x <= x <= cab.back_x and y_min <= y <= y_max
        on_floor = abs(z - CUBE_HALF_SIZE - cab.floor_z) <= RESTING_TOLERANCE
        return bool(inside and on_floor and self.cube_speed < RESTING_SPEED)

    def cube_touches_fingers(self) -> bool:
        """Either finger in contact with the cube: then it is held, not placed."""
        return any(self.body_contact("cube", finger) for finger in FINGER_BODIES)
