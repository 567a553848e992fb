"""The observation contract every gym_kadp task keeps, checked in one place."""

from __future__ import annotations

import numpy as np


def assert_observation_contract(env, observation: dict, num_points: int, floor_tolerance: float = 1e-3) -> None:
    """Keys, shapes, dtypes, finiteness, the declared space, and no point below the table."""
    assert set(observation) == {"agent_pos", "pointcloud"}
    assert observation["agent_pos"].shape == (8,) and observation["agent_pos"].dtype == np.float32
    cloud = observation["pointcloud"]
    assert cloud.shape == (num_points, 3) and cloud.dtype == np.float32
    assert np.all(np.isfinite(observation["agent_pos"])) and np.all(np.isfinite(cloud))
    assert env.observation_space.contains(observation)
    assert cloud[:, 2].min() >= -floor_tolerance, "no point may lie below the table top (z = 0)"
