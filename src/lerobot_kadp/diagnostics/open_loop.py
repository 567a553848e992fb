"""Open-loop replay: what checkpoints command along their own demonstrations, from recorded and from
freshly rendered observations.

Each demonstration of a ``kadp-collect`` recording is replayed in the simulator from its own
seed, with the recorded actions. At every step each checkpoint (KADP or any LeRobot policy)
is given the step's observation, processed as ``lerobot-eval`` processes it, and what it
commands is compared with the demonstration's action; the arm then moves by the recorded
action, so every checkpoint sees the demonstrated states and no error compounds. The
observation comes from two sources, at the same states and with the same sampling noise:

* ``recorded``: the dataset's stored frames and cloud (decoded from video, as training read them);
* ``rendered``: the simulator's frames and cloud at that step (what ``lerobot-eval`` gives).

Two questions are told apart: whether a checkpoint that fails in closed loop already errs
along its demonstrations (it has not fitted them, or it reads them imprecisely: compare it with
a checkpoint that succeeds), and whether what it is trained on differs from what it acts on
(video compression, a renderer change: the two sources then give different errors). Errors are
in the dataset's action units (radians for the Panda, degrees for the SO-101's joints), arm
joints apart from the gripper, and per third of the episode, so an error that grows towards
the grasp shows. ``state_drift`` is the largest gap between the replayed and the recorded
joint state: near zero when the replay is faithful.

    kadp-diagnose open-loop DATA_ROOT CHECKPOINT [CHECKPOINT ...] --episodes 0-4 --output replay.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_kadp.diagnostics.checkpoint_loading import load_as_lerobot_eval
from lerobot_kadp.diagnostics.closed_loop import parse_seeds
from lerobot_kadp.diagnostics.probe_record import write_probe_record

SOURCES = ("recorded", "rendered")
"""Where a step's observation comes from: the dataset's stored frames and cloud, or the simulator's."""

PHASES = 3
"""The episode is split into this many equal parts for the error by phase."""


def recording_settings(data_root: Path) -> dict[str, Any]:
    """The ``kadp-collect`` progress file of ``data_root``: its settings and the seed of each episode.

    A recording made before the files listed their seeds (``kept_seeds``) still gives them when
    it kept every seed it tried: seeds are tried one after another from ``seed_start``, so they
    are then ``seed_start`` to ``next_seed - 1``.

    Raises:
        ValueError: no progress file, or one that neither lists the seeds of its episodes nor
            kept every seed it tried.
    """
    from lerobot_kadp.data.recording import PROGRESS_FILE

    path = data_root / PROGRESS_FILE
    if not path.is_file():
        raise ValueError(f"{data_root} must be a kadp-collect recording ({PROGRESS_FILE} names each episode's seed, "
                         f"which a replay needs)")
    progress = json.loads(path.read_text())
    if progress.get("kept_seeds"):
        return progress
    start, kept = int(progress["settings"]["seed_start"]), int(progress["kept"])
    if int(progress["attempts"]) == kept and int(progress["next_seed"]) == start + kept:
        return {**progress, "kept_seeds": list(range(start, start + kept))}
    raise ValueError(f"{path} does not list its episodes' seeds (kept_seeds) and skipped some of the seeds it tried: "
                     "record it again with kadp-collect")


def recorded_cameras(settings: dict[str, Any]) -> tuple[str, ...]:
    """The cameras a recording with these progress-file ``settings`` holds frames of."""
    return tuple(name for name in settings["camera"].split(",") if name)


def recording_env_config(settings: dict[str, Any]) -> Any:
    """The ``kadp`` env config (a LeRobot ``EnvConfig``) that observes what a recording with these
    progress-file ``settings`` holds: its task, cloud size, cameras and frame size."""
    from lerobot_kadp.envs.configs import KADPEnvConfig

    cameras = recorded_cameras(settings)
    return KADPEnvConfig(
        task=settings["task"], obs_type="pointcloud_pixels" if cameras else "pointcloud",
        num_points=max(int(settings["num_points"]), 1), pixel_cameras=cameras or ("overview",),
        image_width=int(settings["image_size"]), image_height=int(settings["image_size"]),
    )


def observed_keys(policy: Any) -> tuple[str, ...]:
    """The observation features a loaded policy reads besides the joint state: its cameras, then its cloud."""
    from lerobot.utils.constants import OBS_IMAGES

    from lerobot_kadp.feature_keys import POINTCLOUD_KEY

    inputs = policy.config.input_features
    cameras = tuple(sorted(key for key in inputs if key.startswith(f"{OBS_IMAGES}.")))
    return (*cameras, *((POINTCLOUD_KEY,) if POINTCLOUD_KEY in inputs else ()))


def replay_episode(policy: Any, pre: Any, post: Any, env_pre: Any, env: Any, dataset: Any, episode: int, seed: int,
                   source: str) -> dict[str, Any]:
    """Errors of ``policy`` along demonstration ``episode`` (recorded with ``seed``), reading ``source``."""
    from lerobot.envs.utils import preprocess_observation
    from lerobot.utils.constants import ACTION, OBS_STATE

    observed = observed_keys(policy)
    start = int(dataset.meta.episodes[episode]["dataset_from_index"])
    end = int(dataset.meta.episodes[episode]["dataset_to_index"])
    observation, _ = env.reset(seed=seed)
    policy.reset()
    errors, drift = [], 0.0
    for index in range(start, end):
        frame = dataset[index]
        batch = preprocess_observation({k: (v[None] if isinstance(v, np.ndarray) else v) for k, v in observation.items()})
        drift = max(drift, float((batch[OBS_STATE][0] - frame[OBS_STATE]).abs().max()))
        if source == "recorded":
            for key in observed:
                batch[key] = frame[key][None].to(batch[key].dtype)
        batch = {key: batch[key] for key in (OBS_STATE, *observed)}
        batch["task"] = [str(frame.get("task", ""))]
        torch.manual_seed(index)  # the same sampling noise at the same step, whatever the source
        with torch.no_grad():
            action = post(policy.select_action(pre(env_pre(batch))))[0]
        errors.append((action - frame[ACTION]).abs().numpy())
        observation, *_ = env.step(frame[ACTION].numpy())
    errors = np.asarray(errors)
    arm = errors[:, :-1].mean(axis=1)
    return {
        "episode": episode, "seed": seed, "source": source, "steps": len(errors),
        "arm_error": round(float(arm.mean()), 4),
        "arm_error_by_phase": [round(float(part.mean()), 4) for part in np.array_split(arm, PHASES)],
        "gripper_error": round(float(errors[:, -1].mean()), 4),
        "error_per_action": np.round(errors.mean(axis=0), 4).tolist(),
        "state_drift": round(drift, 6),
    }


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean errors over the episodes of one checkpoint and source."""
    return {
        "episodes": len(rows),
        "arm_error": round(float(np.mean([r["arm_error"] for r in rows])), 4),
        "arm_error_by_phase": np.round(np.mean([r["arm_error_by_phase"] for r in rows], axis=0), 4).tolist(),
        "gripper_error": round(float(np.mean([r["gripper_error"] for r in rows])), 4),
        "state_drift": max(r["state_drift"] for r in rows),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("data_root", type=Path, help="a kadp-collect recording (LeRobotDataset folder)")
    parser.add_argument("checkpoints", type=Path, nargs="+", help="pretrained_model folders (any LeRobot policy)")
    parser.add_argument("--episodes", default="0-2", help="episode indices, 'first-last' or 'a,b,c'")
    parser.add_argument("--sources", nargs="+", choices=SOURCES, default=list(SOURCES))
    parser.add_argument("--output", type=Path, default=None, help="also write the record as JSON here")
    args = parser.parse_args(argv)
    try:
        progress = recording_settings(args.data_root)
        episodes = parse_seeds(args.episodes)
    except ValueError as error:
        parser.error(str(error))
    seeds = progress["kept_seeds"]
    if not all(0 <= episode < len(seeds) for episode in episodes):
        parser.error(f"--episodes must lie in 0-{len(seeds) - 1}: the recording holds {len(seeds)} episodes")
    settings = progress["settings"]
    cameras = recorded_cameras(settings)

    import gym_kadp  # noqa: F401
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot_kadp.data.recording import make_recording_env

    env_config = recording_env_config(settings)
    try:
        loaded = {str(path): load_as_lerobot_eval(path, env_config) for path in args.checkpoints}
    except ValueError as error:
        parser.error(str(error))
    dataset = LeRobotDataset("local/open_loop", root=args.data_root)
    for path, (policy, *_rest) in loaded.items():
        missing = [key for key in observed_keys(policy) if key not in dataset.meta.features]
        if missing:
            parser.error(f"{path} reads {missing}, which {args.data_root} does not hold")
    env = make_recording_env(settings["task"], int(settings["num_points"]), cameras, int(settings["image_size"]),
                             settings.get("placement"))
    started = time.perf_counter()
    record: dict[str, Any] = {}
    try:
        for path, (policy, pre, post, env_pre) in loaded.items():
            record[path] = {}
            for source in args.sources:
                rows = [replay_episode(policy, pre, post, env_pre, env, dataset, episode, seeds[episode], source)
                        for episode in episodes]
                for row in rows:
                    print(json.dumps({"checkpoint": path, **row}), flush=True)
                record[path][source] = {"summary": summary(rows), "episodes": rows}
                print(json.dumps({"checkpoint": path, "source": source, **record[path][source]["summary"]}), flush=True)
    finally:
        env.close()
    if args.output is not None:
        write_probe_record(args.output, "open-loop", argv, {
            "data_root": str(args.data_root), "task": settings["task"], "checkpoints": record,
            "wall_s": round(time.perf_counter() - started, 1),
        })

if __name__ == "__main__":
    main()
