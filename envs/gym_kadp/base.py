"""The gymnasium environment shared by every gym_kadp Panda task.

A task subclass adds its objects to the scene, randomises them from the episode's seed
and says when the episode is a success; this class owns everything else: the action
interface (:mod:`gym_kadp.control`), 10 Hz control with physics substeps, observations
(joints, ray-cast point cloud, optional camera frames) and contact accounting.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gym_kadp.arm_env import CONTROL_PERIOD, ArmTaskEnv
from gym_kadp.control import JointTargetController
from gym_kadp.interface import ContactMonitor, EpisodeLog, LazyRenderer, action_space, observation_space
from gym_kadp.pointcloud import RayCastPointCloud
from gym_kadp.scene import (
    DEFAULT_CAMERAS,
    VIDEO_CAMERA,
    DEFAULT_POINTCLOUD_CAMERAS,
    DEFAULT_POINTCLOUD_RESOLUTION,
    ROBOT_VISUAL_GROUP,
    TASK_GROUP,
    CameraSpec,
    build_scene,
)

GRIPPER_OPEN = 0.04
GRIPPER_CLOSED = 0.0
HAND_BODIES = ("panda0_link7", "panda0_leftfinger", "panda0_rightfinger")


class PandaTaskEnv(ArmTaskEnv):
    """A whole-arm Panda task with point-cloud observations.

    Args:
        obs_type: ``"pointcloud"`` (``agent_pos`` + ``pointcloud``) or
            ``"pointcloud_pixels"`` (also ``pixels``, one RGB frame per pixel camera).
        num_points: points in ``pointcloud`` after farthest point sampling.
        pointcloud_cameras: cameras the depth rays are cast from.
        pointcloud_resolution: (width, height) of each depth camera.
        include_robot: keep the robot's own surface in the point cloud.
        object_point_share: share of the cloud's points reserved for the task's
            manipulated objects (see :class:`~gym_kadp.pointcloud.RayCastPointCloud`);
            None keeps the task's :attr:`default_object_point_share`.
        pixel_cameras: cameras rendered into ``pixels`` (and the first one by ``render``).
        image_size: (width, height) of rendered frames.
        render_mode: only ``"rgb_array"``.
        cameras: the scene's camera set (positions and views).
        episode_log: file that gets one JSON line per finished episode (seed, success,
            contact counts; see :class:`~gym_kadp.interface.EpisodeLog`); None writes nothing.
    """

    task_description: str = ""

    # The robot-specific parts, as data a task for another arm overrides (gym_kadp.so101_base).
    robot_name: str = "panda"
    """Registered robot description the scene is built with."""
    hand_bodies: tuple[str, ...] = HAND_BODIES
    """The gripper's bodies: contacts of the rest of the robot count as arm contacts."""
    gripper_open_target: float = GRIPPER_OPEN
    gripper_closed_target: float = GRIPPER_CLOSED
    """Finger actuator targets of the open and the closed gripper."""

    def __init__(
        self,
        obs_type: str = "pointcloud",
        num_points: int = 1024,
        pointcloud_cameras: tuple[str, ...] = DEFAULT_POINTCLOUD_CAMERAS,
        pointcloud_resolution: tuple[int, int] = DEFAULT_POINTCLOUD_RESOLUTION,
        include_robot: bool = False,
        object_point_share: float | None = None,
        pixel_cameras: tuple[str, ...] = (VIDEO_CAMERA,),
        image_size: tuple[int, int] = (256, 256),
        render_mode: str | None = "rgb_array",
        cameras: tuple[CameraSpec, ...] = DEFAULT_CAMERAS,
        episode_log: str | None = None,
    ) -> None:
        self.check_modes(obs_type, render_mode)
        self.obs_type = obs_type
        self.render_mode = render_mode
        spec, self.robot_description = build_scene(tuple(cameras), robot=self.robot_name)
        self._build_task(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._substeps = int(round(CONTROL_PERIOD / self.model.opt.timestep))
        self._index_robot()

        groups = (TASK_GROUP, ROBOT_VISUAL_GROUP) if include_robot else (TASK_GROUP,)
        self.pointcloud_cameras = tuple(pointcloud_cameras)
        self.pointcloud_resolution = tuple(pointcloud_resolution)
        width, height = pointcloud_resolution
        if object_point_share is None:
            object_point_share = self.default_object_point_share
        self.object_point_share = float(object_point_share)
        object_bodies = [self.model.body(name).id for name in self.manipulated_bodies]
        object_geoms = tuple(int(g) for g in np.flatnonzero(np.isin(self.model.geom_bodyid, object_bodies)))
        self.pointcloud_sensor = RayCastPointCloud(
            self.model, tuple(pointcloud_cameras), width, height, num_points, groups,
            object_geoms=object_geoms, object_point_share=self.object_point_share,
        )
        self.pixel_cameras = tuple(pixel_cameras)
        for name in self.pixel_cameras:
            if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, name) < 0:
                known = [self.model.camera(i).name for i in range(self.model.ncam)]
                raise ValueError(f"Unknown pixel camera {name!r}; known: {known}")
        self.image_size = image_size
        self._renderer = LazyRenderer(self.model, image_size)

        description = self.robot_description
        self.controller = JointTargetController(
            self.joint_lower, self.joint_upper, np.asarray(description.velocity_limits),
            CONTROL_PERIOD, self.gripper_open_target, self.gripper_closed_target,
        )
        self.action_space = action_space(self.joint_lower, self.joint_upper)
        self.observation_space = observation_space(
            len(description.joint_names), num_points, obs_type, self.pixel_cameras, image_size
        )
        self._steps = 0
        self.episode_seed: int | None = None
        self.episode_log = EpisodeLog(episode_log)

    # ------------------------------------------------------------------ task hooks
    def _build_task(self, spec: mujoco.MjSpec) -> None:
        """Add the task's objects and fixtures (geoms in TASK_GROUP) to the scene."""
        raise NotImplementedError

    def _randomize(self, rng: np.random.Generator) -> None:
        """Place the task's objects for a new episode (data is reset, robot at home)."""
        raise NotImplementedError

    def _is_success(self) -> bool:
        raise NotImplementedError

    default_object_point_share: float = 0.0
    """Share of the cloud reserved for :attr:`manipulated_bodies` unless the caller sets one:
    non-zero where a small object would otherwise get a handful of points."""

    # ------------------------------------------------------------------ set-up
    def _index_robot(self) -> None:
        model, description = self.model, self.robot_description
        joint_ids = [model.joint(name).id for name in description.joint_names]
        self.arm_qpos = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self.arm_qvel = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self.joint_lower = model.jnt_range[joint_ids, 0].copy()
        self.joint_upper = model.jnt_range[joint_ids, 1].copy()
        finger_ids = [model.joint(name).id for name in description.frozen_joints]
        self.finger_qpos = np.array([model.jnt_qposadr[j] for j in finger_ids])
        actuated = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)}
        self.arm_actuators = np.array([actuated[j] for j in joint_ids])
        self.finger_actuators = np.array([actuated[j] for j in finger_ids])
        self.contacts = ContactMonitor(model, description.base_body, self.hand_bodies, self.manipulated_bodies)
        self.home = np.asarray(description.home, dtype=np.float64)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.episode_seed = seed
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.arm_qpos] = self.home
        self.data.qpos[self.finger_qpos] = self.gripper_open_target
        self._randomize(self.np_random)
        mujoco.mj_forward(self.model, self.data)
        self.data.ctrl[self.arm_actuators] = self.home
        self.data.ctrl[self.finger_actuators] = self.gripper_open_target
        return self._begin_episode(seed, self.home)

    def step(self, action: np.ndarray):
        arm_target, finger_target = self.controller(action)
        self.data.ctrl[self.arm_actuators] = arm_target
        self.data.ctrl[self.finger_actuators] = finger_target
        mujoco.mj_step(self.model, self.data, nstep=self._substeps)
        self._steps += 1
        return self._end_step(bool(self._is_success()))

    # ------------------------------------------------------------------ observation
    @property
    def physics_substeps(self) -> int:
        """MuJoCo steps per control step (what ``kadp-bench env`` times as bare physics)."""
        return self._substeps

    @property
    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self.arm_qpos].copy()

    @property
    def gripper_opening(self) -> float:
        """Distance between the fingers (metres): 0 closed, 0.08 fully open."""
        return float(np.sum(self.data.qpos[self.finger_qpos]))

    def _render_camera(self, camera: str) -> np.ndarray:
        return self._renderer.frame(self.data, camera)

    # ------------------------------------------------------------------ helpers for tasks
    def set_finger_stiffness(self, stiffness: float) -> None:
        """Stiffness (N/m) of the two finger position servos, so of the grip on a held object.

        The Panda model's 500 N/m squeezes a 2 cm bar with about 5 N per finger, far below
        a real Panda gripper's grasp (20-70 N); a task whose object resists being moved
        (a damped door) raises it. The force limit of the model (70 N) still holds.
        """
        if not stiffness > 0:
            raise ValueError(f"finger stiffness must be > 0 N/m, got {stiffness}")
        for actuator in self.finger_actuators:
            self.model.actuator_gainprm[actuator, 0] = stiffness
            self.model.actuator_biasprm[actuator, 1] = -stiffness

    def body_contact(self, body_a: str, body_b: str) -> bool:
        a, b = self.model.body(body_a).id, self.model.body(body_b).id
        for contact in self.data.contact[: self.data.ncon]:
            pair = {int(self.model.geom_bodyid[contact.geom1]), int(self.model.geom_bodyid[contact.geom2])}
            if pair == {a, b}:
                return True
        return False
