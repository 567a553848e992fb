"""SO101PushButtonElbow-v0: placement, observations, the expert, and which link's press counts."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gym_kadp import task_robot  # importing gym_kadp registers the tasks
from gym_kadp.experts.base import GRIPPER_OPEN_COMMAND, run_episode
from gym_kadp.experts.registry import make_expert
from gym_kadp.experts.so101_push_button_elbow import SO101PushButtonElbowExpert
from gym_kadp.tasks.so101_push_button_elbow import (
    AZIMUTH_RANGE,
    ELBOW_BODIES,
    HEIGHT_RANGE,
    PRESS_THRESHOLD,
    RADIUS_RANGE,
)

from lerobot_kadp.envs.configs import KADPEnvConfig

TASK = "SO101PushButtonElbow-v0"
SMALL = {"num_points": 64, "pointcloud_resolution": (16, 16), "pointcloud_cameras": ("front",)}


@pytest.fixture(scope="module")
def env():
    environment = gym.make(f"gym_kadp/{TASK}", **SMALL)
    yield environment
    environment.close()


@pytest.fixture(scope="module")
def expert() -> SO101PushButtonElbowExpert:
    return make_expert(TASK)


def _cylindrical(task) -> tuple[float, float, float]:
    offset = task.button_face_position - task.pan_axis_position
    return float(np.hypot(offset[0], offset[1])), float(task.button_face_position[2]), float(np.arctan2(offset[1], offset[0]))


def test_reset_is_deterministic_and_inside_documented_ranges(env):
    task = env.unwrapped
    first, _ = env.reset(seed=7)
    pose = (task.button_face_position, task.button_axis)
    env.reset(seed=8)
    assert np.linalg.norm(task.button_face_position - pose[0]) > 1e-3
    again, _ = env.reset(seed=7)
    np.testing.assert_array_equal(first["pointcloud"], again["pointcloud"])
    np.testing.assert_array_equal(pose[0], task.button_face_position)
    np.testing.assert_array_equal(pose[1], task.button_axis)
    eps = 1e-9
    for seed in range(20):
        env.reset(seed=seed)
        radius, height, azimuth = _cylindrical(task)
        assert RADIUS_RANGE[0] - eps <= radius <= RADIUS_RANGE[1] + eps
        assert HEIGHT_RANGE[0] - eps <= height <= HEIGHT_RANGE[1] + eps
        assert AZIMUTH_RANGE[0] - eps <= azimuth <= AZIMUTH_RANGE[1] + eps
        axis, ray = task.button_axis, task.button_face_position - task.pan_axis_position
        assert abs(axis[2]) < 1e-9 and abs(axis[:2] @ ray[:2]) < 1e-9  # horizontal, tangential
        assert np.cross(ray[:2], axis[:2]) < 0  # clockwise seen from above: a positive pan presses
        assert abs(task.button_travel) < 1e-3


def test_observations_are_the_so101_interface_and_see_the_stand_not_the_robot():
    environment = gym.make(f"gym_kadp/{TASK}", num_points=128, pointcloud_resolution=(32, 32))
    try:
        observation, info = environment.reset(seed=3)
        task = environment.unwrapped
        assert set(observation) == {"agent_pos", "pointcloud"}
        assert observation["agent_pos"].shape == (6,) and environment.action_space.shape == (6,)
        assert observation["pointcloud"].shape == (128, 3) and environment.observation_space.contains(observation)
        assert info["is_success"] is False
        points, geoms = task.pointcloud_sensor.hits(task.data)
        names = {task.model.geom(int(g)).name for g in np.unique(geoms)}
        assert names == {"button", "button_housing", "button_post", "button_foot"}  # no robot, no table
        assert points[:, 2].min() >= -1e-6
    finally:
        environment.close()
    assert task_robot(TASK) == "so101"
    assert KADPEnvConfig(task=TASK, num_points=64).features["agent_pos"].shape == (6,)


@pytest.mark.parametrize("seed", [0, 5, 11])
def test_the_expert_presses_with_the_forearm_without_touching_the_stand(env, expert, seed):
    touching: set[str] = set()
    record = run_episode(env, expert, seed, on_step=lambda *_: touching.update(env.unwrapped.button_contact_bodies),
                         finish_plan=True)
    touching.update(env.unwrapped.button_contact_bodies)
    assert record.success and len(record.actions) < env.spec.max_episode_steps
    assert env.unwrapped.button_travel >= PRESS_THRESHOLD  # still pressed when the plan ends
    assert touching and touching <= set(ELBOW_BODIES)
    assert record.infos[-1]["robot_scene_contact_steps"] == 0
    actions = np.asarray(record.actions)
    assert np.all(actions >= env.action_space.low) and np.all(actions <= env.action_space.high)


def test_holding_still_never_succeeds(env):
    observation, _ = env.reset(seed=2)
    hold = observation["agent_pos"].copy()
    truncated = False
    while not truncated:
        _, _, terminated, truncated, info = env.step(hold)
        assert not terminated and not info["is_success"]
    assert abs(env.unwrapped.button_travel) < 1e-3


def test_a_forearm_touch_short_of_the_threshold_is_not_a_success(env):
    shallow = SO101PushButtonElbowExpert(press_depth=0.002)
    touching: set[str] = set()
    travels: list[float] = []

    def watch(*_) -> None:
        touching.update(env.unwrapped.button_contact_bodies)
        travels.append(env.unwrapped.button_travel)

    record = run_episode(env, shallow, seed=0, on_step=watch, finish_plan=True)
    assert not record.success
    assert touching & set(ELBOW_BODIES), "the forearm never reached the button: the test would prove nothing"
    assert 0.0005 < max(travels) < PRESS_THRESHOLD


def test_a_press_by_the_gripper_does_not_count(env):
    """The button moved out to where the hanging gripper passes: the same swing presses it fully, no success."""
    env.reset(seed=0)
    task = env.unwrapped
    azimuth, radius, height = np.deg2rad(-40.0), 0.19, 0.12  # beside the gripper, below the forearm
    stand = task.model.body("button_stand").id
    yaw = azimuth - np.pi / 2
    task.model.body_pos[stand] = task.pan_axis_position + [radius * np.cos(azimuth), radius * np.sin(azimuth), 0.0]
    task.model.body_pos[stand, 2] = height
    task.model.body_quat[stand] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    mujoco.mj_forward(task.model, task.data)
    travels, touching = [], set()
    for pan in np.linspace(0.0, 0.75, 30):
        q = task.home.copy()
        q[0] = pan
        _, _, terminated, _, info = env.step(task.convention_action(q, np.array(GRIPPER_OPEN_COMMAND)))
        assert not terminated and not info["is_success"]
        travels.append(task.button_travel)
        touching.update(task.button_contact_bodies)
    assert touching and not touching & set(ELBOW_BODIES)
    assert max(travels) >= PRESS_THRESHOLD + 0.003  # well past the threshold, yet no success
