"""A/B of the warm-started IK inside a policy: batched step vs mink one target at a time.

Runs a checkpoint closed-loop on the given seeds (the batched IK drives the episode) and, at
every chunk, asks the policy for the same chunk twice, from the same observation and the
same noise: once with the batched warm-started IK, once with mink solving target by target
(``NodeIK.batched_warm_starts = False``). Prints per seed the largest action difference and
both prediction IK residuals; identical chunks mean the solver change cannot move a success
rate.

    kadp-diagnose compare-ik-solvers CHECKPOINT_DIR --task PutCubeInCabinet-v0 --seeds 1000-1001
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
import torch

from lerobot_kadp.diagnostics.closed_loop import load, parse_seeds


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", help="a pretrained_model folder of a node-space KADP policy")
    parser.add_argument("--task", required=True)
    parser.add_argument("--seeds", default="1000-1001")
    parser.add_argument("--num-points", type=int, default=256)
    args = parser.parse_args(argv)

    import gym_kadp  # noqa: F401
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.utils import populate_queues

    policy, pre, post, env_pre = load(args.checkpoint, args.task, args.num_points)
    solver = policy.robot.ik_solver
    env = gym.make(f"gym_kadp/{args.task}", num_points=args.num_points)
    keys = ("observation.state", "observation.arm_features", "observation.pointcloud_features")
    for seed in parse_seeds(args.seeds):
        observation, _ = env.reset(seed=seed)
        policy.reset()
        differences, residuals, info = [], [], {}
        for step in range(env.unwrapped.max_episode_steps):
            batch = {k: (v[None] if isinstance(v, np.ndarray) else v) for k, v in observation.items()}
            features = pre(env_pre(preprocess_observation(batch)))
            policy._queues = populate_queues(policy._queues, {k: features[k] for k in keys})
            if step % policy.config.n_action_steps == 0:
                history = {k: torch.stack(list(policy._queues[k]), dim=1) for k in keys}
                noise = torch.randn(policy.noise_shape(1), generator=torch.Generator().manual_seed(seed * 1000 + step))
                chunks = []
                for batched in (True, False):
                    solver.batched_warm_starts = batched
                    chunks.append(policy.predict_action_chunk(history, noise=noise))
                    residuals.append(float(policy.last_prediction_ik_error_mm))
                solver.batched_warm_starts = True
                differences.append(float((chunks[0] - chunks[1]).abs().max()))
                chunk = chunks[0]
            action = post(chunk[:, step % policy.config.n_action_steps]).numpy()[0]
            observation, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        batched_mm, mink_mm = residuals[0::2], residuals[1::2]
        print(json.dumps({
            "seed": seed, "chunks": len(differences), "max_abs_action_difference_rad": max(differences),
            "prediction_ik_residual_mm_batched": round(float(np.mean(batched_mm)), 4),
            "prediction_ik_residual_mm_mink": round(float(np.mean(mink_mm)), 4),
            "success": bool(info.get("is_success", False)),
        }), flush=True)


if __name__ == "__main__":
    main()
