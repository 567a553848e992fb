"""How far off a cube task's grasp may land before the pick fails, measured on its scripted expert.

The expert plans from the cube's true position; here it plans for a cube shifted by
(dx, dy) millimetres (base frame: x away from the robot's base, y to its left), so its
whole pick lands that far off, as a learned policy's grasp scatters. The episode then runs
as usual and the probe counts successes per offset. A task whose expert fails at a few
millimetres asks a policy for a precision no learned grasp holds: fix the task (or the
gripper) before the policy.

    kadp-diagnose grasp-tolerance --task SO101PickCube-v0 --seeds 1000-1019 --offsets 0,0 8,0 0,5
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_OFFSETS = ("0,0", "4,0", "-4,0", "8,0", "-8,0", "0,5", "0,10", "12,0", "-12,0")
"""(dx, dy) millimetres: along the SO-101 expert's closing direction (x) and across it (y)."""


class ShiftedCube:
    """The env as an expert reads it while planning, but for a cube ``shift`` metres off.

    Every other attribute is the env's own.
    """

    def __init__(self, env: Any, shift: np.ndarray) -> None:
        self._env, self._shift = env, shift

    @property
    def cube_position(self) -> np.ndarray:
        return self._env.cube_position + self._shift

    def __getattr__(self, name: str) -> Any:
        return getattr(self._env, name)


def parse_offset(text: str) -> tuple[float, float]:
    """``"dx,dy"`` (millimetres) -> (dx, dy); ValueError names the expected form."""
    try:
        dx, dy = (float(part) for part in text.split(","))
    except ValueError:
        raise ValueError(f"an offset is 'dx,dy' in millimetres, e.g. 8,0; got {text!r}") from None
    return dx, dy


def aim_off(expert: Any, shift: np.ndarray) -> None:
    """Make ``expert`` plan every later episode for a cube ``shift`` (3,) metres off its true place."""
    plan = type(expert).plan
    expert.plan = lambda env: plan(expert, ShiftedCube(env, shift))


def open_cube_task(task: str, **env_kwargs: Any) -> tuple[Any, Any]:
    """(env, expert) of a cube task (``env_kwargs``: the task's options).

    Raises:
        ValueError: the task has no expert, or no cube.
    """
    import gymnasium as gym

    import gym_kadp  # noqa: F401  (registers the tasks)
    from gym_kadp.experts.registry import make_expert

    expert = make_expert(task)
    env = gym.make(f"gym_kadp/{task}", **env_kwargs)
    if not hasattr(env.unwrapped, "cube_position"):
        env.close()
        raise ValueError(f"{task} has no cube: grasp-tolerance shifts the cube an expert plans for")
    return env, expert


def tolerance(env: Any, expert: Any, seeds: list[int], offsets: list[tuple[float, float]]) -> list[dict]:
    """Successes of ``expert`` in ``env`` (:func:`open_cube_task`) per (dx, dy) offset (mm) over ``seeds``."""
    from gym_kadp.experts.base import run_episode

    rows = []
    for dx, dy in offsets:
        aim_off(expert, np.array([dx, dy, 0.0]) / 1000.0)
        started = time.perf_counter()
        successes = sum(run_episode(env, expert, seed).success for seed in seeds)
        rows.append({"dx_mm": dx, "dy_mm": dy, "successes": int(successes), "episodes": len(seeds),
                     "wall_s": round(time.perf_counter() - started, 1)})
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="SO101PickCube-v0")
    parser.add_argument("--seeds", default="1000-1019", help="first-last (default: 1000-1019)")
    parser.add_argument("--offsets", nargs="+", default=list(DEFAULT_OFFSETS), help="dx,dy in mm (repeatable)")
    parser.add_argument("--jaw-torque", type=float, default=None,
                        help="SO-101 tasks: the jaw's torque, N m (default: the task's)")
    parser.add_argument("--output", type=Path, default=None, help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    from lerobot_kadp.diagnostics.closed_loop import parse_seeds

    try:
        seeds, offsets = parse_seeds(args.seeds), [parse_offset(text) for text in args.offsets]
    except ValueError as error:
        parser.error(str(error))
    env_kwargs = {} if args.jaw_torque is None else {"jaw_torque": args.jaw_torque}
    try:
        env, expert = open_cube_task(args.task, **env_kwargs)
    except ValueError as error:
        parser.error(str(error))
    started = time.perf_counter()
    rows = tolerance(env, expert, seeds, offsets)
    env.close()
    if args.output is not None:
        from lerobot_kadp.diagnostics.probe_record import write_probe_record

        write_probe_record(args.output, "grasp-tolerance", argv, {
            "task": args.task, "seeds": seeds, "env_kwargs": env_kwargs, "rows": rows,
            "wall_s": round(time.perf_counter() - started, 1)})
