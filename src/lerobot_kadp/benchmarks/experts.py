"""``kadp-bench experts``: scripted-expert success rate per task over a range of seeds.

Also reports the mean episode length and how many steps the arm (without the hand)
touched the scene, the failure mode the whole-arm tasks are about.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
from tqdm import tqdm

SUCCESS_TARGETS = {"Kitchen": 0.90}
DEFAULT_TARGET = 0.95


def target_for(task: str) -> float:
    return next((rate for prefix, rate in SUCCESS_TARGETS.items() if task.startswith(prefix)), DEFAULT_TARGET)


def evaluate_expert(task: str, seeds: range, env_kwargs: dict, progress: bool) -> dict:
    from gym_kadp.experts.base import run_episode
    from gym_kadp.experts.registry import make_expert

    env = gym.make(f"gym_kadp/{task}", **env_kwargs)
    expert = make_expert(task)
    successes, lengths, arm_contact_steps, failed_seeds = [], [], [], []
    start = time.perf_counter()
    for seed in tqdm(seeds, desc=task, disable=not progress, unit="ep"):
        episode = run_episode(env, expert, seed)
        successes.append(episode.success)
        lengths.append(len(episode.actions))
        arm_contact_steps.append(episode.infos[-1].get("arm_scene_contact_steps", 0))
        if not episode.success:
            failed_seeds.append(seed)
    env.close()
    rate = float(np.mean(successes))
    return {
        "task": task,
        "episodes": len(successes),
        "success_rate": rate,
        "target": target_for(task),
        "meets_target": rate >= target_for(task),
        "mean_length": float(np.mean(lengths)),
        "mean_arm_contact_steps": float(np.mean(arm_contact_steps)),
        "failed_seeds": failed_seeds[:20],
        "seconds": round(time.perf_counter() - start, 1),
    }


def run_expert_benchmark(tasks: list[str], seeds: range, env_kwargs: dict, progress: bool = True) -> dict:
    import gym_kadp  # noqa: F401  (registers the tasks)

    results, failures = [], {}
    for task in tasks:
        try:
            results.append(evaluate_expert(task, seeds, env_kwargs, progress))
        except Exception as error:  # a task that cannot run is reported, not fatal
            failures[task] = f"{type(error).__name__}: {error}"
    return {"seeds": [seeds.start, seeds.stop], "settings": env_kwargs, "tasks": results, "failed": failures}


def format_expert_table(figures: dict) -> str:
    first, stop = figures["seeds"]
    lines = [
        f"kadp-bench experts: seeds {first}..{stop - 1}",
        f"  {'task':<24} {'success':>8} {'target':>7} {'mean steps':>11} {'arm-contact steps':>18}",
    ]
    for row in figures["tasks"]:
        lines.append(
            f"  {row['task']:<24} {row['success_rate']:>8.0%} {row['target']:>7.0%} {row['mean_length']:>11.1f} "
            f"{row['mean_arm_contact_steps']:>18.2f}" + ("" if row["meets_target"] else "  below target")
        )
    for task, error in figures["failed"].items():
        lines.append(f"  {task:<24} could not run: {error}")
    return "\n".join(lines)
