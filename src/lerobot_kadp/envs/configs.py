"""LeRobot env type ``kadp``: the gym_kadp suite (Panda and SO-101 tasks) in lerobot-train and lerobot-eval.

``--env.type=kadp --env.task=PutCubeInCabinet-v0`` makes LeRobot build
``gym_kadp/PutCubeInCabinet-v0`` with the keyword arguments below; ``features`` and
``features_map`` name the same keys that ``kadp-collect`` writes into datasets, so a
policy trained on recorded demonstrations reads the simulator's observations unchanged.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from gym_kadp.interface import OBS_TYPES, observes_pixels, observes_pointcloud

from lerobot_kadp.errors import SettingError
from lerobot_kadp.feature_keys import POINTCLOUD_KEY

ENV_TYPE = "kadp"
NUM_JOINTS = 7
"""The Panda's arm joints (the default task's robot); :func:`task_num_joints` gives any task's."""


def known_tasks() -> list[str]:
    from gym_kadp import TASKS

    return sorted(TASKS)


def task_num_joints(task: str) -> int:
    """Arm joints of the robot ``task`` runs (7 for the Panda tasks, 5 for the SO-101's)."""
    from gym_kadp import task_robot

    from lerobot_kadp.kinematics.registry import get_description

    return len(get_description(task_robot(task)).joint_names)


def make_task_env(gym_id: str, kwargs: dict[str, Any]) -> gym.Env:
    """``gym.make(gym_id, **kwargs)`` after importing ``gym_kadp``, which registers the tasks.

    LeRobot's async vector envs build each env in a fresh ``forkserver`` worker process,
    where nothing has imported ``gym_kadp`` yet; a module-level function (picklable, unlike
    a closure over the config) that imports it first works in any process.
    """
    import gym_kadp  # noqa: F401

    return gym.make(gym_id, **kwargs)


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class KADPEnvConfig(EnvConfig):
    """Settings of a gym_kadp task as LeRobot sees it.

    Args:
        task: one of :func:`known_tasks`, e.g. ``"PickCube-v0"``.
        obs_type: ``"pointcloud"`` (joints and cloud), ``"pointcloud_pixels"`` (and camera frames)
            or ``"pixels"`` (joints and camera frames, no cloud).
        num_points: points per point cloud.
        pointcloud_cameras / pointcloud_resolution: the depth cameras rays are cast from;
            None keeps the task's own default (the one ``kadp-collect`` records with).
        include_robot: keep the robot's own surface in the point cloud.
        object_point_share: share of the cloud's points sampled on the task's manipulated
            objects; None keeps the task's default (the one ``kadp-collect`` records with).
        pixel_cameras: cameras rendered for ``pixels`` and for lerobot-eval's videos; every
            task's ``overview`` frames the whole arm and what decides the task.
        image_width / image_height: rendered frame size.
        episode_length: override of the task's step limit (None keeps it).
        episode_log: a file that gets one JSON line per finished episode (seed, success,
            steps with arm-scene and robot-scene contact), which lerobot-eval does not keep.
        placement: PickCube only: ``demo5``, ``demo13`` or ``eval25`` pins the cube to the
            paper's placement protocol (episode seed i uses position i modulo the set).
    """

    task: str | None = "PickCube-v0"
    fps: int = 10
    obs_type: str = "pointcloud"
    num_points: int = 1024
    pointcloud_cameras: tuple[str, ...] | None = None
    pointcloud_resolution: tuple[int, int] | None = None
    include_robot: bool = False
    object_point_share: float | None = None
    pixel_cameras: tuple[str, ...] = ("overview",)
    image_width: int = 256
    image_height: int = 256
    render_mode: str = "rgb_array"
    episode_length: int | None = None
    placement: str | None = None
    episode_log: str | None = None
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        tasks = known_tasks()
        if self.task not in tasks:
            raise SettingError(f"Unknown kadp task {self.task!r}; known tasks: {tasks}")
        if self.obs_type not in OBS_TYPES:
            raise SettingError(f"obs_type must be one of {list(OBS_TYPES)}, got {self.obs_type!r}")
        if self.object_point_share is not None and not 0.0 <= self.object_point_share <= 1.0:
            raise SettingError(f"object_point_share must be in [0, 1] (or unset), got {self.object_point_share}")
        if self.placement is not None and self.task != "PickCube-v0":
            raise SettingError(f"placement is a PickCube-v0 option, not one of {self.task!r}")
        num_joints = task_num_joints(self.task)
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(num_joints + 1,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(num_joints + 1,)),
        }
        self.features_map = {ACTION: ACTION, "agent_pos": OBS_STATE}
        if observes_pointcloud(self.obs_type):
            self.features["pointcloud"] = PolicyFeature(type=FeatureType.ENV, shape=(self.num_points, 3))
            self.features_map["pointcloud"] = POINTCLOUD_KEY
        if observes_pixels(self.obs_type):
            for camera in self.pixel_cameras:
                key = f"pixels/{camera}"
                self.features[key] = PolicyFeature(
                    type=FeatureType.VISUAL, shape=(self.image_height, self.image_width, 3)
                )
                self.features_map[key] = f"{OBS_IMAGES}.{camera}"

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{"kadp": {0: vector env of ``n_envs`` copies of the task}}, as LeRobot's base class builds it.

        The difference: every copy is built by :func:`make_task_env`, so async workers
        register the tasks themselves. Sub-envs autoreset in the same step (LeRobot's
        rollout freezes finished ones and reads ``final_info``).
        """
        factory = functools.partial(
            make_task_env, self.gym_id, {"disable_env_checker": self.disable_env_checker, **self.gym_kwargs}
        )
        if use_async_envs and n_envs > 1:
            vector = gym.vector.AsyncVectorEnv(
                [factory] * n_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, context="forkserver"
            )
        else:
            vector = gym.vector.SyncVectorEnv([factory] * n_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        return {self.type: {0: vector}}

    @property
    def gym_kwargs(self) -> dict:
        kwargs = {
            "obs_type": self.obs_type,
            "num_points": self.num_points,
            "include_robot": self.include_robot,
            "pixel_cameras": tuple(self.pixel_cameras),
            "image_size": (self.image_width, self.image_height),
            "render_mode": self.render_mode,
        }
        if self.pointcloud_cameras is not None:
            kwargs["pointcloud_cameras"] = tuple(self.pointcloud_cameras)
        if self.object_point_share is not None:
            kwargs["object_point_share"] = float(self.object_point_share)
        if self.pointcloud_resolution is not None:
            kwargs["pointcloud_resolution"] = tuple(self.pointcloud_resolution)
        if self.placement is not None:
            kwargs["placement"] = self.placement
        if self.episode_log is not None:
            kwargs["episode_log"] = str(self.episode_log)
        if self.episode_length is not None:
            kwargs["max_episode_steps"] = self.episode_length
        return kwargs
