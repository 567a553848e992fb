"""PickCube-v0 and the machinery all gym_kadp tasks share (control, point clouds, contacts)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gym_kadp  # noqa: F401
from gym_kadp.experts.base import run_episode
from gym_kadp.experts.pick_cube import PickCubeExpert
from gym_kadp.tasks.pick_cube import CUBE_HALF_SIZE, paper_placements

SMALL = {"pointcloud_resolution": (24, 24), "pointcloud_cameras": ("front", "left", "right"), "num_points": 256}


@pytest.fixture
def env():
    environment = gym.make("gym_kadp/PickCube-v0", **SMALL)
    yield environment
    environment.close()


def test_reset_is_deterministic(env):
    first, _ = env.reset(seed=3)
    cube = env.unwrapped.cube_position
    second, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first["pointcloud"], second["pointcloud"])
    np.testing.assert_array_equal(cube, env.unwrapped.cube_position)
    env.reset(seed=4)
    assert not np.allclose(cube, env.unwrapped.cube_position)


def test_episode_log_has_one_line_per_finished_episode(tmp_path):
    import json

    log = tmp_path / "episodes.jsonl"
    environment = gym.make("gym_kadp/PickCube-v0", episode_log=str(log), **SMALL)
    try:
        expert = PickCubeExpert()
        solved = run_episode(environment, expert, 7)
        environment.reset(seed=8)  # ends episode 7: its line is written now
        lines = [json.loads(line) for line in log.read_text().splitlines()]
        assert lines == [{
            "seed": 7, "steps": len(solved.actions), "success": True, "arm_scene_contact_steps": 0,
            "robot_scene_contact_steps": 0, "max_arm_scene_contacts": 0,
        }]
        # A hand pressed down onto the table is a robot-scene contact, counted per step.
        home = environment.unwrapped.home.copy()
        reach = home.copy()
        reach[1], reach[3] = 1.2, -0.9  # shoulder forward and elbow open: the hand goes into the table
        for _ in range(25):
            environment.step(np.append(reach, 0.0).astype(np.float32))
    finally:
        environment.close()  # ends episode 8
    last = json.loads(log.read_text().splitlines()[-1])
    assert last["seed"] == 8 and last["steps"] == 25 and not last["success"]
    assert last["robot_scene_contact_steps"] > 0


def test_cube_stays_inside_the_documented_square(env):
    for seed in range(20):
        env.reset(seed=seed)
        x, y, z = env.unwrapped.cube_position
        assert 0.4 <= x <= 0.6 and -0.1 <= y <= 0.1 and z == pytest.approx(CUBE_HALF_SIZE)


def test_observation_keys_shapes_and_no_floor_or_table_points(env):
    observation, info = env.reset(seed=0)
    assert set(observation) == {"agent_pos", "pointcloud"}
    assert observation["agent_pos"].shape == (8,) and observation["agent_pos"].dtype == np.float32
    assert observation["pointcloud"].shape == (256, 3) and observation["pointcloud"].dtype == np.float32
    assert np.all(np.isfinite(observation["pointcloud"]))
    # Only the cube is in the cloud: nothing below the table top, nothing far from the cube.
    assert observation["pointcloud"][:, 2].min() >= -1e-3
    distance = np.linalg.norm(observation["pointcloud"] - env.unwrapped.cube_position, axis=1)
    assert distance.max() < 0.05
    assert info["is_success"] is False
    np.testing.assert_allclose(observation["agent_pos"][:7], env.unwrapped.home, atol=1e-6)


def test_pixels_on_request():
    environment = gym.make("gym_kadp/PickCube-v0", obs_type="pointcloud_pixels", image_size=(64, 48), **SMALL)
    observation, _ = environment.reset(seed=0)
    frame = observation["pixels"]["overview"]  # videos' default view: the whole arm and the task
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    assert environment.render().shape == (48, 64, 3)
    environment.close()


def test_robot_in_the_point_cloud_on_request():
    environment = gym.make("gym_kadp/PickCube-v0", include_robot=True, **SMALL)
    observation, _ = environment.reset(seed=0)
    cube = environment.unwrapped.cube_position
    assert np.linalg.norm(observation["pointcloud"] - cube, axis=1).max() > 0.2  # arm points
    environment.close()


def test_expert_succeeds_on_fixed_seeds(env):
    expert = PickCubeExpert()
    for seed in (0, 7):
        episode = run_episode(env, expert, seed)
        assert episode.success
        assert episode.infos[-1]["robot_scene_contact_steps"] == 0
        assert len(episode.actions) < env.unwrapped.max_episode_steps


def test_success_rejects_a_pushed_but_not_lifted_cube(env):
    env.reset(seed=0)
    unwrapped = env.unwrapped
    address = unwrapped._cube_qpos
    unwrapped.data.qpos[address : address + 2] += 0.05  # pushed along the table
    import mujoco

    mujoco.mj_forward(unwrapped.model, unwrapped.data)
    assert not unwrapped._is_success()
    unwrapped.data.qpos[address + 2] = CUBE_HALF_SIZE + 0.08  # up in the air, but not held
    mujoco.mj_forward(unwrapped.model, unwrapped.data)
    assert not unwrapped._is_success()


@pytest.mark.parametrize("bad", [np.zeros(7), np.zeros((2, 8)), np.full(8, np.nan)])
def test_bad_actions_raise(env, bad):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(8,\)|finite"):
        env.step(bad)


def test_actions_are_clipped_and_rate_limited(env):
    env.reset(seed=0)
    unwrapped = env.unwrapped
    far = np.append(unwrapped.joint_upper + 1.0, 0.0)
    env.step(far)
    commanded = unwrapped.data.ctrl[unwrapped.arm_actuators]
    step = np.abs(commanded - unwrapped.home)
    assert np.all(step <= unwrapped.controller.max_step + 1e-9)
    assert np.all(commanded <= unwrapped.joint_upper)


def test_episode_truncates_at_the_step_limit(env):
    env.reset(seed=0)
    hold = np.append(env.unwrapped.home, 0.0)
    for step in range(env.unwrapped.max_episode_steps):
        _, _, terminated, truncated, info = env.step(hold)
        assert not terminated
    assert truncated and not info["is_success"]


def test_paper_placements():
    assert paper_placements("demo5").shape == (5, 2)
    assert paper_placements("demo13").shape == (13, 2)
    assert len({tuple(p) for p in paper_placements("eval25")}) == 25
    with pytest.raises(ValueError, match="demo5, demo13, eval25"):
        paper_placements("demo7")


def test_placement_mode_pins_the_cube():
    environment = gym.make("gym_kadp/PickCube-v0", placement="demo13", **SMALL)
    placements = paper_placements("demo13")
    for seed in (0, 5, 13):
        environment.reset(seed=seed)
        np.testing.assert_allclose(environment.unwrapped.cube_position[:2], placements[seed % 13])
    environment.close()
