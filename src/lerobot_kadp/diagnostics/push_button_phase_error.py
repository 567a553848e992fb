"""Where along PushButtonElbow demonstrations a checkpoint departs from them, phase by phase.

Teacher-forced: the env is stepped with each recorded episode's own actions (from the
episode's seed), and at every step the policy, loaded as lerobot-eval loads it, is asked for
its action (its own chunks, executed ``n_action_steps`` at a time, as in an evaluation). The
node error between the policy's command and the recorded one is split by phase:

* ``approach``: before the button moves (travel < 0.5 mm);
* ``press``: from then until the step the task succeeds (the step that decides it);
* ``after``: what the demonstration does after success (hold, or back out).

For the press it also gives the elbow's signed miss along the button's press axis (node 3,
the pressing one: negative = the command falls short of the recorded one), so a short stroke
(bias) and a scattered one can be told apart.

    kadp-diagnose push-button-phase-error CHECKPOINT DATA_ROOT --episodes 5
"""

from __future__ import annotations

import argparse
import glob
import json

import gymnasium as gym
import numpy as np
import pandas as pd
import torch

from lerobot_kadp.diagnostics.checkpoint_loading import load_as_lerobot_eval

PRESS_START_M = 0.0005
ELBOW_NODES = (2, 3)  # node8's nodes after joints 3 and 4: the elbow


def _load(checkpoint: str, num_points: int):
    """(policy, preprocessor, postprocessor) as lerobot-eval builds them for PushButtonElbow-v0."""
    from lerobot_kadp.envs.configs import KADPEnvConfig

    env_config = KADPEnvConfig(task="PushButtonElbow-v0", num_points=num_points)
    policy, pre, post, _ = load_as_lerobot_eval(checkpoint, env_config)
    return policy, pre, post


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint")
    parser.add_argument("data_root")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--num-points", type=int, default=256)
    args = parser.parse_args(argv)

    import gym_kadp  # noqa: F401
    from lerobot.envs.utils import preprocess_observation

    from lerobot_kadp.kinematics import load_robot

    policy, pre, post = _load(args.checkpoint, args.num_points)
    robot = load_robot("panda", nodes="node8")
    files = sorted(glob.glob(f"{args.data_root}/data/**/*.parquet", recursive=True))
    frames = pd.concat([pd.read_parquet(f, columns=["episode_index", "frame_index", "action"]) for f in files])
    env = gym.make("gym_kadp/PushButtonElbow-v0", num_points=args.num_points)
    rows = []
    for episode in range(args.episodes):
        actions = np.stack(frames[frames.episode_index == episode].sort_values("frame_index").action.values)
        observation, _ = env.reset(seed=episode)
        policy.reset()
        axis = env.unwrapped.button_axis
        errors, misses, phases = [], [], []
        phase = "approach"
        for action in actions:
            batch = pre(preprocess_observation({k: v[None] for k, v in observation.items()}))
            with torch.no_grad():
                command = post(policy.select_action(batch)).numpy()[0]
            predicted = robot.fk(torch.tensor(command[:7], dtype=torch.float64)).numpy()
            recorded = robot.fk(torch.tensor(action[:7], dtype=torch.float64)).numpy()
            errors.append(np.linalg.norm(predicted - recorded, axis=-1) * 1000)
            misses.append(float((predicted[ELBOW_NODES[0]] - recorded[ELBOW_NODES[0]]) @ axis) * 1000)
            if phase == "approach" and env.unwrapped.button_travel > PRESS_START_M:
                phase = "press"
            phases.append(phase)
            observation, _, terminated, _, _ = env.step(action)
            if phase == "press" and terminated:
                phase = "after"
        errors, misses, phases = np.stack(errors), np.asarray(misses), np.asarray(phases)
        row = {"episode": episode, "frames": len(actions)}
        for name in ("approach", "press", "after"):
            mask = phases == name
            if mask.any():
                row[f"{name}_steps"] = int(mask.sum())
                row[f"{name}_node_mm"] = round(float(errors[mask].mean()), 1)
                row[f"{name}_elbow_mm"] = round(float(errors[mask][:, ELBOW_NODES].mean()), 1)
        press = phases == "press"
        row["press_elbow_miss_along_axis_mm"] = round(float(misses[press].mean()), 1) if press.any() else None
        rows.append(row)
        print(json.dumps(row), flush=True)
    env.close()
    summary = {key: round(float(np.mean([r[key] for r in rows if r.get(key) is not None])), 1)
               for key in rows[0] if key.endswith("_mm")}
    print(json.dumps({"mean_over_episodes": summary}))


if __name__ == "__main__":
    main()
