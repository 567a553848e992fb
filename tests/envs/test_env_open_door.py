"""OpenDoor-v0: seeded door placement, observations, success detection, safe actions, expert."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers.observation_checks import assert_observation_contract

import gym_kadp  # noqa: F401  (registers the environments)
from gym_kadp.experts.base import run_episode
from gym_kadp.experts.open_door import OpenDoorExpert
from gym_kadp.tasks.open_door import (
    DOOR_X_RANGE,
    DOOR_Y_RANGE,
    DOOR_YAW_RANGE,
    SUCCESS_ANGLE,
)

NUM_POINTS = 128


@pytest.fixture(scope="module")
def env():
    environment = gym.make(
        "gym_kadp/OpenDoor-v0", num_points=NUM_POINTS, pointcloud_resolution=(16, 16), pointcloud_cameras=("front",)
    )
    yield environment
    environment.close()


@pytest.fixture(scope="module")
def expert() -> OpenDoorExpert:
    return OpenDoorExpert()


def hold_still(env) -> np.ndarray:
    """An action that keeps the arm where it is with the gripper open."""
    return np.append(env.unwrapped.joint_positions, 0.0).astype(np.float32)


def test_same_seed_same_episode_start(env):
    first, _ = env.reset(seed=3)
    pose = (env.unwrapped.door_position, env.unwrapped.door_yaw)
    second, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first["agent_pos"], second["agent_pos"])
    np.testing.assert_array_equal(first["pointcloud"], second["pointcloud"])
    np.testing.assert_array_equal(pose[0], env.unwrapped.door_position)
    assert pose[1] == env.unwrapped.door_yaw


def test_different_seeds_move_the_door(env):
    env.reset(seed=3)
    position, yaw = env.unwrapped.door_position, env.unwrapped.door_yaw
    other, _ = env.reset(seed=4)
    assert np.linalg.norm(env.unwrapped.door_position - position) > 1e-3
    assert abs(env.unwrapped.door_yaw - yaw) > 1e-3
    first, _ = env.reset(seed=3)
    assert not np.array_equal(first["pointcloud"], other["pointcloud"])


def test_door_poses_stay_in_documented_ranges_and_start_closed(env):
    xs, ys, yaws = [], [], []
    for seed in range(20):
        env.reset(seed=seed)
        door = env.unwrapped
        x, y, z = door.door_position
        xs.append(x), ys.append(y), yaws.append(door.door_yaw)
        assert z == 0.0
        assert door.hinge_angle == 0.0
    assert DOOR_X_RANGE[0] <= min(xs) and max(xs) <= DOOR_X_RANGE[1]
    assert DOOR_Y_RANGE[0] <= min(ys) and max(ys) <= DOOR_Y_RANGE[1]
    assert DOOR_YAW_RANGE[0] <= min(yaws) and max(yaws) <= DOOR_YAW_RANGE[1]
    # Spread over the ranges, not stuck at one pose.
    assert np.ptp(xs) > 0.05 and np.ptp(ys) > 0.07 and np.ptp(yaws) > np.deg2rad(12)


def test_observations_match_their_space(env):
    observation, info = env.reset(seed=0)
    assert_observation_contract(env, observation, NUM_POINTS)
    cloud = observation["pointcloud"]
    assert info["is_success"] is False
    # The door (half a metre tall) is what the camera sees.
    assert cloud[:, 2].max() > 0.4
    assert np.all(np.abs(cloud[:, 0] - env.unwrapped.door_position[0]) < 0.3)


def test_handle_geometry_follows_the_hinge(env):
    env.reset(seed=5)
    door = env.unwrapped
    np.testing.assert_allclose(door.handle_position, door.handle_position_at(0.0), atol=1e-9)
    door.set_hinge_angle(np.deg2rad(40.0))
    np.testing.assert_allclose(door.handle_position, door.handle_position_at(np.deg2rad(40.0)), atol=1e-9)
    # Opening swings the handle towards the robot, on a circle about the hinge axis.
    assert door.handle_position[0] < door.handle_position_at(0.0)[0] - 0.1
    radius = np.linalg.norm((door.handle_position - door.hinge_point)[:2])
    np.testing.assert_allclose(radius, np.linalg.norm((door.handle_position_at(0.0) - door.hinge_point)[:2]))


def test_near_miss_is_not_a_success(env):
    env.reset(seed=1)
    door = env.unwrapped
    door.set_hinge_angle(np.deg2rad(15.0))
    assert not door._is_success()
    _, reward, terminated, _, info = env.step(hold_still(env))
    assert info["is_success"] is False and not terminated and reward == 0.0
    # The damped, frictional hinge leaves a door where it was put.
    assert abs(door.hinge_angle - np.deg2rad(15.0)) < np.deg2rad(1.0)
    door.set_hinge_angle(SUCCESS_ANGLE + np.deg2rad(1.0))
    assert door._is_success()


def test_holding_still_does_not_open_the_door(env):
    env.reset(seed=2)
    for _ in range(20):
        _, _, terminated, _, info = env.step(hold_still(env))
        assert not terminated and info["is_success"] is False
    assert abs(env.unwrapped.hinge_angle) < 1e-3


def test_the_door_cannot_be_pushed_the_wrong_way(env):
    env.reset(seed=2)
    door = env.unwrapped
    door.set_hinge_angle(-0.3)
    for _ in range(5):
        env.step(hold_still(env))
    assert door.hinge_angle > -0.02


@pytest.mark.parametrize(
    "action",
    [np.zeros(7), np.zeros(9), np.zeros((2, 8)), np.append(np.zeros(7), np.nan), np.full(8, np.inf)],
    ids=["too-short", "too-long", "2d", "nan-gripper", "inf"],
)
def test_bad_actions_raise(env, action):
    env.reset(seed=0)
    before = env.unwrapped.data.qpos.copy()
    with pytest.raises(ValueError):
        env.step(action)
    np.testing.assert_array_equal(env.unwrapped.data.qpos, before)


@pytest.mark.parametrize("seed", [0, 7, 42])
def test_expert_grasps_the_handle_and_opens_the_door(env, expert, seed):
    door = env.unwrapped
    held = []

    def on_step(observation, action):
        if door.hinge_angle > np.deg2rad(5.0):
            held.append(
                door.body_contact("door_handle", "panda0_leftfinger")
                and door.body_contact("door_handle", "panda0_rightfinger")
            )

    record = run_episode(env, expert, seed, on_step)
    assert record.success
    assert len(record.actions) < door.max_episode_steps
    assert door.hinge_angle > SUCCESS_ANGLE
    # Opened by holding the bar between both fingers, not by pushing or hooking it.
    assert held and all(held)
    assert record.infos[-1]["robot_scene_contact_steps"] == 0
    actions = np.asarray(record.actions)
    assert np.all(np.isfinite(actions)) and env.action_space.contains(actions[-1])


def test_the_fingers_squeeze_the_bar_like_a_real_gripper(env, expert):
    """A few newtons of grip let a slightly-off pull draw the bar out; a real Panda grips with 20-70 N."""
    import mujoco

    door = env.unwrapped
    squeeze = []

    def on_step(observation, action):
        if door.hinge_angle > np.deg2rad(5.0):
            force = np.zeros(6)
            total = 0.0
            fingers = {door.model.body(name).id for name in ("panda0_leftfinger", "panda0_rightfinger")}
            handle = door.model.body("door_handle").id
            for index, contact in enumerate(door.data.contact[: door.data.ncon]):
                bodies = {int(door.model.geom_bodyid[contact.geom1]), int(door.model.geom_bodyid[contact.geom2])}
                if handle in bodies and bodies & fingers:
                    mujoco.mj_contactForce(door.model, door.data, index, force)
                    total += abs(force[0])  # normal force
            squeeze.append(total)

    assert run_episode(env, expert, 3, on_step).success
    assert np.median(squeeze) > 30.0  # both fingers together, newtons
