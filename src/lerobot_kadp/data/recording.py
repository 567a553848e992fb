"""Recording scripted-expert demonstrations into a LeRobotDataset (v3).

Only successful episodes are written, each as soon as it ends, so that an interrupted
recording leaves a dataset with every finished episode. A small sidecar file beside the
dataset remembers the settings and the next seed, so that running the same command
again continues the recording instead of overwriting or repeating it.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_kadp.feature_keys import POINTCLOUD_KEY

if TYPE_CHECKING:
    from gym_kadp.experts.base import ScriptedExpert

STATE_NAMES = [f"joint{i}" for i in range(1, 8)] + ["gripper_opening"]
ACTION_NAMES = [f"joint{i}_target" for i in range(1, 8)] + ["gripper_close"]
"""The Panda tasks' feature names (KADP's own units); an arm with a joint convention (the
SO-101) records under its convention's names, as its real datasets do."""
PROGRESS_FILE = "kadp_collect.json"
FPS = 10


DEFAULT_IMAGE_SIZE = 96
"""Side of the square camera frames recorded by default, in pixels: LeRobot's own image
policies train at this size on small datasets (its diffusion policy's PushT recipe), and a
ResNet-18 trunk on two 96 x 96 cameras keeps a training step on 2 CPU cores under a second."""


@dataclass(frozen=True)
class RecordingSettings:
    """What must stay the same for a recording to be continued.

    ``camera`` is the comma-separated list of recorded cameras ("" for none), ``video``
    whether their frames are stored as video (else as image files), ``num_points`` the
    cloud's size (0: no cloud).
    """

    task: str
    num_points: int
    video: bool
    camera: str
    placement: str | None
    seed_start: int
    object_point_share: float = 0.0
    """The cloud's share on the manipulated objects: a recording made with another share
    (another version of the task's default) must not be topped up with this one."""
    expert_revision: int = 1
    """The scripted expert's ``revision``: demonstrations of an older plan must not be mixed
    with the new one's (recordings from before the field existed are revision 1)."""
    image_size: int = 256
    """Side of the square camera frames (recordings from before the field existed: 256)."""

    @property
    def cameras(self) -> tuple[str, ...]:
        return tuple(name for name in self.camera.split(",") if name)


def dataset_features(
    num_points: int,
    cameras: tuple[str, ...],
    image_size: int,
    video: bool = True,
    state_names: list[str] | None = None,
    action_names: list[str] | None = None,
) -> dict:
    """The recorded features in lerobot-record's layout; the names default to the Panda's.

    ``num_points`` 0 records no cloud; each camera becomes ``observation.images.<camera>``,
    ``(image_size, image_size, 3)`` uint8, stored as video or as image files.
    """
    state_names = list(state_names or STATE_NAMES)
    action_names = list(action_names or ACTION_NAMES)
    features = {
        OBS_STATE: {"dtype": "float32", "shape": (len(state_names),), "names": state_names},
        ACTION: {"dtype": "float32", "shape": (len(action_names),), "names": action_names},
    }
    if num_points:
        features[POINTCLOUD_KEY] = {"dtype": "float32", "shape": (num_points, 3), "names": ["point", "xyz"]}
    for camera in cameras:
        features[f"{OBS_IMAGES}.{camera}"] = {
            "dtype": "video" if video else "image", "shape": (image_size, image_size, 3),
            "names": ["height", "width", "channels"],
        }
    return features


def _read_progress(root: Path) -> dict | None:
    path = root / PROGRESS_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def _write_progress(root: Path, settings: RecordingSettings, next_seed: int, attempts: int, kept: int) -> None:
    payload = {"settings": asdict(settings), "next_seed": next_seed, "attempts": attempts, "kept": kept}
    partial = root / (PROGRESS_FILE + ".partial")
    partial.write_text(json.dumps(payload, indent=2))
    partial.replace(root / PROGRESS_FILE)


class RecordingError(RuntimeError):
    """A recording that cannot start as asked (nothing was written)."""


def feature_names_of(description) -> tuple[list[str], list[str], str]:
    """(state names, action names, LeRobot robot type) a recording of ``description``'s arm uses."""
    convention = description.convention
    if convention is None:
        return STATE_NAMES, ACTION_NAMES, description.name
    return list(convention.state_names), list(convention.action_names), convention.robot_type or description.name


def recorded_arm(env, task: str):
    """The description of the arm ``env`` runs: the env's own, else the task's registered one.

    The kitchen envs build no description of their own, but their arm's joint-6 bound is
    not the Panda's; the dataset's ``robot_type`` tells the policy which arm it trains.
    """
    import gym_kadp

    from lerobot_kadp.kinematics.registry import get_description

    return getattr(env.unwrapped, "robot_description", None) or get_description(gym_kadp.task_robot(task))


def open_dataset(
    repo_id: str,
    root: Path,
    settings: RecordingSettings,
    resume: bool,
    description=None,
):
    """Create the dataset, or reopen it to continue; never overwrite an existing one.

    ``description`` (the env's robot) names the features; None keeps the Panda's."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    progress = _read_progress(root)
    if root.exists() and any(root.iterdir()):
        if not resume:
            raise RecordingError(
                f"A dataset already exists at {root}; pass --resume to add episodes to it, "
                "or choose another --root (nothing was changed)"
            )
        if progress is None:
            raise RecordingError(f"{root} holds files but no {PROGRESS_FILE}: not a kadp-collect recording")
        # Recordings from before a setting existed were made with its default.
        recorded = {**asdict(RecordingSettings("", 0, False, "", None, 0)), **progress["settings"]}
        if not recorded["video"]:
            recorded["camera"] = ""  # before 0.2, recordings without frames named the camera they never used
        if recorded["expert_revision"] != settings.expert_revision:
            raise RecordingError(
                f"{root} was recorded by revision {recorded['expert_revision']} of the {settings.task} "
                f"expert, which is now at revision {settings.expert_revision}: its demonstrations differ. "
                "Record into a new --root (nothing was changed)"
            )
        if recorded != asdict(settings):
            raise RecordingError(
                f"{root} was recorded with settings {recorded}, not {asdict(settings)}; "
                "use the same options to continue it"
            )
        dataset = LeRobotDataset.resume(repo_id, root=root)
        return dataset, progress["next_seed"], progress["attempts"], progress["kept"]
    state_names, action_names, robot_type = (STATE_NAMES, ACTION_NAMES, "panda") if description is None else (
        feature_names_of(description)
    )
    features = dataset_features(
        settings.num_points, settings.cameras, settings.image_size, settings.video, state_names, action_names
    )
    dataset = LeRobotDataset.create(
        repo_id, fps=FPS, features=features, root=root, robot_type=robot_type, use_videos=settings.video
    )
    _write_progress(root, settings, settings.seed_start, 0, 0)
    return dataset, settings.seed_start, 0, 0


def record(
    task: str,
    episodes: int,
    root: Path,
    repo_id: str,
    num_points: int = 1024,
    cameras: tuple[str, ...] = (),
    image_size: int = DEFAULT_IMAGE_SIZE,
    video: bool = True,
    placement: str | None = None,
    seed_start: int = 0,
    resume: bool = False,
    max_attempts: int | None = None,
    env_kwargs: dict | None = None,
    progress: bool = True,
    expert: ScriptedExpert | None = None,
) -> dict:
    """Record until ``episodes`` successful episodes exist; returns the summary figures.

    ``num_points`` 0 records no point cloud; ``cameras`` are the task's cameras whose RGB
    frames are recorded (``image_size`` pixels square), as video when ``video`` else as
    image files. ``expert`` replaces the task's registered scripted expert (e.g. one built
    with other settings, for an ablation of the demonstrations).

    Raises:
        RecordingError: an unknown task or camera, a count below 1, nothing to record, or
            an existing dataset that cannot be continued with these settings.
    """
    import gym_kadp  # noqa: F401  (registers the tasks)
    from gym_kadp.experts.base import run_episode
    from gym_kadp.experts.registry import make_expert

    if task not in gym_kadp.TASKS:
        raise RecordingError(f"Unknown task {task!r}; known tasks: {sorted(gym_kadp.TASKS)}")
    if episodes < 1:
        raise RecordingError(f"--episodes must be >= 1, got {episodes}")
    if num_points < 0 or image_size < 1:
        raise RecordingError(f"--num-points must be >= 0 and --image-size >= 1, got {num_points} and {image_size}")
    cameras = tuple(cameras)
    if not num_points and not cameras:
        raise RecordingError("nothing to observe: record a point cloud (--num-points > 0) or cameras (--cameras)")
    expert = expert if expert is not None else make_expert(task)
    kwargs = dict(env_kwargs or {})
    kwargs.update(num_points=max(num_points, 1))
    if cameras:
        kwargs.update(obs_type="pointcloud_pixels", pixel_cameras=cameras, image_size=(image_size, image_size))
    if placement is not None:
        kwargs["placement"] = placement
    try:
        env = gym.make(f"gym_kadp/{task}", **kwargs)
    except ValueError as error:
        raise RecordingError(str(error)) from None
    share = float(getattr(env.unwrapped, "object_point_share", 0.0))
    settings = RecordingSettings(
        task, num_points, bool(cameras) and video, ",".join(cameras), placement, seed_start, share, expert.revision,
        image_size if cameras else RecordingSettings.image_size,
    )
    try:
        dataset, seed, attempts, kept = open_dataset(repo_id, root, settings, resume, recorded_arm(env, task))
    except RecordingError:
        env.close()
        raise
    limit = max_attempts if max_attempts is not None else 3 * episodes + 10
    started = time.perf_counter()
    session_attempts = session_kept = 0
    bar = tqdm(total=episodes, initial=min(kept, episodes), desc=f"{task} demos", unit="ep", disable=not progress)
    try:
        while kept < episodes and session_attempts < limit:
            record_ = run_episode(env, expert, seed=seed, finish_plan=True)
            seed += 1
            attempts += 1
            session_attempts += 1
            if record_.success:
                _write_episode(dataset, record_, env.unwrapped.task_description, settings)
                kept += 1
                session_kept += 1
                bar.update(1)
            _write_progress(root, settings, seed, attempts, kept)
            bar.set_postfix(success=f"{session_kept / session_attempts:.0%}", refresh=False)
    finally:
        bar.close()
        dataset.finalize()
        env.close()
    return {
        "episodes_kept": kept,
        "attempts": attempts,
        "expert_success_rate": kept / attempts if attempts else 0.0,
        "seconds": round(time.perf_counter() - started, 1),
        "root": str(root),
        "repo_id": repo_id,
        "complete": kept >= episodes,
    }


def _write_episode(dataset, episode, task_description: str, settings: RecordingSettings) -> None:
    for observation, action in zip(episode.observations, episode.actions):
        frame = {
            OBS_STATE: np.asarray(observation["agent_pos"], dtype=np.float32),
            ACTION: np.asarray(action, dtype=np.float32),
            "task": task_description,
        }
        if settings.num_points:
            frame[POINTCLOUD_KEY] = np.asarray(observation["pointcloud"], dtype=np.float32)
        for camera in settings.cameras:
            frame[f"{OBS_IMAGES}.{camera}"] = observation["pixels"][camera]
        dataset.add_frame(frame)
    dataset.save_episode()
