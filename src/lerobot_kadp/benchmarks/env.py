"""``kadp-bench env``: control steps per second per task, against the bare physics rate.

Both are measured in the same run on the same model: the bare rate steps MuJoCo for one
control period with no observation; the control rate is the full ``env.step`` with the
point cloud (ray casting + farthest point sampling). Their ratio is what observing costs.
"""

from __future__ import annotations

import time

import gymnasium as gym
import mujoco
import numpy as np

from lerobot_kadp.benchmarks.timing import summarize_ms

TARGET_STEPS_PER_S = 50.0


def _wiggle_actions(env, steps: int) -> list[np.ndarray]:
    """Smooth joint motions around home (the arm moves, so contacts and rays change)."""
    home = env.unwrapped.home
    phases = np.linspace(0, 2 * np.pi, steps)
    return [np.append(home + 0.15 * np.sin(phase + np.arange(7)), 0.0).astype(np.float32) for phase in phases]


def benchmark_task(task: str, steps: int, env_kwargs: dict) -> dict:
    env = gym.make(f"gym_kadp/{task}", **env_kwargs)
    env.reset(seed=0)
    unwrapped = env.unwrapped
    actions = _wiggle_actions(env, steps)
    control = []
    for action in actions:
        start = time.perf_counter()
        env.step(action)
        control.append(time.perf_counter() - start)
    env.reset(seed=0)
    model, data = unwrapped.model, unwrapped.data
    substeps = unwrapped.physics_substeps
    physics = []
    for _ in actions:
        start = time.perf_counter()
        mujoco.mj_step(model, data, nstep=substeps)
        physics.append(time.perf_counter() - start)
    observe = []
    for _ in range(steps):
        start = time.perf_counter()
        unwrapped.pointcloud_sensor(data)
        observe.append(time.perf_counter() - start)
    env.close()
    cameras, resolution = unwrapped.pointcloud_cameras, unwrapped.pointcloud_resolution
    control_rate = 1.0 / float(np.median(control))
    physics_rate = 1.0 / float(np.median(physics))
    return {
        "task": task,
        "cameras": len(cameras),
        "resolution": list(resolution),
        "control_steps_per_s": control_rate,
        "physics_only_steps_per_s": physics_rate,
        "ratio_control_vs_physics": control_rate / physics_rate,
        "control_step": summarize_ms(np.asarray(control)),
        "pointcloud": summarize_ms(np.asarray(observe)),
        "meets_target": control_rate >= TARGET_STEPS_PER_S,
    }


def run_env_benchmark(tasks: list[str], steps: int, env_kwargs: dict) -> dict:
    import gym_kadp  # noqa: F401  (registers the tasks)

    results, failures = [], {}
    for task in tasks:
        try:
            results.append(benchmark_task(task, steps, env_kwargs))
        except Exception as error:  # a task that cannot be built is reported, not fatal
            failures[task] = f"{type(error).__name__}: {error}"
    return {"settings": env_kwargs, "steps": steps, "tasks": results, "failed": failures,
            "target_steps_per_s": TARGET_STEPS_PER_S}


def format_env_table(figures: dict) -> str:
    settings = figures["settings"]
    lines = [
        f"kadp-bench env: {settings['num_points']} points, {figures['steps']} steps, single-threaded MuJoCo",
        f"  {'task':<24} {'depth cameras':>14} {'control steps/s':>16} {'physics only':>13} {'ratio':>6} "
        f"{'point cloud ms':>15}",
    ]
    for row in figures["tasks"]:
        cameras = f"{row['cameras']} x {row['resolution'][0]}x{row['resolution'][1]}"
        lines.append(
            f"  {row['task']:<24} {cameras:>14} {row['control_steps_per_s']:>16.1f} "
            f"{row['physics_only_steps_per_s']:>13.1f} "
            f"{row['ratio_control_vs_physics']:>6.2f} {row['pointcloud']['median_ms']:>15.2f}"
            + ("" if row["meets_target"] else f"  below {figures['target_steps_per_s']:.0f}/s")
        )
    for task, error in figures["failed"].items():
        lines.append(f"  {task:<24} could not run: {error}")
    return "\n".join(lines)
