"""``kadp_sim``: gym_kadp's simulated Panda behind LeRobot's ``Robot`` interface.

LeRobot's deployment tools (``lerobot-rollout``, ``lerobot-record``) drive robots, not
gym environments. This robot runs a gym_kadp task inside: ``get_observation()`` reads the
joints and renders depth cameras "like a RealSense" (uint16 millimetres, the camera's
own intrinsics), ``send_action()`` steps the simulation once (0.1 s) through the task's
safe joint-target controller. Episodes follow one another by themselves, with seeds
counted up from ``seed``.

The policy's point cloud is NOT made here. LeRobot's rollout hands a policy only the
robot's ``.pos`` values (as ``observation.state``) and its camera images, so the cloud is
built from the depth images inside the policy's preprocessor by
:class:`~lerobot_kadp.policy.depth_pointcloud.DepthToPointCloudProcessorStep`, exactly as on a
real arm. ``kadp-add-depth-step`` (:mod:`lerobot_kadp.policy.depth_checkpoint`) writes a copy of a
checkpoint whose saved preprocessor starts with that step, set up for these cameras.

Connected robots are listed in this process (:mod:`.connected`) so that the
``kadp_expert`` teleoperator (:mod:`lerobot_kadp.teleoperators.kadp_expert.kadp_expert`) can plan on the env a
robot simulates: that is how ``lerobot-record`` records the task's scripted expert.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
from collections.abc import Sequence
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lerobot.robots.robot import Robot
from lerobot.utils.constants import OBS_IMAGES
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_kadp.kinematics.command_limits import GRIPPER_CLOSE_THRESHOLD
from lerobot_kadp.policy.deployment_checks import SIMULATED_TASK_LOOKUPS
from lerobot_kadp.robots.kadp_sim.connected import CONNECTED
from lerobot_kadp.robots.kadp_sim.config_kadp_sim import (
    GRIPPER_ACTION_KEY,
    GRIPPER_STATE_KEY,
    JOINT_KEYS,
    KADPSimCameraConfig,
    KADPSimRobotConfig,
    camera_keys,
    scene_tasks,
)

if TYPE_CHECKING:
    from lerobot_kadp.geometry.depth_camera import DepthCameraSpec
    from lerobot_kadp.policy.depth_pointcloud import DepthToPointCloudProcessorStep

logger = logging.getLogger(__name__)

IMAGE_PREFIX = f"{OBS_IMAGES}."

DEFAULT_CROP_LOW = (-0.3, -0.9, 0.002)
DEFAULT_CROP_HIGH = (1.2, 0.9, 1.5)
"""Base-frame box (metres) the depth cloud is cropped to: the table top and the space
above it. The table top is z = 0, so 2 mm above it drops the table (and the floor) and
keeps every task object, as gym_kadp's ray caster, which never hits the table."""


def _opencv_pose(data: Any, camera_id: int) -> np.ndarray:
    """A MuJoCo camera's pose, its axes turned to OpenCV's (+z forward, +y down), as a
    RealSense calibration would give it."""
    pose = np.eye(4)
    pose[:3, :3] = data.cam_xmat[camera_id].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = data.cam_xpos[camera_id]
    return pose


def scene_camera_spec(model: Any, data: Any, name: str, camera: KADPSimCameraConfig) -> DepthCameraSpec:
    """What the depth step needs to know of one simulated camera (a calibration, exact).

    MuJoCo renders square pixels from the camera's vertical field of view, with the
    principal point at the image centre.
    """
    from lerobot_kadp.geometry.depth_camera import DepthCameraSpec

    camera_id = model.camera(camera.scene_camera).id
    focal = (camera.height / 2) / math.tan(math.radians(float(model.cam_fovy[camera_id])) / 2)
    return DepthCameraSpec(
        key=IMAGE_PREFIX + f"{name}_depth", width=camera.width, height=camera.height, fx=focal, fy=focal,
        cx=(camera.width - 1) / 2, cy=(camera.height - 1) / 2, base_from_camera=_opencv_pose(data, camera_id).tolist(),
        frame="opencv", depth_scale=0.001, mask_key=IMAGE_PREFIX + f"{name}_mask" if camera.mask else None,
    )


def make_sim_env(config: KADPSimRobotConfig) -> Any:
    """The task's gymnasium env (step limit applied), its own point-cloud sensor made cheap.

    The robot never shows the env's ray-cast cloud (the policy's cloud comes from depth),
    so one ray per step is cast instead of five cameras' worth.
    """
    import gymnasium as gym

    import gym_kadp  # noqa: F401  (registers the tasks)

    kwargs: dict[str, Any] = {
        "disable_env_checker": True, "render_mode": None, "num_points": 1, "object_point_share": 0.0,
        "pointcloud_cameras": (next(iter(config.cameras.values())).scene_camera,), "pointcloud_resolution": (1, 1),
    }
    if config.placement is not None:
        kwargs["placement"] = config.placement
    if config.episode_steps is not None:
        kwargs["max_episode_steps"] = int(config.episode_steps)
    return gym.make(f"gym_kadp/{config.task}", **kwargs)


class KADPSimRobot(Robot):
    """A gym_kadp task as a LeRobot robot: joints and depth images out, joint targets in.

    Observation: ``joint1.pos`` ... ``joint7.pos`` (radians), ``gripper.pos`` (finger
    distance, metres) and, per camera, ``<name>_depth`` (H, W, 1) uint16 mm, plus
    ``<name>`` (RGB) and ``<name>_mask`` when the camera asks for them. Action:
    ``joint1.pos`` ... ``joint7.pos`` (absolute targets, radians) and
    ``gripper_close.pos`` (>= 0.5 closes); the task's controller rate-limits the targets
    to the arm's speed and clamps them to its limits, and :meth:`send_action` returns
    what was applied.
    """

    config_class = KADPSimRobotConfig
    name = "kadp_sim"

    def __init__(self, config: KADPSimRobotConfig) -> None:
        super().__init__(config)
        self.config = config
        self.cameras = config.cameras  # LeRobot counts a robot's cameras to size its image writers
        self._env: Any = None
        self._renderers: dict[str, Any] = {}
        self._depth_option: Any = None  # MuJoCo's MjvOption: which geom groups depth sees
        self._rgb_option: Any = None
        self._task_geom = np.zeros(0, dtype=bool)
        self._far = math.inf
        self._episode_log: Any = None
        self._episode = 0
        self._steps = 0
        self._gripper_command = 0.0
        self._last_sent: dict[str, float] | None = None
        self.results: list[dict[str, Any]] = []
        """Finished episodes: seed, steps, success."""

    # ------------------------------------------------------------------ features
    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        features: dict[str, type | tuple] = {key: float for key in (*JOINT_KEYS, GRIPPER_STATE_KEY)}
        for name, camera in self.config.cameras.items():
            depth, *others = camera_keys(name, camera)
            features[depth] = (camera.height, camera.width, 1)
            for key in others:
                features[key] = (camera.height, camera.width, 3 if key == name else 1)
        return features

    @cached_property
    def action_features(self) -> dict[str, type]:
        return {key: float for key in (*JOINT_KEYS, GRIPPER_ACTION_KEY)}

    # ------------------------------------------------------------------ connection
    @property
    def is_connected(self) -> bool:
        return self._env is not None

    @property
    def is_calibrated(self) -> bool:
        return True  # a simulated arm knows its joints exactly

    def calibrate(self) -> None:
        """Nothing to calibrate in simulation."""

    def configure(self) -> None:
        """Nothing to configure in simulation."""

    @property
    def env(self) -> Any:
        """The gymnasium env being simulated (None when disconnected), e.g. to read the
        task's own state; driving it directly bypasses the episode bookkeeping."""
        return self._env

    @property
    def episode(self) -> int:
        """Index of the current episode since :meth:`connect` (its seed is ``seed + episode``)."""
        return self._episode

    @property
    def episode_step(self) -> int:
        """Commands the current episode has run so far (0 right after it started)."""
        return self._steps

    @property
    def finished(self) -> bool:
        """All ``num_episodes`` episodes are done; the arm no longer moves."""
        return bool(self.config.num_episodes) and self._episode >= self.config.num_episodes

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        import mujoco
        from gym_kadp.base import PandaTaskEnv
        from gym_kadp.interface import EpisodeLog
        from gym_kadp.scene import ROBOT_VISUAL_GROUP, TASK_GROUP

        env = make_sim_env(self.config)
        scene = env.unwrapped
        if not isinstance(scene, PandaTaskEnv):
            env.close()
            raise ValueError(f"kadp_sim needs a task on gym_kadp's scene; {self.config.task!r} is a {type(scene).__name__}")
        model = scene.model
        # The renderers draw into the model's offscreen buffer: make room for the largest camera.
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, *(c.width for c in self.config.cameras.values()))
        model.vis.global_.offheight = max(model.vis.global_.offheight, *(c.height for c in self.config.cameras.values()))
        self._renderers = {
            name: mujoco.Renderer(model, height=camera.height, width=camera.width)
            for name, camera in self.config.cameras.items()
        }
        # Cameras see geoms only: sites (the robot's end-effector marker) are no surfaces.
        self._rgb_option = mujoco.MjvOption()
        self._rgb_option.sitegroup[:] = 0
        self._depth_option = mujoco.MjvOption()
        self._depth_option.sitegroup[:] = 0
        if not self.config.depth_sees_robot:
            self._depth_option.geomgroup[ROBOT_VISUAL_GROUP] = 0
        self._task_geom = np.asarray(model.geom_group == TASK_GROUP)
        if self.config.mask_objects == "manipulated":
            moved = [model.body(name).id for name in env.unwrapped.manipulated_bodies]
            self._task_geom &= np.isin(model.geom_bodyid, moved)
        self._far = float(model.vis.map.zfar * model.stat.extent)
        self._env = env
        self._episode_log = EpisodeLog(None if self.config.episode_log is None else str(self.config.episode_log))
        self._episode, self.results = 0, []
        self._start_episode()
        CONNECTED.append(self)
        logger.info(f"{self.name} connected: {self.config.task}, first seed {self.config.seed}.")

    @check_if_not_connected
    def disconnect(self) -> None:
        # An episode cut short by the end of the program is not logged: it has no outcome.
        if self in CONNECTED:
            CONNECTED.remove(self)
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers = {}
        self._env.close()
        self._env = None
        successes = sum(result["success"] for result in self.results)
        logger.info(f"{self.name} disconnected after {len(self.results)} finished episode(s), {successes} successful.")

    # ------------------------------------------------------------------ episodes
    def _start_episode(self) -> None:
        seed = self.config.seed + self._episode
        self._env.reset(seed=seed)
        self._episode_log.start(seed)
        self._steps, self._gripper_command = 0, 0.0

    def _end_episode(self, info: dict[str, Any]) -> None:
        seed = self.config.seed + self._episode
        result = {"seed": seed, "steps": self._steps, "success": bool(info.get("is_success", False))}
        self.results.append(result)
        self._episode_log.flush()
        logger.info(f"{self.name} episode {self._episode} (seed {seed}) ended after {self._steps} steps: "
                    f"{'success' if result['success'] else 'failure'}")
        self._episode += 1
        if not self.finished:
            self._start_episode()
            return
        logger.info(f"{self.name}: all {self.config.num_episodes} episodes done; asking the program to stop")
        # As Ctrl+C: lerobot-rollout's signal handler ends its loop and tears down as usual.
        if threading.current_thread() is threading.main_thread():
            signal.raise_signal(signal.SIGINT)
        else:
            os.kill(os.getpid(), signal.SIGINT)

    # ------------------------------------------------------------------ observation
    def _render(self) -> dict[str, np.ndarray]:
        import mujoco

        data = self._env.unwrapped.data
        images: dict[str, np.ndarray] = {}
        for name, camera in self.config.cameras.items():
            renderer = self._renderers[name]
            renderer.enable_depth_rendering()
            renderer.update_scene(data, camera=camera.scene_camera, scene_option=self._depth_option)
            metres = renderer.render()
            renderer.disable_depth_rendering()
            # Nothing within range (or only the far plane): 0, a depth camera's "no measurement".
            valid = np.isfinite(metres) & (metres > 0) & (metres <= self.config.max_range) & (metres < 0.999 * self._far)
            images[f"{name}_depth"] = np.where(valid, np.rint(metres * 1000.0), 0).astype(np.uint16)[..., None]
            if camera.rgb:  # what a person would see: the robot too
                renderer.update_scene(data, camera=camera.scene_camera, scene_option=self._rgb_option)
                images[name] = renderer.render().copy()
            if camera.mask:
                renderer.enable_segmentation_rendering()
                renderer.update_scene(data, camera=camera.scene_camera, scene_option=self._depth_option)
                segmentation = renderer.render()
                renderer.disable_segmentation_rendering()
                ids, kinds = segmentation[..., 0], segmentation[..., 1]
                task = (kinds == int(mujoco.mjtObj.mjOBJ_GEOM)) & self._task_geom[np.clip(ids, 0, None)]
                images[f"{name}_mask"] = (task.astype(np.uint8) * 255)[..., None]
        return images

    @check_if_not_connected
    def get_observation(self) -> dict[str, Any]:
        scene = self._env.unwrapped
        observation: dict[str, Any] = {key: float(q) for key, q in zip(JOINT_KEYS, scene.joint_positions)}
        observation[GRIPPER_STATE_KEY] = scene.gripper_opening
        observation.update(self._render())
        return observation

    # ------------------------------------------------------------------ action
    def _command(self, action: dict[str, Any]) -> tuple[np.ndarray, float]:
        """(joint targets, gripper command) of an action dict, or ValueError saying what is wrong.

        ``gripper_close.pos`` may be left out (the last command holds), and ``gripper.pos``
        (the observed opening) is ignored: LeRobot's return to the initial position sends
        the observed ``.pos`` values back as an action.
        """
        expected = list(self.action_features)
        unknown = sorted(set(action) - set(expected) - {GRIPPER_STATE_KEY})
        missing = [key for key in JOINT_KEYS if key not in action]
        if unknown or missing:
            raise ValueError(
                f"kadp_sim actions are {expected} (gripper_close.pos optional); "
                f"got unknown keys {unknown} and missing keys {missing}"
            )
        joints = np.array([float(action[key]) for key in JOINT_KEYS])
        gripper = float(action.get(GRIPPER_ACTION_KEY, self._gripper_command))
        bad = [key for key, value in zip((*JOINT_KEYS, GRIPPER_ACTION_KEY), (*joints, gripper)) if not math.isfinite(value)]
        if bad:
            raise ValueError(f"kadp_sim actions must be finite; {bad} are not: {dict(action)}")
        return joints, gripper

    @check_if_not_connected
    def send_action(self, action: dict[str, Any]) -> dict[str, float]:
        """One simulation step (0.1 s) toward the targets; returns the command applied.

        After the last of ``num_episodes`` episodes the arm holds still and the last
        command is returned.
        """
        joints, gripper = self._command(action)
        if self.finished:
            return dict(self._last_sent or {})
        self._gripper_command = gripper
        _, _, terminated, truncated, info = self._env.step(np.append(joints, gripper))
        scene = self._env.unwrapped
        applied = scene.data.ctrl[scene.arm_actuators]
        sent = {key: float(q) for key, q in zip(JOINT_KEYS, applied)}
        sent[GRIPPER_ACTION_KEY] = 1.0 if gripper >= GRIPPER_CLOSE_THRESHOLD else 0.0
        self._last_sent = sent
        self._steps += 1
        self._episode_log.step(info)
        if terminated or truncated:
            self._end_episode(info)
        return sent

    # ------------------------------------------------------------------ the policy's cloud
    @check_if_not_connected
    def depth_cameras(self) -> list[DepthCameraSpec]:
        """The cameras as the depth step sees them: keys, intrinsics, poses, masks."""
        scene = self._env.unwrapped
        return [scene_camera_spec(scene.model, scene.data, name, c) for name, c in self.config.cameras.items()]


def sim_depth_cameras(config: KADPSimRobotConfig) -> list[DepthCameraSpec]:
    """The depth cameras of a kadp_sim robot with ``config``, as exact calibrations.

    The cameras are fixed in the scene, so their poses are read from the task's model
    after a reset, without rendering anything.
    """
    env = make_sim_env(config)
    try:
        env.reset(seed=config.seed)
        scene = env.unwrapped
        return [scene_camera_spec(scene.model, scene.data, name, c) for name, c in config.cameras.items()]
    finally:
        env.close()


def depth_step(
    config: KADPSimRobotConfig,
    num_points: int,
    crop_low: tuple[float, float, float] | list[float] = DEFAULT_CROP_LOW,
    crop_high: tuple[float, float, float] | list[float] = DEFAULT_CROP_HIGH,
    max_depth: float | None = None,
) -> DepthToPointCloudProcessorStep:
    """The ``kadp_depth_to_pointcloud`` step for a kadp_sim robot's cameras; ``max_depth``
    (metres) defaults to the cameras' range."""
    from lerobot_kadp.policy.depth_pointcloud import DepthToPointCloudProcessorStep

    return DepthToPointCloudProcessorStep(
        cameras=sim_depth_cameras(config), num_points=num_points, crop_low=list(crop_low),
        crop_high=list(crop_high), max_depth=config.max_range if max_depth is None else max_depth,
    )


def add_sim_depth_step(
    checkpoint: Path | str,
    output: Path | str,
    config: KADPSimRobotConfig,
    crop_low: tuple[float, float, float] | list[float] = DEFAULT_CROP_LOW,
    crop_high: tuple[float, float, float] | list[float] = DEFAULT_CROP_HIGH,
    max_depth: float | None = None,
    overwrite: bool = False,
) -> Path:
    """:func:`~lerobot_kadp.policy.depth_checkpoint.add_depth_step` for a kadp_sim robot's
    cameras (``max_depth`` defaults to their range): the copy runs with
    ``lerobot-rollout --robot.type=kadp_sim`` and these ``--robot.*`` settings."""
    from lerobot_kadp.policy.depth_checkpoint import add_depth_step

    return add_depth_step(
        checkpoint, output, sim_depth_cameras(config), config.max_range if max_depth is None else max_depth,
        crop_low, crop_high, overwrite,
    )


def tasks_described_as(descriptions: Sequence[str]) -> list[str]:
    """The kadp_sim tasks (gym_kadp ids) whose ``task_description`` is one of ``descriptions``."""
    from importlib import import_module

    from gym_kadp import TASKS

    found = []
    for task in scene_tasks():
        module_name, class_name = TASKS[task][0].split(":")
        if getattr(getattr(import_module(module_name), class_name), "task_description", None) in descriptions:
            found.append(task)
    return found


SIMULATED_TASK_LOOKUPS.append(tasks_described_as)
