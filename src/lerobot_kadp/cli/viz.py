"""``kadp-viz``: look at a dataset frame or an env observation, as a PNG or in Rerun.

Sources: ``--task T --seed S`` (the observation after ``reset``), or ``--root DIR
--repo-id ID --episode E --frame F`` (a recorded frame). ``--rerun FILE.rrd`` logs a whole
dataset episode instead of one frame.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _dataset_episode(repo_id: str, root: Path, episode: int) -> tuple[np.ndarray, np.ndarray, str]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(repo_id, root=root, episodes=[episode])
    for key in ("observation.state", "observation.pointcloud"):
        if key not in dataset.features:
            raise ValueError(f"Dataset {repo_id!r} has no {key!r} feature; it has {sorted(dataset.features)}")
    table = dataset.hf_dataset.with_format("numpy")
    states = np.asarray(table["observation.state"], dtype=np.float64)
    clouds = np.stack(table["observation.pointcloud"]).astype(np.float32)
    return states, clouds, dataset.meta.tasks.index[0]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="kadp-viz", description=__doc__)
    parser.add_argument("--task", default=None, help="render an env observation of this gym_kadp task")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--include-robot", action="store_true")
    parser.add_argument("--root", type=Path, default=None, help="dataset folder")
    parser.add_argument("--repo-id", default=None)
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--frame", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("kadp_viz.png"))
    parser.add_argument("--rerun", type=Path, default=None, help="write a Rerun .rrd of the whole episode")
    args = parser.parse_args(argv)

    from lerobot_kadp.visualization import log_episode_to_rerun, render_png, scene_cameras

    if (args.task is None) == (args.root is None):
        parser.error("give exactly one source: --task (env) or --root/--repo-id (dataset)")
    try:
        if args.task is not None:
            import gymnasium as gym

            import gym_kadp

            if args.task not in gym_kadp.TASKS:
                parser.error(f"unknown task {args.task!r}; known: {sorted(gym_kadp.TASKS)}")
            env = gym.make(f"gym_kadp/{args.task}", include_robot=args.include_robot)
            observation, _ = env.reset(seed=args.seed)
            kitchen_cameras = getattr(env.unwrapped, "cameras", None)
            camera_specs = list(kitchen_cameras.values()) if isinstance(kitchen_cameras, dict) else None
            env.close()
            states, clouds = observation["agent_pos"][None], observation["pointcloud"][None]
            title = f"{args.task} seed {args.seed}"
            index = 0
        else:
            if args.repo_id is None:
                parser.error("--root needs --repo-id")
            states, clouds, task = _dataset_episode(args.repo_id, args.root, args.episode)
            if not 0 <= args.frame < len(states):
                parser.error(f"--frame must be in [0, {len(states)}) for episode {args.episode}")
            title = f"{args.repo_id} episode {args.episode} frame {args.frame}: {task}"
            index = args.frame
            camera_specs = None
        if args.rerun is not None:
            print(log_episode_to_rerun(clouds, states, args.rerun))
        path = render_png(clouds[index], states[index], args.output, cameras=scene_cameras(camera_specs), title=title)
    except (ValueError, FileNotFoundError) as error:
        print(f"kadp-viz: error: {error}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
