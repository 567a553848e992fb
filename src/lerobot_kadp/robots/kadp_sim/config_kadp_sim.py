"""Settings of ``kadp_sim``: gym_kadp's MuJoCo Panda as a LeRobot robot type.

``--robot.type=kadp_sim`` resolves to :class:`KADPSimRobotConfig` once the plugin is
imported (LeRobot's CLIs discover ``lerobot_policy_kadp``); LeRobot then builds the robot
from the class of the same name without ``Config`` in :mod:`lerobot_kadp.robots.kadp_sim.kadp_sim`. This
module stays light (no MuJoCo scene, no gym_kadp task) because every LeRobot CLI imports
it; the task names are checked only when a config is made.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.robots.config import RobotConfig

from lerobot_kadp.errors import SettingError

ROBOT_TYPE = "kadp_sim"
NUM_JOINTS = 7
JOINT_KEYS = [f"joint{i}.pos" for i in range(1, NUM_JOINTS + 1)]
GRIPPER_STATE_KEY = "gripper.pos"
"""Finger distance in metres (0 closed, 0.08 fully open): what KADP's state reads."""
GRIPPER_ACTION_KEY = "gripper_close.pos"
"""Gripper command, closed at or above 0.5. LeRobot's rollout keeps only action keys
ending in ``.pos`` or ``.vel``, hence the suffix on a command that is not a position."""

DEFAULT_CAMERA_NAMES = ("front", "left", "right", "top", "back")
DEFAULT_CAMERA_SIZE = (96, 96)
"""gym_kadp's point-cloud cameras and their ray grid (``DEFAULT_POINTCLOUD_CAMERAS`` and
``DEFAULT_POINTCLOUD_RESOLUTION`` in ``gym_kadp.scene``, repeated here so that importing
this module does not load the task suite; a test keeps the two equal)."""

MAX_UINT16_METRES = 65.535
DEFAULT_MAX_RANGE = 10.0
MASK_OBJECTS = ("task", "manipulated")
"""What a camera mask keeps: every task geom, or only the bodies the task moves."""
"""Metres; farther surfaces read 0 ("no measurement"), about a RealSense D435's range."""


@dataclass
class KADPSimCameraConfig:
    """One simulated camera looking through a fixed camera of the gym_kadp scene.

    It always gives a depth image ``<name>_depth`` (H, W, 1) uint16 millimetres along the
    optical axis, 0 where nothing is measured, as LeRobot's RealSense camera does.

    Attributes:
        scene_camera: the scene camera it renders (``front``, ``left``, ``right``,
            ``top``, ``back``, ``overview``); None uses the camera's own name.
        width, height: image size in pixels (square pixels, the scene camera's vertical
            field of view).
        fps: the frame rate LeRobot asks every robot camera to declare; the simulator
            renders one frame per ``get_observation()`` whatever it says.
        rgb: also give a colour image ``<name>`` (H, W, 3) uint8.
        mask: also give ``<name>_mask`` (H, W, 1) uint8, 255 on the task's objects and
            fixtures (the geoms gym_kadp's point clouds are cast against), 0 elsewhere:
            the segmentation a real robot would need from a separate model.
    """

    scene_camera: str | None = None
    width: int = DEFAULT_CAMERA_SIZE[0]
    height: int = DEFAULT_CAMERA_SIZE[1]
    fps: int = 10
    rgb: bool = False
    mask: bool = False


def default_cameras() -> dict[str, KADPSimCameraConfig]:
    return {name: KADPSimCameraConfig() for name in DEFAULT_CAMERA_NAMES}


def is_scene_task(task: str) -> bool:
    """Whether ``task`` is a Panda task on gym_kadp's own scene (its cameras, 7 joints).

    The kitchen tasks wrap FrankaKitchen, whose model has none of the scene's cameras;
    their module (and gymnasium-robotics) is not imported just to find that out. Tasks for
    another arm (``gym_kadp.task_robot``) share the scene but not the Panda's joints.
    """
    from gym_kadp import TASKS, task_robot
    from gym_kadp.base import PandaTaskEnv

    module_name, class_name = TASKS[task][0].split(":")
    if module_name == "gym_kadp.tasks.kitchen" or task_robot(task) != "panda":
        return False
    task_class = getattr(importlib.import_module(module_name), class_name)
    return issubclass(task_class, PandaTaskEnv) and getattr(task_class, "robot_name", "panda") == "panda"


def scene_tasks() -> list[str]:
    """Every task :func:`is_scene_task` accepts (one that cannot be imported is left out)."""
    from gym_kadp import TASKS

    supported = []
    for task in TASKS:
        try:
            if is_scene_task(task):
                supported.append(task)
        except Exception:  # noqa: BLE001 - a list for an error message; the task asked for was checked
            continue
    return sorted(supported)


@RobotConfig.register_subclass(ROBOT_TYPE)
@dataclass(kw_only=True)
class KADPSimRobotConfig(RobotConfig):
    """A gym_kadp task driven as a robot: one simulation step per ``send_action``.

    Attributes:
        task: a gym_kadp task built on its own scene, e.g. ``PickCube-v0``.
        seed: seed of the first episode; episode k (from 0) uses ``seed + k``, as
            lerobot-eval numbers its episodes from ``--seed``.
        num_episodes: after this many finished episodes the robot stops moving and asks
            the running program to stop, as Ctrl+C would (lerobot-rollout then tears down
            normally); 0 runs episodes until the program ends.
        episode_steps: step limit of an episode (10 Hz steps); None keeps the task's.
            An episode also ends when the task succeeds; the next one starts at once.
        placement: PickCube-v0 only: ``demo5``, ``demo13`` or ``eval25`` (the paper's
            placement protocol, episode seed i uses position i of the set).
        cameras: the cameras by name (observation keys ``<name>_depth`` and, on request,
            ``<name>`` and ``<name>_mask``); by default gym_kadp's five point-cloud views
            at the resolution its training clouds are cast with.
        depth_sees_robot: False (default) renders depth without the robot's own body, as
            gym_kadp's ray caster ignores it, so the cloud built from depth matches the
            clouds a policy was trained on. True renders what a real camera sees (the arm
            in view and in front of objects); then give each camera ``mask: true`` so that
            only task geoms reach the cloud.
        max_range: metres; depth beyond it reads 0, as a depth camera's range ends.
        mask_objects: what a camera's mask keeps: ``task`` (the task's objects and
            fixtures, every geom gym_kadp's clouds are cast against) or ``manipulated``
            (only the bodies the task moves, e.g. PutCubeInCabinet-v0's cube: the depth
            counterpart of a cloud with ``object_point_share=1``, that task's default).
        episode_log: a file that gets one JSON line per finished episode (seed, steps,
            success, contact counts; gym_kadp's episode-log format); episodes cut short by
            the end of the program are not written.
    """

    task: str = "PickCube-v0"
    seed: int = 0
    num_episodes: int = 0
    episode_steps: int | None = None
    placement: str | None = None
    cameras: dict[str, KADPSimCameraConfig] = field(default_factory=default_cameras)
    depth_sees_robot: bool = False
    max_range: float = DEFAULT_MAX_RANGE
    episode_log: Path | None = None
    mask_objects: str = "task"

    def __post_init__(self) -> None:
        super().__post_init__()
        from gym_kadp import TASKS

        # Bad names fail here, when the command line is read, before any policy is loaded.
        if self.task not in TASKS:
            raise SettingError(f"Unknown kadp_sim task {self.task!r}; known gym_kadp tasks: {sorted(TASKS)}")
        if not is_scene_task(self.task):
            raise SettingError(
                f"kadp_sim drives the Panda tasks on gym_kadp's own scene; {self.task!r} is not one "
                f"(FrankaKitchen's scene, or another arm): supported tasks are {scene_tasks()}"
            )
        if self.mask_objects not in MASK_OBJECTS:
            raise SettingError(f"mask_objects must be one of {list(MASK_OBJECTS)}, got {self.mask_objects!r}")
        if self.placement is not None and self.task != "PickCube-v0":
            raise SettingError(f"placement is a PickCube-v0 option, not one of {self.task!r}")
        if self.num_episodes < 0:
            raise SettingError(f"num_episodes must be >= 0 (0: no limit), got {self.num_episodes}")
        if self.episode_steps is not None and self.episode_steps < 1:
            raise SettingError(f"episode_steps must be a positive number of steps (or unset), got {self.episode_steps}")
        if not (math.isfinite(self.max_range) and 0 < self.max_range <= MAX_UINT16_METRES):
            raise SettingError(
                f"max_range must be in (0, {MAX_UINT16_METRES}] metres (uint16 millimetres), got {self.max_range}"
            )
        if not self.cameras:
            raise SettingError("kadp_sim needs at least one camera: the policy's point cloud is built from depth")
        from gym_kadp.scene import DEFAULT_CAMERAS

        known = [camera.name for camera in DEFAULT_CAMERAS]
        for name, camera in self.cameras.items():
            if camera.scene_camera is None:
                camera.scene_camera = name
            if camera.scene_camera not in known:
                raise SettingError(f"camera {name!r}: unknown scene camera {camera.scene_camera!r}; the scene has {known}")
            if int(camera.width) < 1 or int(camera.height) < 1:
                raise SettingError(f"camera {name!r}: width and height must be positive pixels, got {camera.width} x {camera.height}")
        keys = [key for name in self.cameras for key in camera_keys(name, self.cameras[name])]
        clashes = sorted({key for key in keys if keys.count(key) > 1 or key in (*JOINT_KEYS, GRIPPER_STATE_KEY)})
        if clashes:
            raise SettingError(f"camera names give the observation keys {clashes} twice; rename the cameras")


def camera_keys(name: str, camera: KADPSimCameraConfig) -> list[str]:
    """Observation keys a camera produces: depth, then colour and mask when asked for."""
    return [f"{name}_depth"] + ([name] if camera.rgb else []) + ([f"{name}_mask"] if camera.mask else [])
