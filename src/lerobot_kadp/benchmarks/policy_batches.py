"""The batches ``kadp-bench policy`` times every variant on: real observations, windowed as a policy reads them.

A scripted expert's episodes of a task (:func:`collect_env_episodes`) or a recorded dataset's
(:func:`load_dataset_episodes`); :func:`sample_batches` cuts the same training windows and
observations for every variant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_kadp.feature_keys import POINTCLOUD_KEY


# ---------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Episode:
    """Consecutive frames of one episode: states (T, 8), clouds (T, P, 3), actions (T, 8)."""

    states: np.ndarray
    clouds: np.ndarray
    actions: np.ndarray

    def __len__(self) -> int:
        return len(self.states)


def collect_env_episodes(task: str, frames: int, num_points: int, seed: int) -> list[Episode]:
    """Run the task's scripted expert until ``frames`` frames exist (new episode at each end).

    Real observations matter: the IK of KADP's sampling warm-starts from the observed
    configuration, and random joints or clouds would not cost what the task costs.
    """
    import gymnasium as gym

    import gym_kadp  # noqa: F401  (registers the tasks)
    from gym_kadp.experts.registry import make_expert

    env = gym.make(f"gym_kadp/{task}", num_points=num_points)
    expert = make_expert(task)
    episodes, remaining = [], frames
    try:
        while remaining > 0:
            episode = _expert_episode(env, expert, seed + len(episodes), remaining)
            episodes.append(episode)
            remaining -= len(episode)
    finally:
        env.close()
    return episodes


def _expert_episode(env, expert, seed: int, max_frames: int) -> Episode:
    observation, _ = env.reset(seed=seed)
    expert.reset(env)
    states, clouds, actions = [], [], []
    while len(actions) < max_frames:
        action = expert.act(observation)
        states.append(observation["agent_pos"])
        clouds.append(observation["pointcloud"])
        actions.append(action)
        observation, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return Episode(*(np.asarray(x, dtype=np.float32) for x in (states, clouds, actions)))


def load_dataset_episodes(repo_id: str, root: str | None, frames: int) -> list[Episode]:
    """The first ``frames`` frames of a recorded LeRobotDataset (``kadp-collect`` layout), by episode."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(repo_id, root=root)
    missing = {OBS_STATE, POINTCLOUD_KEY, ACTION} - set(dataset.features)
    if missing:
        raise ValueError(f"dataset {repo_id!r} lacks {sorted(missing)}; it has {sorted(dataset.features)}")
    grouped: dict[int, list[dict]] = {}
    for index in range(min(frames, len(dataset))):
        item = dataset[index]
        grouped.setdefault(int(item["episode_index"]), []).append(item)
    return [
        Episode(*(np.stack([item[key].numpy() for item in items]).astype(np.float32)
                  for key in (OBS_STATE, POINTCLOUD_KEY, ACTION)))
        for items in grouped.values()
    ]


def sample_batches(
    episodes: list[Episode], count: int, batch_size: int, n_obs_steps: int, horizon: int, seed: int
) -> list[dict[str, Tensor]]:
    """``count`` raw batches of windows, as LeRobot's delta indices lay them out.

    A window starting at frame s holds the observations s .. s + n_obs_steps - 1 and the
    actions s .. s + horizon - 1 (the chunk starts at the oldest observation). Windows
    never cross an episode, so no action padding is needed (``action_is_pad`` all False).
    """
    starts = [(e, s) for e, episode in enumerate(episodes) for s in range(len(episode) - horizon + 1)]
    if not starts:
        longest = max((len(e) for e in episodes), default=0)
        raise ValueError(f"need an episode of at least horizon={horizon} frames; the longest has {longest}")
    rng = np.random.default_rng(seed)
    batches = []
    for _ in range(count):
        picks = [starts[i] for i in rng.integers(len(starts), size=batch_size)]
        batches.append(_window_batch(episodes, picks, n_obs_steps, horizon))
    return batches


def _window_batch(episodes: list[Episode], picks: list[tuple[int, int]], n_obs: int, horizon: int) -> dict:
    def stack(field: str, length: int) -> Tensor:
        return torch.from_numpy(np.stack([getattr(episodes[e], field)[s : s + length] for e, s in picks]))

    return {
        OBS_STATE: stack("states", n_obs),
        POINTCLOUD_KEY: stack("clouds", n_obs),
        ACTION: stack("actions", horizon),
        "action_is_pad": torch.zeros(len(picks), horizon, dtype=torch.bool),
    }
