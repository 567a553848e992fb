"""Replay a recording's joint actions through DP3-EE's or DP3-ERJ's action space, as evaluation decodes them.

The smallest experiment that tells a pose-space policy's failure apart from its action
space's: each chunk of recorded joint targets is encoded to gripper poses (``PoseSpace.encode``)
and decoded back by the same IK the policy's commands go through at evaluation
(``PoseSpace.decode``, warm-started from the measured joints), then executed in the env on
the episode's own seed. Perfect pose predictions, so whatever fails here fails because the
pose leaves the arm's posture to the IK. Per episode it prints success for the recorded
actions and for the round trip, the round trip's IK residual, the largest distance of its
joints from the recorded ones and the node that strays furthest; the summary gives the median
of each joint's and each node's largest distance.

The workspace box only scales the features on the way in and out, so any box gives the same
round trip.

    kadp-diagnose pose-space-round-trip outputs/experiment/KitchenMicrowave-v0/data \
        --task KitchenMicrowave-v0 --spaces ee erj --episodes 20
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import torch

from gym_kadp import task_robot
from lerobot_kadp.policy.action_spaces import make_action_space
from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.kinematics import RobotKinematics, load_robot
from lerobot_kadp.data.recording import PROGRESS_FILE
from lerobot_kadp.policy.normalization import WorkspaceNormalizer


def recorded_actions(root: Path) -> dict[int, np.ndarray]:
    """Actions per episode index, in frame order, from a LeRobot dataset folder."""
    files = sorted(glob.glob(str(root / "data" / "**" / "*.parquet"), recursive=True))
    if not files:
        raise FileNotFoundError(f"no parquet files under {root / 'data'}: expected a kadp-collect --root folder")
    frames = pd.concat([pd.read_parquet(f, columns=["episode_index", "frame_index", "action"]) for f in files])
    return {
        int(index): np.stack(episode.sort_values("frame_index").action.values).astype(np.float32)
        for index, episode in frames.groupby("episode_index")
    }


def first_seed(root: Path) -> int:
    """The seed of episode 0; episode i ran on it plus i when the expert kept every attempt.

    The recording does not store each episode's seed, so a recording with discarded
    attempts cannot be replayed on the right seeds and is refused.
    """
    progress_path = root / PROGRESS_FILE
    if not progress_path.is_file():
        raise FileNotFoundError(f"{progress_path} not found: expected a folder written by kadp-collect")
    progress = json.loads(progress_path.read_text())
    if progress["attempts"] != progress["kept"]:
        raise ValueError(
            f"{root} kept {progress['kept']} of {progress['attempts']} expert attempts, so its episodes' "
            "seeds are not consecutive; record one where every attempt succeeded"
        )
    return int(progress["settings"]["seed_start"])


def run_episode(env, actions: np.ndarray, seed: int, space, chunk: int, robot: RobotKinematics) -> dict:
    """Execute ``actions`` on ``seed``, decoding each chunk's arm joints through ``space`` (None: as recorded).

    Besides success it keeps, per joint and per node, the largest distance of the decoded
    command from the recorded one: joints far off while the nodes near the hand stay put are
    the arm's self-motion, which a pose leaves to the IK.
    """
    arm_joints = robot.num_joints
    observation, info = env.reset(seed=seed)
    success, step, residuals = False, 0, []
    joint_devs = np.zeros(arm_joints)
    node_devs = np.zeros(robot.num_nodes)
    done = False
    while step < len(actions) and not done:
        block = actions[step : step + chunk]
        if space is not None:
            features = space.encode(torch.as_tensor(block[None, :, :arm_joints]))
            joints, residual = space.decode(features, observation["agent_pos"][:arm_joints])
            residuals.append(float(residual[0]) * 1000.0)
            recorded = torch.as_tensor(block[:, :arm_joints])
            joint_devs = np.maximum(joint_devs, (joints[0] - recorded).abs().amax(0).numpy())
            node_gap = (robot.fk(joints[0].to(recorded.dtype)) - robot.fk(recorded)).norm(dim=-1).amax(0)
            node_devs = np.maximum(node_devs, node_gap.numpy())
            block = np.concatenate([joints[0].numpy(), block[:, arm_joints:]], axis=1).astype(np.float32)
        for action in block:
            observation, _, terminated, truncated, info = env.step(action)
            step += 1
            success = success or bool(info.get("is_success", False))
            done = terminated or truncated
            if done:
                break
    return {
        "success": success,
        "ik_mm": float(np.mean(residuals)) if residuals else 0.0,
        "joint_devs_rad": joint_devs,
        "node_devs_m": node_devs,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("root", type=Path, help="a kadp-collect --root folder")
    parser.add_argument("--task", required=True)
    parser.add_argument("--spaces", nargs="+", default=["ee", "erj"], choices=["ee", "erj"])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--chunk", type=int, default=KADPConfig.n_action_steps, help="actions decoded at once")
    args = parser.parse_args(argv)

    seed_start = first_seed(args.root)
    episodes = recorded_actions(args.root)
    robot = load_robot(task_robot(args.task), "node8")
    box = WorkspaceNormalizer([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0])
    spaces = {
        name: make_action_space(name, robot, box, redundant_joint=KADPConfig.redundant_joint - 1)
        for name in args.spaces
    }
    totals = {name: [] for name in ["recorded", *spaces]}
    env = gym.make(f"gym_kadp/{args.task}", num_points=64)
    for index in sorted(episodes)[: args.episodes]:
        row = [f"episode {index:3d}"]
        for name, space in [("recorded", None), *spaces.items()]:
            result = run_episode(env, episodes[index], seed_start + index, space, args.chunk, robot)
            totals[name].append(result)
            row.append(f"{name} {'ok ' if result['success'] else 'FAIL'}")
            if space is not None:
                worst_node = int(np.argmax(result["node_devs_m"]))
                row.append(
                    f"(IK {result['ik_mm']:.2f} mm, joints up to {result['joint_devs_rad'].max():.2f} rad off, "
                    f"node {robot.node_names[worst_node]} {100 * result['node_devs_m'][worst_node]:.1f} cm)"
                )
        print("  ".join(row), flush=True)
    env.close()
    for name, results in totals.items():
        rate = 100.0 * np.mean([r["success"] for r in results])
        line = f"{name:>8}: {rate:5.1f}% of {len(results)}"
        if name != "recorded":
            deviation = np.median([r["joint_devs_rad"].max() for r in results])
            line += f", median largest joint deviation {deviation:.2f} rad"
            per_joint = np.median([r["joint_devs_rad"] for r in results], axis=0)
            per_node = np.median([r["node_devs_m"] for r in results], axis=0)
            line += "\n          median largest deviation per joint (rad): " + " ".join(f"{v:.2f}" for v in per_joint)
            line += "\n          median largest deviation per node (cm): " + " ".join(
                f"{node} {100 * v:.1f}" for node, v in zip(robot.node_names, per_node)
            )
        print(line)


if __name__ == "__main__":
    main()
