"""``kadp-train-ik-mlp``: fit the IK-MLP (F_ik_mlp) of a robot and node set, save it.

Samples come from the joint-limit box, optionally mixed with the joints of a LeRobot
dataset (``observation.state``), so that the MLP is most accurate where the robot goes.
Ends with one JSON line: the file written and its held-out accuracy.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from lerobot_kadp.kinematics import load_robot
from lerobot_kadp.kinematics.registry import known_node_sets, known_robots


def dataset_joints(
    repo_id: str, root: Path | None, num_joints: int, key: str = "observation.state", convention=None,
    gripper_max_opening: float = 1.0,
) -> np.ndarray:
    """The first ``num_joints`` columns of a LeRobot dataset's state, all frames, in radians.

    ``convention``: the arm's dataset convention (e.g. the SO-101's degrees), converted
    from as the policy's preprocessor converts; None for datasets already in radians.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(repo_id, root=root)
    if key not in dataset.features:
        raise ValueError(f"Dataset {repo_id!r} has no {key!r} feature; it has {sorted(dataset.features)}")
    state = np.asarray(dataset.hf_dataset.with_format("numpy")[key], dtype=np.float32)
    if state.ndim != 2 or state.shape[1] < num_joints:
        raise ValueError(
            f"Dataset {repo_id!r}: {key!r} has shape {state.shape}, expected (frames, >= {num_joints}) joints"
        )
    if convention is not None:
        import torch

        state = convention.state_to_internal(torch.from_numpy(state), gripper_max_opening).numpy()
    return state[:, :num_joints]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="kadp-train-ik-mlp", description=__doc__)
    parser.add_argument("--robot", default="panda", choices=known_robots())
    parser.add_argument("--nodes", default="node8")
    parser.add_argument("--output", type=Path, required=True, help="where to write the .safetensors file")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--hidden-dim", type=int, default=512)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dataset-repo-id", default=None, help="mix in joints of this LeRobot dataset")
    parser.add_argument("--dataset-root", type=Path, default=None)
    parser.add_argument("--dataset-fraction", type=float, default=0.5)
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)

    if args.nodes not in known_node_sets(args.robot):
        parser.error(f"unknown node set {args.nodes!r}; known: {known_node_sets(args.robot)}")
    if args.output.exists() and not args.overwrite:
        parser.error(f"{args.output} exists; pass --overwrite to replace it")
    if args.steps < 1 or args.batch_size < 1:
        parser.error("--steps and --batch-size must be positive")
    if not 0.0 <= args.dataset_fraction <= 1.0:
        parser.error("--dataset-fraction must be in [0, 1]")

    from lerobot_kadp.kinematics.ik_mlp import train_ik_mlp

    robot = load_robot(args.robot, args.nodes)
    joints = None
    if args.dataset_repo_id is not None:
        try:
            joints = dataset_joints(
                args.dataset_repo_id, args.dataset_root, robot.num_joints,
                convention=robot.description.convention, gripper_max_opening=robot.description.gripper_max_opening,
            )
        except (ValueError, FileNotFoundError) as error:
            print(f"kadp-train-ik-mlp: error: {error}", file=sys.stderr)
            return 2
    module, accuracy, seconds = train_ik_mlp(
        robot,
        steps=args.steps,
        batch_size=args.batch_size,
        hidden_dim=args.hidden_dim,
        learning_rate=args.lr,
        seed=args.seed,
        dataset_joints=joints,
        dataset_fraction=args.dataset_fraction,
        progress=not args.no_progress,
    )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    partial = args.output.with_name(args.output.name + ".partial")
    module.save(partial)
    partial.replace(args.output)
    print(json.dumps({"output": str(args.output), "seconds": round(seconds, 1), **accuracy.__dict__}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
