"""Recording scripted-expert demonstrations into a LeRobotDataset (v3).

Only successful episodes are written, each as soon as it ends and in one atomic step
(:class:`~lerobot_kadp.data.durable_dataset.DurableDataset`), so that a recording stopped
at any instant, by SIGKILL too, leaves a dataset LeRobot reads with every episode it
reported as kept. A small sidecar file in the dataset folder (``kadp_collect.json``,
committed together with each episode) remembers the settings, the next seed and the seed
of every kept episode, so that running the same command again continues the recording
instead of overwriting or repeating it. One process at a time writes a dataset (a lock
file ``<root>.lock`` beside it).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import gymnasium as gym
import numpy as np
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE
from tqdm import tqdm

from lerobot_kadp.data.durable_dataset import (
    DamagedDatasetError,
    DurableDataset,
    inspect_dataset,
)
from lerobot_kadp.data.safe_files import WriterBusyError, WriterLock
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
    action_noise: float = 0.0
    """Standard deviation (rad) of the noise injected into the expert's executed arm targets
    (see ``gym_kadp.experts.base.run_episode``); 0 for clean demonstrations."""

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


logger = logging.getLogger(__name__)


def _read_progress(root: Path) -> dict | None:
    path = root / PROGRESS_FILE
    return json.loads(path.read_text()) if path.is_file() else None


@dataclass(frozen=True)
class Progress:
    """Where a recording's seeds stand, as its progress file says.

    ``next_seed`` is the first seed not yet tried, ``attempts`` the episodes tried,
    ``kept`` the successful ones in the dataset and ``kept_seeds`` their seeds in order
    (None for a recording made before they were noted).
    """

    next_seed: int
    attempts: int
    kept: int
    kept_seeds: tuple[int, ...] | None

    def after(self, seed: int, kept: bool) -> Progress:
        """The progress once ``seed`` has been tried, its episode kept or not."""
        seeds = self.kept_seeds
        if kept and seeds is not None:
            seeds = (*seeds, seed)
        return Progress(seed + 1, self.attempts + 1, self.kept + int(kept), seeds)

    def text(self, settings: RecordingSettings) -> str:
        """The progress file's content."""
        payload = {"settings": asdict(settings), "next_seed": self.next_seed, "attempts": self.attempts,
                   "kept": self.kept}
        if self.kept_seeds is not None:
            payload["kept_seeds"] = list(self.kept_seeds)
        return json.dumps(payload, indent=2)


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


@dataclass
class Recording:
    """An open recording: its dataset, settings and :class:`Progress` (the one on disk)."""

    store: DurableDataset
    settings: RecordingSettings
    progress: Progress

    def keep(self, frames: Iterator[dict], seed: int) -> None:
        """Add the successful episode of ``seed`` and the progress that counts it, in one step.

        Raises:
            Whatever stops the write (then neither is on disk and ``progress`` is unchanged).
        """
        after = self.progress.after(seed, kept=True)
        self.store.append_episode(frames, {PROGRESS_FILE: after.text(self.settings)})
        self.progress = after

    def skip(self, seed: int) -> None:
        """Count the failed attempt of ``seed`` in the progress file."""
        after = self.progress.after(seed, kept=False)
        self.store.write_sidecar(PROGRESS_FILE, after.text(self.settings))
        self.progress = after


def open_dataset(
    repo_id: str,
    root: Path,
    settings: RecordingSettings,
    resume: bool,
    description=None,
) -> Recording:
    """Create the dataset, or reopen it to continue; never overwrite an existing one.

    The caller holds ``root``'s :class:`~lerobot_kadp.data.safe_files.WriterLock`.
    ``description`` (the env's robot) names the features; None keeps the Panda's. On
    resume, the episodes the dataset really holds count: a progress file that says more
    (a recording killed between its writes by an older kadp-collect) is corrected, and
    the seeds it had already tried are not tried again.

    Raises:
        RecordingError: an existing dataset without ``resume``, one recorded with other
            settings, or one LeRobot cannot read (nothing is changed).
    """
    store = DurableDataset(repo_id, root)
    store.recover()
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
        try:
            held = inspect_dataset(root).episodes
        except DamagedDatasetError as error:
            raise RecordingError(
                f"{root} cannot be continued: {error}. An older kadp-collect killed mid-write leaves such a "
                "folder; record into a new --root (nothing was changed)"
            ) from None
        return Recording(store, settings, _reconciled(root, progress, held))
    state_names, action_names, robot_type = (STATE_NAMES, ACTION_NAMES, "panda") if description is None else (
        feature_names_of(description)
    )
    features = dataset_features(
        settings.num_points, settings.cameras, settings.image_size, settings.video, state_names, action_names
    )
    recording = Recording(store, settings, Progress(settings.seed_start, 0, 0, ()))
    store.create(features, FPS, robot_type, settings.video, {PROGRESS_FILE: recording.progress.text(settings)})
    return recording


def _reconciled(root: Path, progress: dict, held: int) -> Progress:
    """The progress of a dataset that holds ``held`` episodes, from a progress file that may disagree.

    A file that counts more episodes than the dataset holds (an older kadp-collect killed
    between its two writes) is corrected to what the dataset holds, its next seed kept, so
    that no seed is tried twice.

    Raises:
        RecordingError: the dataset holds more episodes than the progress file knows of
            (their seeds are unknown, so continuing could record one twice).
    """
    kept, seeds = int(progress["kept"]), progress.get("kept_seeds")
    if held > kept:
        raise RecordingError(
            f"{root} holds {held} episodes but its {PROGRESS_FILE} counts {kept}: the seeds of the others are "
            "unknown, so continuing could record a demonstration twice. Record into a new --root"
        )
    if held < kept:
        logger.warning("%s: %s counts %d kept episodes but the dataset holds %d; continuing from the %d it holds "
                       "(seeds from %d on, none tried again)", root, PROGRESS_FILE, kept, held, held,
                       progress["next_seed"])
    return Progress(int(progress["next_seed"]), int(progress["attempts"]), held,
                    None if seeds is None else tuple(seeds[:held]))


def make_recording_env(task: str, num_points: int, cameras: tuple[str, ...], image_size: int,
                       placement: str | None = None, env_kwargs: dict | None = None) -> gym.Env:
    """The ``gym_kadp/<task>`` env a recording observes: ``num_points`` per cloud (at least
    1 is simulated), ``cameras``' RGB frames ``image_size`` pixels square, ``placement``.

    Raises:
        RecordingError: the env refuses these settings (e.g. an unknown camera).
    """
    kwargs = {**(env_kwargs or {}), "num_points": max(num_points, 1)}
    if cameras:
        kwargs.update(obs_type="pointcloud_pixels", pixel_cameras=tuple(cameras), image_size=(image_size, image_size))
    if placement is not None:
        kwargs["placement"] = placement
    try:
        return gym.make(f"gym_kadp/{task}", **kwargs)
    except ValueError as error:
        raise RecordingError(str(error)) from None


def recording_settings(env: gym.Env, task: str, num_points: int, cameras: tuple[str, ...], image_size: int,
                       video: bool, placement: str | None, seed_start: int,
                       expert: ScriptedExpert, action_noise: float = 0.0) -> RecordingSettings:
    """The settings of a recording of ``env`` (made by :func:`make_recording_env`) by ``expert``."""
    return RecordingSettings(
        task, num_points, bool(cameras) and video, ",".join(cameras), placement, seed_start,
        float(getattr(env.unwrapped, "object_point_share", 0.0)), expert.revision,
        image_size if cameras else RecordingSettings.image_size, float(action_noise),
    )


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
    on_writer_busy: Callable[[WriterBusyError], object] | None = None,
    action_noise: float = 0.0,
) -> dict:
    """Record until ``episodes`` successful episodes exist; returns the summary figures.

    ``num_points`` 0 records no point cloud; ``cameras`` are the task's cameras whose RGB
    frames are recorded (``image_size`` pixels square), as video when ``video`` else as
    image files. ``expert`` replaces the task's registered scripted expert (e.g. one built
    with other settings, for an ablation of the demonstrations). ``action_noise`` (rad, >= 0)
    executes the expert's arm targets with correlated noise while the dataset keeps the
    expert's own actions, so that the demonstrations cover states off the plan, each labelled
    with the way back to it; a recording keeps one noise level throughout.

    One process at a time records into ``root``: the dataset's lock file ``<root>.lock``
    is held throughout; each kept episode is written with its progress in one atomic step.
    Another live writer of ``root`` is refused, or, with ``on_writer_busy``, waited for:
    the callable is told who writes it, and the recording then continues (or finds complete)
    what that writer left, as ``resume`` does.

    Raises:
        RecordingError: an unknown task or camera, a count below 1, nothing to record, an
            existing dataset that cannot be continued with these settings, another live
            process writing ``root`` without ``on_writer_busy`` (its PID and command named),
            or an expert frame holding NaN or inf.
    """
    import gym_kadp
    from gym_kadp.experts.registry import make_expert

    if task not in gym_kadp.TASKS:
        raise RecordingError(f"Unknown task {task!r}; known tasks: {sorted(gym_kadp.TASKS)}")
    if episodes < 1:
        raise RecordingError(f"--episodes must be >= 1, got {episodes}")
    if num_points < 0 or image_size < 1:
        raise RecordingError(f"--num-points must be >= 0 and --image-size >= 1, got {num_points} and {image_size}")
    if not (math.isfinite(action_noise) and action_noise >= 0.0):
        raise RecordingError(f"--action-noise must be a finite standard deviation >= 0 (rad), got {action_noise}")
    cameras = tuple(cameras)
    if not num_points and not cameras:
        raise RecordingError("nothing to observe: record a point cloud (--num-points > 0) or cameras (--cameras)")
    expert = expert if expert is not None else make_expert(task)
    try:
        lock = WriterLock(root, on_busy=on_writer_busy)
        with lock:
            resume = resume or lock.waited  # the writer waited for may have started it
            env = make_recording_env(task, num_points, cameras, image_size, placement, env_kwargs)
            try:
                settings = recording_settings(env, task, num_points, cameras, image_size, video, placement,
                                              seed_start, expert, action_noise)
                recording = open_dataset(repo_id, root, settings, resume, recorded_arm(env, task))
                return _record_episodes(env, expert, recording, episodes, max_attempts, progress)
            finally:
                env.close()
    except WriterBusyError as error:
        raise RecordingError(f"{error} (nothing was changed)") from None


def _record_episodes(env, expert: ScriptedExpert, recording: Recording, episodes: int, max_attempts: int | None,
                     progress: bool) -> dict:
    """:func:`record`'s loop, run while this process holds the dataset's writer lock."""
    from gym_kadp.experts.base import run_episode

    settings = recording.settings
    limit = max_attempts if max_attempts is not None else 3 * episodes + 10
    started = time.perf_counter()
    session_attempts = session_kept = 0
    bar = tqdm(total=episodes, initial=min(recording.progress.kept, episodes), desc=f"{settings.task} demos",
               unit="ep", disable=not progress)
    try:
        while recording.progress.kept < episodes and session_attempts < limit:
            seed = recording.progress.next_seed
            record_ = run_episode(env, expert, seed=seed, finish_plan=True, action_noise=settings.action_noise)
            session_attempts += 1
            if record_.success:
                frames = episode_frames(record_, env.unwrapped.task_description, settings, recording.progress.kept,
                                        seed)
                recording.keep(frames, seed)
                session_kept += 1
                bar.update(1)
            else:
                recording.skip(seed)
            bar.set_postfix(success=f"{session_kept / session_attempts:.0%}", refresh=False)
    finally:
        bar.close()
    kept, attempts = recording.progress.kept, recording.progress.attempts
    return {
        "episodes_kept": kept,
        "attempts": attempts,
        "expert_success_rate": kept / attempts if attempts else 0.0,
        "seconds": round(time.perf_counter() - started, 1),
        "root": str(recording.store.root),
        "repo_id": recording.store.repo_id,
        "complete": kept >= episodes,
    }


def episode_frames(episode, task_description: str, settings: RecordingSettings, episode_index: int,
                   seed: int) -> Iterator[dict]:
    """The frames of one expert episode as LeRobot ``add_frame`` dicts (task included).

    ``episode_index`` (the episode's index in the dataset) and ``seed`` only name the frame
    in an error.

    Raises:
        RecordingError: a state, action or cloud that holds NaN or inf (nothing of the
            episode is written).
    """
    for frame_index, (observation, action) in enumerate(zip(episode.observations, episode.actions)):
        frame = {
            OBS_STATE: np.asarray(observation["agent_pos"], dtype=np.float32),
            ACTION: np.asarray(action, dtype=np.float32),
        }
        if settings.num_points:
            frame[POINTCLOUD_KEY] = np.asarray(observation["pointcloud"], dtype=np.float32)
        for key, values in frame.items():
            if not np.isfinite(values).all():
                raise RecordingError(
                    f"episode {episode_index} (seed {seed}), frame {frame_index}: '{key}' contains NaN or inf; "
                    f"the {settings.task} expert must produce finite values (nothing of the episode was written)"
                )
        for camera in settings.cameras:
            frame[f"{OBS_IMAGES}.{camera}"] = observation["pixels"][camera]
        frame["task"] = task_description
        yield frame
