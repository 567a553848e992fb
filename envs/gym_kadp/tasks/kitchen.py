"""Kitchen tasks: gymnasium-robotics' FrankaKitchen-v1 behind the gym_kadp interface.

FrankaKitchen owns the physics (its Panda, its kitchen, its contacts) and decides when a
task is complete; this module only translates at its borders, so that a policy sees the
same interface as on our own tasks (:class:`gym_kadp.base.PandaTaskEnv`):

- actions: absolute joint targets for the 7 arm joints + a gripper command in [0, 1],
  made safe by :class:`gym_kadp.control.JointTargetController`, then turned into the
  normalised joint-velocity action FrankaKitchen expects. FrankaKitchen integrates that
  velocity from the robot's last joint reading into its position actuators' targets
  (``ctrl = q_last + 2 * a * dt``), so ``a = (target - q_last) / (2 * dt)`` makes its
  actuator targets equal ours exactly.
- gravity: the arm's actuator targets are offset by its gravity torque / stiffness, so
  that it settles at the commanded joints (FrankaKitchen's arm has no gravity
  compensation and would sag ~0.03 rad short of every target).
- control rate: FrankaKitchen steps 40 physics steps of 2 ms (12.5 Hz); its frame skip
  is raised to 50 after construction (its constructor insists on 12 fps metadata) so that
  one action lasts 0.1 s, as on our tasks.
- observations: ``agent_pos`` (7 joints + gripper opening in metres) and a point cloud
  ray-cast from fixed cameras against the kitchen's visual geoms only (no robot, no
  floor), expressed in the robot's base frame. FrankaKitchen mounts the robot at
  (0, 0, 1.8) turned by 1.57 rad about z, so world and base frames differ.
- success: FrankaKitchen's own task-completion signal (its joint-space goal within 0.3).

Each reset starts from FrankaKitchen's fixed initial state with the arm's joints moved by
a seeded uniform offset (``init_joint_noise``), so that seeds give different episodes and
the same seed the same episode.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import OBS_ELEMENT_INDICES, KitchenEnv

from gym_kadp.arm_env import CONTROL_PERIOD, ArmTaskEnv
from gym_kadp.base import GRIPPER_CLOSED, GRIPPER_OPEN, HAND_BODIES
from gym_kadp.control import JointTargetController
from gym_kadp.interface import ContactMonitor, EpisodeLog, LazyRenderer, action_space, observation_space
from gym_kadp.pointcloud import RayCastPointCloud
from gym_kadp.scene import (
    VIDEO_CAMERA,
    WRIST_CAMERA,
    WRIST_CAMERA_FOVY_DEGREES,
    CameraSpec,
    look_at_quat,
    wrist_camera_pose,
)
from lerobot_kadp.kinematics.registry import get_description

ROBOT_BASE_BODY = "panda0_link0"
NUM_ARM_JOINTS = 7
NUM_FINGERS = 2
KITCHEN_COLLISION_GROUP = 4
"""FrankaKitchen's kitchen collision geoms: boxes, capsules and cylinders only. Rays cast
against them cost a tenth of rays cast against its detailed visual meshes (group 1), which
kept the control rate under 20 steps/s; its robot meshes and floor are group 0."""
ROBOT_VISUAL_GROUP = 0
FLOOR_GEOM = "floor"
SPEED_MARGIN = 0.9
"""Fraction of FrankaKitchen's velocity bound our rate limiter uses: the arm may lag its
previous target a little, and the velocity FrankaKitchen sees is measured from the arm."""

KITCHEN_CAMERAS: tuple[CameraSpec, ...] = (
    CameraSpec("front", (-0.45, 0.15, 1.25), (0.7, 0.2, 0.35), 70.0),
    CameraSpec("left", (0.05, 1.15, 1.0), (0.75, 0.25, 0.3), 70.0),
    CameraSpec("right", (0.05, -0.85, 1.0), (0.75, 0.25, 0.3), 70.0),
    CameraSpec("top", (0.35, 0.2, 1.6), (0.7, 0.25, 0.2), 75.0),
    CameraSpec("overview", (-0.45, 0.15, 1.25), (0.7, 0.2, 0.35), 70.0),
)
"""Fixed views of the kitchen's front, in the robot's base frame (x forward, z up); the
``overview`` that videos use is the front view, which shows the arm and every door."""


class PosedRayCastPointCloud(RayCastPointCloud):
    """The shared ray-cast sensor, for cameras given as poses instead of named model cameras.

    FrankaKitchen compiles its own model, so our cameras cannot be added to it; rays are
    cast from the given poses with :class:`RayCastPointCloud`'s pixel rays and sampling,
    and the cloud is returned in the robot's base frame.

    Args:
        model: the compiled kitchen model.
        cameras: camera poses in the base frame.
        base_position, base_rotation: the base frame in the world (fixed).
        width, height: rays per camera.
        num_points: points returned after farthest point sampling.
        geom_groups: the geom groups rays may hit.
        excluded_geoms: geoms whose hits are dropped (e.g. the floor, in a hit group).
        max_distance: hits farther than this from the camera are dropped (metres).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cameras: tuple[CameraSpec, ...],
        base_position: np.ndarray,
        base_rotation: np.ndarray,
        width: int,
        height: int,
        num_points: int,
        geom_groups: tuple[int, ...],
        excluded_geoms: tuple[int, ...] = (),
        max_distance: float = 4.0,
    ) -> None:
        self._init_rays(model, width, height, num_points, geom_groups, max_distance, (), 0.0, excluded_geoms)
        self.base_position = np.asarray(base_position, dtype=np.float64)
        self.base_rotation = np.asarray(base_rotation, dtype=np.float64)
        self._origins, self._directions = [], []
        for camera in cameras:
            rotation = np.zeros(9)
            mujoco.mju_quat2Mat(rotation, look_at_quat(np.array(camera.position), np.array(camera.look_at)))
            local = self._pixel_directions(camera.fovy_degrees, width, height)
            world_rotation = self.base_rotation @ rotation.reshape(3, 3)
            self._origins.append(self.base_position + self.base_rotation @ np.asarray(camera.position))
            self._directions.append(local @ world_rotation.T)

    def camera_rays(self, data: mujoco.MjData):
        """The fixed poses' rays (the kitchen's cameras do not move)."""
        return zip(self._origins, self._directions)

    def to_output_frame(self, points: np.ndarray) -> np.ndarray:
        """World points ``(M, 3)`` in the robot's base frame."""
        return self.to_base(points)

    def to_base(self, points: np.ndarray) -> np.ndarray:
        """World points ``(..., 3)`` in the robot's base frame: the one conversion the env's
        handle poses and the cloud share."""
        return (np.asarray(points) - self.base_position) @ self.base_rotation


class KitchenTaskEnv(ArmTaskEnv):
    """One FrankaKitchen task with gym_kadp's action and observation interface.

    Args:
        obs_type: ``"pointcloud"`` or ``"pointcloud_pixels"`` (adds ``pixels``).
        num_points: points in ``pointcloud``.
        pointcloud_cameras: names of :data:`KITCHEN_CAMERAS` the rays are cast from.
        pointcloud_resolution: (width, height) rays per camera.
        include_robot: keep the robot's surface in the point cloud.
        pixel_cameras: cameras rendered into ``pixels`` (the first one by ``render``).
        image_size: (width, height) of rendered frames.
        render_mode: only ``"rgb_array"`` or None.
        cameras: the camera set, poses in the base frame.
        episode_log: file that gets one JSON line per finished episode (see
            :class:`~gym_kadp.interface.EpisodeLog`); None writes nothing.
        init_joint_noise: half-width (rad) of the seeded uniform offset added to the arm's
            start joints; 0 starts exactly from FrankaKitchen's initial state.
    """

    task_description: str = ""
    kitchen_task: str = ""
    """FrankaKitchen's name of the task (``tasks_to_complete``)."""
    max_episode_steps: int = 200

    def __init__(
        self,
        obs_type: str = "pointcloud",
        num_points: int = 1024,
        pointcloud_cameras: tuple[str, ...] = ("front", "left", "right"),
        pointcloud_resolution: tuple[int, int] = (64, 64),
        include_robot: bool = False,
        pixel_cameras: tuple[str, ...] = (VIDEO_CAMERA,),
        image_size: tuple[int, int] = (256, 256),
        render_mode: str | None = "rgb_array",
        cameras: tuple[CameraSpec, ...] = KITCHEN_CAMERAS,
        init_joint_noise: float = 0.05,
        episode_log: str | None = None,
    ) -> None:
        self.check_modes(obs_type, render_mode)
        if init_joint_noise < 0:
            raise ValueError(f"init_joint_noise must be >= 0, got {init_joint_noise}")
        self.obs_type = obs_type
        self.render_mode = render_mode
        self.init_joint_noise = float(init_joint_noise)
        self.cameras = {camera.name: camera for camera in cameras}
        for name in pointcloud_cameras:
            if name not in self.cameras:
                raise ValueError(f"Unknown point-cloud camera {name!r}; known: {list(self.cameras)}")
        for name in pixel_cameras:
            if name not in self.cameras and name != WRIST_CAMERA:
                raise ValueError(f"Unknown camera {name!r}; known: {[*self.cameras, WRIST_CAMERA]}")

        # Noise-free readings: the velocity conversion and determinism rely on them.
        self.kitchen = KitchenEnv(
            tasks_to_complete=[self.kitchen_task], robot_noise_ratio=0.0, object_noise_ratio=0.0
        )
        self.robot = self.kitchen.robot_env
        self.model, self.data = self.kitchen.model, self.kitchen.data
        self.robot.frame_skip = int(round(CONTROL_PERIOD / self.model.opt.timestep))
        self.kitchen.reset(seed=0)
        self._index_robot()

        groups = (KITCHEN_COLLISION_GROUP, ROBOT_VISUAL_GROUP) if include_robot else (KITCHEN_COLLISION_GROUP,)
        self.pointcloud_cameras = tuple(pointcloud_cameras)
        self.pointcloud_resolution = tuple(pointcloud_resolution)
        width, height = pointcloud_resolution
        self.pointcloud_sensor = PosedRayCastPointCloud(
            self.model, tuple(self.cameras[name] for name in pointcloud_cameras),
            self.base_position, self.base_rotation, width, height, num_points, groups,
            excluded_geoms=(self.model.geom(FLOOR_GEOM).id,),
        )
        self.pixel_cameras = tuple(pixel_cameras)
        self.image_size = image_size
        # FrankaKitchen's four lights cast 4096-px shadow maps: about 1 s per frame with
        # software GL, 12x the frame without them. Frames (videos, pixel observations) are
        # for people to look at; the point clouds are ray-cast and never see lights.
        self.model.light_castshadow[:] = 0
        self._renderer = LazyRenderer(self.model, image_size)
        description = get_description("panda")
        offset, quat = wrist_camera_pose(description)
        mounted = np.zeros(9)
        mujoco.mju_quat2Mat(mounted, quat)
        self._wrist_mount = (self.model.body(description.end_effector.body).id, offset, mounted.reshape(3, 3))
        """(hand body id, camera position and rotation in the hand's frame) of the wrist camera."""

        self.controller = JointTargetController(
            self.joint_lower, self.joint_upper, self.velocity_limits, CONTROL_PERIOD, GRIPPER_OPEN, GRIPPER_CLOSED
        )
        self.action_space = action_space(self.joint_lower, self.joint_upper)
        self.observation_space = observation_space(
            NUM_ARM_JOINTS, num_points, obs_type, self.pixel_cameras, image_size
        )
        self.home = self.data.qpos[:NUM_ARM_JOINTS].copy()
        self._steps = 0
        self.episode_log = EpisodeLog(episode_log)

    # ------------------------------------------------------------------ set-up
    def _index_robot(self) -> None:
        """Limits, speeds, base frame and geom masks of FrankaKitchen's robot."""
        model, robot = self.model, self.robot
        # FrankaKitchen clips its actuator targets to its own bounds (joint 6 >= 0 among
        # them), so our limits are the intersection: nothing is clipped behind our back.
        ranges = model.jnt_range[:NUM_ARM_JOINTS]
        bounds = robot.robot_pos_bound[:NUM_ARM_JOINTS]
        self.joint_lower = np.maximum(ranges[:, 0], bounds[:, 0])
        self.joint_upper = np.minimum(ranges[:, 1], bounds[:, 1])
        kitchen_speed = np.minimum(
            np.minimum(robot.act_mid + robot.act_rng, -(robot.act_mid - robot.act_rng)),
            np.minimum(robot.robot_vel_bound[:9, 1], -robot.robot_vel_bound[:9, 0]),
        )[:NUM_ARM_JOINTS]
        description_speed = np.asarray(get_description("panda").velocity_limits)
        self.velocity_limits = np.minimum(description_speed, SPEED_MARGIN * kitchen_speed)
        self._arm_stiffness = model.actuator_gainprm[:NUM_ARM_JOINTS, 0].copy()
        base = model.body(ROBOT_BASE_BODY).id
        self.base_position = self.data.xpos[base].copy()
        self.base_rotation = self.data.xmat[base].reshape(3, 3).copy()
        self.contacts = ContactMonitor(model, ROBOT_BASE_BODY, HAND_BODIES, self.manipulated_bodies)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.kitchen.reset(seed=seed)
        offset = self.np_random.uniform(-self.init_joint_noise, self.init_joint_noise, size=NUM_ARM_JOINTS)
        start = np.clip(self.kitchen.robot_env.init_qpos[:NUM_ARM_JOINTS] + offset, self.joint_lower, self.joint_upper)
        self.data.qpos[:NUM_ARM_JOINTS] = start
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.robot._get_obs()  # refresh the reading FrankaKitchen integrates velocities from
        self.home = start.copy()
        return self._begin_episode(seed, start)

    def step(self, action: np.ndarray):
        arm_target, finger_target = self.controller(action)
        arm_target = arm_target + self.gravity_offset()
        target = np.concatenate([arm_target, np.full(NUM_FINGERS, finger_target)])
        _, _, _, _, kitchen_info = self.kitchen.step(self.velocity_action(target))
        self._steps += 1
        return self._end_step(self.kitchen_task in kitchen_info["episode_task_completions"])

    def gravity_offset(self) -> np.ndarray:
        """How far past a joint target the actuators must aim to hold the arm there.

        FrankaKitchen's arm has position servos and no gravity compensation, so it settles
        short of its targets by gravity torque / stiffness (up to ~0.03 rad). Aiming that
        much further makes our absolute joint targets mean what they say, as on our tasks.
        """
        return self.data.qfrc_bias[:NUM_ARM_JOINTS] / self._arm_stiffness

    def velocity_action(self, target: np.ndarray) -> np.ndarray:
        """FrankaKitchen's normalised velocity action that makes its actuators aim at ``target``."""
        robot = self.robot
        velocity = (np.asarray(target, dtype=np.float64) - robot._last_robot_qpos) / robot.dt
        return np.clip((velocity - robot.act_mid) / robot.act_rng, -1.0, 1.0)

    def close(self) -> None:
        super().close()
        self.kitchen.close()

    # ------------------------------------------------------------------ state
    @property
    def physics_substeps(self) -> int:
        """MuJoCo steps per control step (what ``kadp-bench env`` times as bare physics)."""
        return int(self.robot.frame_skip)

    @property
    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[:NUM_ARM_JOINTS].copy()

    @property
    def gripper_opening(self) -> float:
        """Distance between the fingers (metres): 0 closed, 0.08 fully open."""
        return float(np.sum(self.data.qpos[NUM_ARM_JOINTS : NUM_ARM_JOINTS + NUM_FINGERS]))

    def to_base(self, points: np.ndarray) -> np.ndarray:
        """World points ``(..., 3)`` in the robot's base frame (the sensor's conversion)."""
        return self.pointcloud_sensor.to_base(points)

    def site_pose(self, site: str) -> tuple[np.ndarray, np.ndarray]:
        """A site's position and rotation matrix in the robot's base frame."""
        index = self.model.site(site).id
        rotation = self.base_rotation.T @ self.data.site_xmat[index].reshape(3, 3)
        return self.to_base(self.data.site_xpos[index]), rotation

    def joint_axis(self, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """A kitchen joint's anchor point and unit axis in the robot's base frame."""
        index = self.model.joint(joint).id
        return self.to_base(self.data.xanchor[index]), self.base_rotation.T @ self.data.xaxis[index]

    # ------------------------------------------------------------------ frames
    def _render_camera(self, name: str) -> np.ndarray:
        """A frame from a free camera placed at one of our (base-frame) camera poses, or from
        :data:`~gym_kadp.scene.WRIST_CAMERA` where the other scenes mount it on the hand."""
        if name == WRIST_CAMERA:
            return self._render_wrist_camera()
        spec = self.cameras[name]
        position = self.base_position + self.base_rotation @ np.asarray(spec.position)
        look_at = self.base_position + self.base_rotation @ np.asarray(spec.look_at)
        forward = look_at - position
        distance = float(np.linalg.norm(forward))
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = look_at
        camera.distance = distance
        camera.azimuth = float(np.degrees(np.arctan2(forward[1], forward[0])))
        camera.elevation = float(np.degrees(np.arcsin(forward[2] / distance)))
        self.model.vis.global_.fovy = spec.fovy_degrees  # free cameras use the model's fovy
        return self._renderer.frame(self.data, camera)

    def wrist_camera_world_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) in the world of :data:`~gym_kadp.scene.WRIST_CAMERA`, mounted at
        :func:`~gym_kadp.scene.wrist_camera_pose` on the hand as in the other Panda scenes:
        FrankaKitchen compiles its own model, so the camera follows the hand's pose here."""
        hand, offset, mounted = self._wrist_mount
        hand_rotation = self.data.xmat[hand].reshape(3, 3)
        return self.data.xpos[hand] + hand_rotation @ offset, hand_rotation @ mounted

    def _render_wrist_camera(self) -> np.ndarray:
        position, rotation = self.wrist_camera_world_pose()
        self.model.vis.global_.fovy = WRIST_CAMERA_FOVY_DEGREES
        return self._renderer.posed_frame(self.data, position, rotation)

    # ------------------------------------------------------------------ task state
    def _task_info(self) -> dict[str, Any]:
        return {"task_state": self.task_state}

    @property
    def task_state(self) -> np.ndarray:
        """The joint values FrankaKitchen compares with its goal for this task."""
        return self.data.qpos[OBS_ELEMENT_INDICES[self.kitchen_task]].copy()


class KitchenMicrowaveEnv(KitchenTaskEnv):
    task_description = "Open the microwave door."
    kitchen_task = "microwave"
    manipulated_bodies = ("microdoorroot",)


class KitchenHingeCabinetEnv(KitchenTaskEnv):
    task_description = "Open the right door of the hinge cabinet."
    kitchen_task = "hinge cabinet"
    manipulated_bodies = ("hingerightdoor",)


class KitchenSlideCabinetEnv(KitchenTaskEnv):
    task_description = "Slide the cabinet door open."
    kitchen_task = "slide cabinet"
    manipulated_bodies = ("slidelink",)
