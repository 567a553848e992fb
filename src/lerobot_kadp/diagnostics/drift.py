"""Closed-loop drift: how far checkpoints' own episodes stray from the expert's path, and how far
their demonstrations reached.

A policy can fit its demonstrations' frames closely and still fail in closed loop, because its
own small errors lead the arm into states no demonstration showed (covariate shift). This probe
measures that directly. For each seed, the task's scripted expert is first run cleanly from the
seed: its arm-joint states are the reference path. Then

* each checkpoint runs in closed loop from the same seed, observing what ``lerobot-eval`` gives
  it (the recording's cameras and cloud, rendered by the simulator, processed as lerobot-eval
  processes them), until success or the episode's step limit;
* the recording's own episodes on those seeds (demonstration seeds only) are read back.

At every step the *off-path distance* is the largest arm-joint gap (rad, or the dataset's unit)
between the state and the nearest state of the reference path; nearest in time is not asked for,
so a policy that is slower or faster than the expert but on its path reads 0. Per episode: success,
steps, the median and the largest distance, and the first step at which it passes ``--band``
(by default the largest distance the recording's own episodes reach on the seeds probed, at
least :data:`MIN_BAND`: what the demonstrations covered). A checkpoint whose failures leave the
band long before they end drifts off what it was shown; one whose failures stay inside it fails
on states it was shown. Each checkpoint episode also gives its distance to the nearest recorded
state of *any* demonstration of the recording, and the demonstration it follows most closely: an
episode far from its own seed's path but close to another seed's demonstration replays another
scene's motion (it misreads the scene) rather than wandering off every demonstration.

    kadp-diagnose drift DATA_ROOT CHECKPOINT [CHECKPOINT ...] --seeds 0-4 --output drift.json

Seeds beyond the recording's (e.g. the unseen 1000-1049) have a reference path and checkpoint
rows but no demonstration row.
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
from lerobot_kadp.diagnostics.open_loop import (
    observed_keys,
    recorded_cameras,
    recording_env_config,
    recording_settings,
)
from lerobot_kadp.diagnostics.probe_record import write_probe_record

MIN_BAND = 0.01
"""The smallest band (rad) a clean recording gets: its episodes lie on the reference path (0)."""


def off_path_distances(states: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Per row of ``states`` (T, J), the largest joint gap to the nearest row of ``path`` (P, J)."""
    gaps = np.abs(states[:, None, :] - path[None, :, :]).max(axis=2)
    return gaps.min(axis=1)


def expert_path(env: Any, task: str, seed: int, joints: int) -> np.ndarray:
    """The clean scripted expert's arm-joint states on ``seed``, as it would be recorded (plan finished)."""
    from gym_kadp.experts.base import run_episode
    from gym_kadp.experts.registry import make_expert

    episode = run_episode(env, make_expert(task), seed, finish_plan=True)
    if not episode.success:
        raise RuntimeError(f"the {task} expert fails on seed {seed}: no reference path")
    return np.asarray([observation["agent_pos"][:joints] for observation in episode.observations], dtype=np.float64)


def nearest_demonstration(states: np.ndarray, demonstrations: dict[int, np.ndarray]) -> dict[str, Any]:
    """How far ``states`` lie from every recorded demonstration at once, and which one they follow.

    ``demonstrations`` maps a seed to its recorded arm-joint states. Per step, the distance to the
    nearest recorded state of any of them; ``nearest_demonstration_seed`` is the seed whose states
    are closest over the episode (the median distance), so an episode that replays another scene's
    demonstration shows it.
    """
    seeds = list(demonstrations)
    per_demo = np.stack([off_path_distances(states, demonstrations[seed]) for seed in seeds])
    medians = np.median(per_demo, axis=1)
    return {
        "median_off_demonstrations": round(float(np.median(per_demo.min(axis=0))), 4),
        "nearest_demonstration_seed": seeds[int(np.argmin(medians))],
        "median_off_nearest_demonstration": round(float(medians.min()), 4),
    }


def episode_row(distances: np.ndarray, band: float, **fields: Any) -> dict[str, Any]:
    """One episode's figures from its per-step off-path distances."""
    outside = np.flatnonzero(distances > band)
    return {
        **fields, "steps": len(distances),
        "median_off_path": round(float(np.median(distances)), 4),
        "max_off_path": round(float(distances.max()), 4),
        "median_off_path_by_third": [round(float(np.median(part if len(part) else distances)), 4)
                                     for part in np.array_split(distances, 3)],
        "first_step_outside_band": int(outside[0]) if len(outside) else None,
        "steps_outside_band": int(len(outside)),
    }


def closed_loop_states(policy: Any, pre: Any, post: Any, env_pre: Any, env: Any, seed: int,
                       joints: int) -> tuple[np.ndarray, bool]:
    """(arm-joint states of every step, success) of ``policy`` run from ``seed`` as lerobot-eval runs it."""
    from lerobot.envs.utils import preprocess_observation
    from lerobot.utils.constants import OBS_STATE

    observed = observed_keys(policy)
    observation, _ = env.reset(seed=seed)
    policy.reset()
    torch.manual_seed(seed)
    states, success = [], False
    for _ in range(env.unwrapped.max_episode_steps):
        states.append(np.asarray(observation["agent_pos"][:joints], dtype=np.float64))
        batch = preprocess_observation({k: (v[None] if isinstance(v, np.ndarray) else v) for k, v in observation.items()})
        batch = {key: batch[key] for key in (OBS_STATE, *observed)}
        batch["task"] = [env.unwrapped.task_description]
        with torch.no_grad():
            action = post(policy.select_action(pre(env_pre(batch))))[0].numpy()
        observation, _, terminated, truncated, info = env.step(action)
        if info["is_success"]:
            success = True
            break
        if terminated or truncated:
            break
    return np.asarray(states), success


def recorded_states(data_root: Path, episodes: list[int], joints: int) -> dict[int, np.ndarray]:
    """The arm-joint states of some episodes of a recording, read from its table (no frame decoded)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.constants import OBS_STATE

    dataset = LeRobotDataset("local/drift", root=data_root)
    column = np.asarray(dataset.hf_dataset.data.column(OBS_STATE).to_pylist(), dtype=np.float64)[:, :joints]
    bounds = dataset.meta.episodes
    return {episode: column[int(bounds[episode]["dataset_from_index"]):int(bounds[episode]["dataset_to_index"])]
            for episode in episodes}


def checkpoint_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Successes and median figures over one checkpoint's episodes, failures apart."""
    def median(key: str, chosen: list[dict[str, Any]]) -> float | None:
        return round(float(np.median([r[key] for r in chosen])), 4) if chosen else None

    failures = [r for r in rows if not r["success"]]
    successes = [r for r in rows if r["success"]]
    return {
        "episodes": len(rows), "successes": len(successes),
        "median_off_path_successes": median("median_off_path", successes),
        "median_off_path_failures": median("median_off_path", failures),
        "max_off_path_successes": median("max_off_path", successes),
        "max_off_path_failures": median("max_off_path", failures),
        "failures_leaving_band": sum(r["first_step_outside_band"] is not None for r in failures),
        "successes_leaving_band": sum(r["first_step_outside_band"] is not None for r in successes),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("data_root", type=Path, help="a kadp-collect recording (its task, cameras and seeds)")
    parser.add_argument("checkpoints", type=Path, nargs="*", help="pretrained_model folders (any LeRobot policy)")
    parser.add_argument("--seeds", default="0-2", help="episode seeds, 'first-last' or 'a,b,c'")
    parser.add_argument("--band", type=float, default=None,
                        help="off-path distance (rad) counted as leaving the demonstrations (default: the largest "
                             f"the recording's episodes on these seeds reach, at least {MIN_BAND})")
    parser.add_argument("--output", type=Path, default=None, help="also write the record as JSON here")
    args = parser.parse_args(argv)
    try:
        progress = recording_settings(args.data_root)
        seeds = parse_seeds(args.seeds)
    except ValueError as error:
        parser.error(str(error))
    if args.band is not None and not args.band > 0:
        parser.error(f"--band must be a distance > 0, got {args.band}")
    settings = progress["settings"]
    task, cameras = settings["task"], recorded_cameras(settings)

    import gym_kadp  # noqa: F401
    from lerobot_kadp.data.recording import make_recording_env

    env_config = recording_env_config(settings)
    try:
        loaded = {str(path): load_as_lerobot_eval(path, env_config) for path in args.checkpoints}
    except ValueError as error:
        parser.error(str(error))
    started = time.perf_counter()
    reference_env = make_recording_env(task, 0, (), int(settings["image_size"]), settings.get("placement"))
    joints = reference_env.unwrapped.controller.num_joints
    try:
        paths = {seed: expert_path(reference_env, task, seed, joints) for seed in seeds}
    finally:
        reference_env.close()
    episode_of_seed = {seed: index for index, seed in enumerate(progress["kept_seeds"])}
    recorded = recorded_states(args.data_root, list(range(len(episode_of_seed))), joints)
    demonstrations = {seed: recorded[episode] for seed, episode in episode_of_seed.items()}
    demo_distances = {seed: off_path_distances(demonstrations[seed], paths[seed]) for seed in seeds
                      if seed in demonstrations}
    covered = max((float(d.max()) for d in demo_distances.values()), default=0.0)
    band = args.band if args.band is not None else max(covered, MIN_BAND)
    record: dict[str, Any] = {
        "band": round(band, 4),
        "demonstrations": [episode_row(d, band, seed=seed, success=True) for seed, d in demo_distances.items()],
        "checkpoints": {},
    }
    for row in record["demonstrations"]:
        print(json.dumps({"demonstration": True, **row}), flush=True)
    env = make_recording_env(task, int(settings["num_points"]), cameras, int(settings["image_size"]),
                             settings.get("placement"))
    try:
        for path, (policy, pre, post, env_pre) in loaded.items():
            rows = []
            for seed in seeds:
                states, success = closed_loop_states(policy, pre, post, env_pre, env, seed, joints)
                rows.append(episode_row(off_path_distances(states, paths[seed]), band, seed=seed, success=success,
                                        **nearest_demonstration(states, demonstrations)))
                print(json.dumps({"checkpoint": path, **rows[-1]}), flush=True)
            record["checkpoints"][path] = {"summary": checkpoint_summary(rows), "episodes": rows}
            print(json.dumps({"checkpoint": path, **record["checkpoints"][path]["summary"]}), flush=True)
    finally:
        env.close()
    if args.output is not None:
        write_probe_record(args.output, "drift", argv, {
            "data_root": str(args.data_root), "task": task, "action_noise": settings.get("action_noise", 0.0),
            **record, "wall_s": round(time.perf_counter() - started, 1),
        })

if __name__ == "__main__":
    main()
