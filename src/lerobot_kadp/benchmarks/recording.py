"""``kadp-bench recording``: what kadp-collect's durable episode write costs per episode.

The expert's episodes are simulated once and kept in memory; then the same frames are
written, in the same run, by each writer:

- ``lerobot``: LeRobot's writer as kadp-collect used it before: one ``LeRobotDataset``,
  ``save_episode`` per episode (cameras encoded in parallel processes), ``finalize`` once at
  the end; killed before that, the folder cannot be read;
- ``lerobot_in_process``: the same with the videos encoded in this process, as the durable
  write does (no encoder processes that outlive a killed writer);
- ``durable``: :class:`~lerobot_kadp.data.durable_dataset.DurableDataset`, each episode
  committed whole (staging copy, LeRobot resume + finalize, fsync, atomic exchange).

The writers take turns episode by episode (in a rotating order, so that each meets the
same machine noise). Seconds per episode are the median over the episodes (the ``lerobot``
writers' one ``finalize`` is spread over them); the simulation's seconds per episode set
them in proportion.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

WRITERS = ("lerobot", "lerobot_in_process", "durable")
WRITER_LABELS = {
    "lerobot": "LeRobot writer, finalize at the end (before)",
    "lerobot_in_process": "the same, videos encoded in this process",
    "durable": "durable: each episode committed whole (now)",
}


def _simulate(task: str, episodes: int, num_points: int, cameras: tuple[str, ...], image_size: int, seed: int):
    """(settings, features, robot type, task description, [(seed, episode record)], seconds per simulated episode)."""
    from gym_kadp.experts.base import run_episode
    from gym_kadp.experts.registry import make_expert

    from lerobot_kadp.data.recording import (
        dataset_features,
        feature_names_of,
        make_recording_env,
        recorded_arm,
        recording_settings,
    )

    expert = make_expert(task)
    env = make_recording_env(task, num_points, cameras, image_size)
    try:
        settings = recording_settings(env, task, num_points, cameras, image_size, True, None, seed, expert)
        state_names, action_names, robot_type = feature_names_of(recorded_arm(env, task))
        features = dataset_features(num_points, settings.cameras, image_size, True, state_names, action_names)
        kept, seconds = [], []
        for attempt in range(seed, seed + 3 * episodes + 10):
            started = time.perf_counter()
            record = run_episode(env, expert, seed=attempt, finish_plan=True)
            seconds.append(time.perf_counter() - started)
            if record.success:
                kept.append((attempt, record))
                if len(kept) == episodes:
                    break
        description = env.unwrapped.task_description
    finally:
        env.close()
    return settings, features, robot_type, description, kept, statistics.median(seconds)


def run_recording_benchmark(
    task: str = "PickCube-v0",
    episodes: int = 3,
    num_points: int = 128,
    cameras: tuple[str, ...] = ("front", "wrist"),
    image_size: int = 96,
    seed: int = 0,
) -> dict:
    """Seconds per episode of each writer on the same ``episodes`` expert episodes.

    Raises:
        RuntimeError: the expert kept fewer than ``episodes`` episodes in its attempts.

    One function on purpose: it is the measurement protocol, read top to bottom; the order of
    the timed calls is part of what it measures.
    """
    import gym_kadp  # noqa: F401  (registers the tasks)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_kadp.data.durable_dataset import DurableDataset
    from lerobot_kadp.data.recording import FPS, episode_frames

    settings, features, robot_type, description, kept, simulation_s = _simulate(
        task, episodes, num_points, tuple(cameras), image_size, seed
    )
    if len(kept) < episodes:
        raise RuntimeError(f"the {task} expert kept {len(kept)} of the {episodes} episodes asked for")

    def frames(index: int):
        episode_seed, record = kept[index]
        return episode_frames(record, description, settings, index, episode_seed)

    figures: dict = {
        "settings": {"task": task, "episodes": episodes, "num_points": num_points, "cameras": list(cameras),
                     "image_size": image_size, "video": bool(cameras), "seed": seed},
        "frames_per_episode": [len(record.actions) for _, record in kept],
        "simulation_s_per_episode": simulation_s,
        "writers": {},
    }
    with tempfile.TemporaryDirectory(prefix="kadp_bench_recording_") as scratch:
        datasets, created = {}, {}
        for name in WRITERS:
            root, started = Path(scratch) / name, time.perf_counter()
            if name == "durable":
                datasets[name] = DurableDataset(f"local/{name}", root)
                datasets[name].create(features, FPS, robot_type, settings.video, {})
            else:
                datasets[name] = LeRobotDataset.create(f"local/{name}", fps=FPS, features=features, root=root,
                                                       robot_type=robot_type, use_videos=settings.video)
            created[name] = time.perf_counter() - started
        seconds: dict[str, list[float]] = {name: [] for name in WRITERS}
        for index in range(episodes):
            # The writers take turns episode by episode, in a rotating order: the same machine noise for each.
            for name in WRITERS[index % len(WRITERS):] + WRITERS[: index % len(WRITERS)]:
                started = time.perf_counter()
                if name == "durable":
                    datasets[name].append_episode(frames(index), {})
                else:
                    for frame in frames(index):
                        datasets[name].add_frame(frame)
                    datasets[name].save_episode(parallel_encoding=name == "lerobot")
                seconds[name].append(time.perf_counter() - started)
        for name in WRITERS:
            finalize_s = 0.0
            if name != "durable":
                started = time.perf_counter()
                datasets[name].finalize()
                finalize_s = time.perf_counter() - started
            figures["writers"][name] = {
                "s_per_episode": statistics.median(seconds[name]) + finalize_s / episodes,
                "episode_s": [round(value, 4) for value in seconds[name]],
                "create_s": round(created[name], 3),
                "finalize_s": round(finalize_s, 4),
            }
    writers = figures["writers"]
    overhead = writers["durable"]["s_per_episode"] - writers["lerobot"]["s_per_episode"]
    figures["durable_overhead_s_per_episode"] = overhead
    figures["durable_overhead_share_of_episode"] = overhead / (simulation_s + writers["lerobot"]["s_per_episode"])
    return figures


def format_recording_table(figures: dict) -> str:
    """The figures of :func:`run_recording_benchmark` as a small table."""
    settings = figures["settings"]
    cameras = (f"cameras {','.join(settings['cameras'])} ({settings['image_size']} px, video)"
               if settings["cameras"] else "no cameras")
    frames = figures["frames_per_episode"]
    lines = [
        (f"kadp-bench recording: {settings['task']}, {settings['num_points']} points, {cameras}, "
         f"{settings['episodes']} episodes of {min(frames)}-{max(frames)} frames"),
        f"  {'writer':<48} {'s/episode':>10}",
    ]
    for name in WRITERS:
        lines.append(f"  {WRITER_LABELS[name]:<48} {figures['writers'][name]['s_per_episode']:>10.3f}")
    lines.append(
        f"  durable write: {figures['durable_overhead_s_per_episode']:+.3f} s per episode = "
        f"{figures['durable_overhead_share_of_episode']:+.1%} of an episode's recording "
        f"(simulation {figures['simulation_s_per_episode']:.2f} s per episode)"
    )
    return "\n".join(lines)
