"""The fixed camera each task's camera recipe records shows the object the task is about."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import gym_kadp  # noqa: F401  (registers the tasks)
from lerobot_kadp.experiments.recipes import recorded_cameras

FRAME = 96
"""The recorded image size of the camera cells (pixels, square)."""


def object_pixels(task: str, body: str, cameras: tuple[str, ...], seeds: range) -> dict[str, list[int]]:
    """How many pixels of ``body`` each camera's FRAME x FRAME view shows at the reset of each seed."""
    env = gym.make(f"gym_kadp/{task}", num_points=64, pointcloud_resolution=(16, 16))
    model, data = env.unwrapped.model, env.unwrapped.data
    geoms = np.flatnonzero(model.geom_bodyid == model.body(body).id)
    renderer = mujoco.Renderer(model, FRAME, FRAME)
    renderer.enable_segmentation_rendering()
    pixels: dict[str, list[int]] = {camera: [] for camera in cameras}
    try:
        for seed in seeds:
            env.reset(seed=seed)
            for camera in cameras:
                renderer.update_scene(data, camera=camera)
                pixels[camera].append(int(np.isin(renderer.render()[..., 0], geoms).sum()))
    finally:
        renderer.close()
        env.close()
    return pixels


@pytest.mark.parametrize(("task", "body", "other_view", "gain"), [
    # The cabinet hides the cube from `front`; the overview shows it 15 pixels large.
    ("PutCubeInCabinet-v0", "cube", "overview", 3.0),
    # The SO-101's front camera shows the 3 cm cube about 5 pixels wide.
    ("SO101PickCube-v0", "cube", "front", 2.0),
])
def test_the_recorded_fixed_camera_shows_the_object_larger_than_the_view_it_replaced(task, body, other_view, gain):
    fixed, _ = recorded_cameras(task)
    pixels = object_pixels(task, body, (fixed, other_view), range(1000, 1006))
    assert min(pixels[fixed]) >= 36, pixels  # at least 6 x 6 pixels at every reset
    assert np.median(pixels[fixed]) >= gain * np.median(pixels[other_view]), pixels
