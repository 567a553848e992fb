"""PushButtonElbow-v0: placement, observations, the expert, and what counts as a press."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import gym_kadp  # noqa: F401  (registers the task ids)
from gym_kadp.base import HAND_BODIES
from gym_kadp.experts.base import GRIPPER_CLOSE_COMMAND, run_episode
from gym_kadp.experts.button_elbow import PushButtonElbowExpert
from gym_kadp.experts.planner import ArmPlanner
from gym_kadp.tasks.button_elbow import (
    AZIMUTH_RANGE,
    DISTANCE_RANGE,
    ELEVATION_RANGE,
    PRESS_THRESHOLD,
)

ENV_ID = "gym_kadp/PushButtonElbow-v0"
SMALL = {"pointcloud_resolution": (16, 16), "pointcloud_cameras": ("front",)}
FINGERTIP_BELOW_SITE = 0.05  # the closed fingertips sit this far beyond the end_effector site


@pytest.fixture(scope="module")
def env():
    environment = gym.make(ENV_ID, **SMALL)
    yield environment
    environment.close()


@pytest.fixture(scope="module")
def planner() -> ArmPlanner:
    return ArmPlanner()


def _spherical(env) -> tuple[float, float, float]:
    offset = env.unwrapped.button_face_position - env.unwrapped.shoulder_position
    distance = float(np.linalg.norm(offset))
    return distance, float(np.arcsin(offset[2] / distance)), float(np.arctan2(offset[1], offset[0]))


def test_reset_is_deterministic_and_inside_documented_ranges(env):
    first, _ = env.reset(seed=7)
    pose = (env.unwrapped.button_face_position, env.unwrapped.button_axis)
    env.reset(seed=8)
    other = env.unwrapped.button_face_position
    again, _ = env.reset(seed=7)
    np.testing.assert_array_equal(first["agent_pos"], again["agent_pos"])
    np.testing.assert_array_equal(first["pointcloud"], again["pointcloud"])
    np.testing.assert_array_equal(pose[0], env.unwrapped.button_face_position)
    np.testing.assert_array_equal(pose[1], env.unwrapped.button_axis)
    assert np.linalg.norm(other - pose[0]) > 1e-3

    eps = 1e-9
    for seed in range(20):
        env.reset(seed=seed)
        distance, elevation, azimuth = _spherical(env)
        assert DISTANCE_RANGE[0] - eps <= distance <= DISTANCE_RANGE[1] + eps
        assert ELEVATION_RANGE[0] - eps <= elevation <= ELEVATION_RANGE[1] + eps
        assert AZIMUTH_RANGE[0] - eps <= azimuth <= AZIMUTH_RANGE[1] + eps
        axis = env.unwrapped.button_axis
        ray = env.unwrapped.button_face_position - env.unwrapped.shoulder_position
        assert abs(axis[2]) < 1e-9 and abs(axis @ ray) < 1e-9  # horizontal, tangential
        assert abs(env.unwrapped.button_travel) < 1e-12


def test_observations_have_the_declared_keys_shapes_and_no_points_below_the_table():
    env = gym.make(ENV_ID, pointcloud_resolution=(32, 32), num_points=128)
    try:
        for seed in (0, 3, 11):
            observation, info = env.reset(seed=seed)
            assert set(observation) == {"agent_pos", "pointcloud"}
            assert observation["agent_pos"].shape == (8,) and observation["agent_pos"].dtype == np.float32
            assert observation["pointcloud"].shape == (128, 3) and observation["pointcloud"].dtype == np.float32
            assert env.observation_space.contains(observation)
            assert all(np.all(np.isfinite(value)) for value in observation.values())
            assert info["is_success"] is False
            # Every ray hit (not only the sampled points) lies on or above the table top.
            points, geoms = env.unwrapped.pointcloud_sensor.hits(env.unwrapped.data)
            assert len(points) >= 20
            assert points[:, 2].min() >= -1e-6
            names = {env.unwrapped.model.geom(int(g)).name for g in np.unique(geoms)}
            assert names <= {"button", "button_housing", "button_post", "button_foot"} and "button_post" in names
            assert len(np.unique(observation["pointcloud"], axis=0)) > 10
    finally:
        env.close()


@pytest.mark.parametrize("seed", [3, 42])
def test_expert_presses_the_button_with_the_elbow(env, planner, seed):
    touching: set[str] = set()
    expert = PushButtonElbowExpert(planner)
    record = run_episode(env, expert, seed, on_step=lambda *_: touching.update(env.unwrapped.button_contact_bodies))
    touching.update(env.unwrapped.button_contact_bodies)
    assert record.success
    assert len(record.actions) < env.spec.max_episode_steps
    assert env.unwrapped.button_travel >= PRESS_THRESHOLD
    assert touching and not touching & set(HAND_BODIES)
    assert touching <= {"panda0_link3", "panda0_link4"}
    assert record.infos[-1]["robot_scene_contact_steps"] == 0
    # Only joints 1-3 move, as in the paper.
    actions = np.asarray(record.actions)
    np.testing.assert_allclose(actions[:, 3:7], np.tile(env.unwrapped.home[3:], (len(actions), 1)), atol=1e-6)


def test_elbow_touch_short_of_the_threshold_is_not_a_success(env, planner):
    expert = PushButtonElbowExpert(planner, press_depth=0.003, retreat=True)  # backs out: the spring must return it
    env.reset(seed=3)
    joints, gripper = expert.plan(env.unwrapped)
    travels, arm_touch = [], False
    for action in np.column_stack([joints, gripper]):
        _, _, terminated, _, info = env.step(action)
        assert not terminated and not info["is_success"]
        travels.append(env.unwrapped.button_travel)
        arm_touch |= any(body not in HAND_BODIES for body in env.unwrapped.button_contact_bodies)
    assert arm_touch, "the elbow never reached the button: the test would prove nothing"
    assert 0.0005 < max(travels) < PRESS_THRESHOLD
    assert abs(travels[-1]) < 1e-3  # the spring returns the button once the elbow leaves


def _face_up_under_the_gripper(env, planner) -> np.ndarray:
    """Turn the stand so the button faces up 2 cm below the home fingertips; returns the site."""
    inner = env.unwrapped
    site = planner.gripper_position(inner.home)
    stand = inner.model.body("button_stand").id
    # Press axis (stand x) down; stand z (its post) along +x, away from the robot.
    rotation = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]]).T
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.ravel())
    inner.model.body_pos[stand] = site - [0.0, 0.0, FINGERTIP_BELOW_SITE + 0.02]
    inner.model.body_quat[stand] = quat
    mujoco.mj_forward(inner.model, inner.data)
    np.testing.assert_allclose(inner.button_axis, [0.0, 0.0, -1.0], atol=1e-9)
    return site


def test_a_press_by_the_hand_does_not_count(env, planner):
    env.reset(seed=0)
    site = _face_up_under_the_gripper(env, planner)
    inner = env.unwrapped
    rotation = planner.configuration.get_transform_frame_to_world("end_effector", "site").rotation().as_matrix()
    down = planner.linear_move(inner.home, site - [0.0, 0.0, 0.04], rotation, seconds=2.0, posture=inner.home)
    path = np.vstack([np.repeat(inner.home[None], 5, axis=0), down, np.repeat(down[-1:], 5, axis=0)])
    travels, hand_touch = [], False
    for q in path:
        _, _, terminated, _, info = env.step(np.append(q, GRIPPER_CLOSE_COMMAND))
        assert not terminated and not info["is_success"]
        travels.append(inner.button_travel)
        touching = set(inner.button_contact_bodies)
        assert touching <= set(HAND_BODIES)
        hand_touch |= bool(touching)
    assert hand_touch
    assert max(travels) >= PRESS_THRESHOLD + 0.002  # well past the threshold, yet no success


@pytest.mark.parametrize("shape", [(7,), (9,), (2, 8)])
def test_wrongly_shaped_action_raises(env, shape):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(shape, dtype=np.float32))


def test_demonstrations_hold_the_press_instead_of_backing_out(env, planner):
    """Recorded demos (finish_plan) end pressing: no retreat back through the approach's poses."""
    record = run_episode(env, PushButtonElbowExpert(planner), seed=5, finish_plan=True)
    first_success = next(i for i, info in enumerate(record.infos) if info["is_success"])
    after = np.asarray(record.actions[first_success + 1 :])
    assert len(after) >= 5
    # The press stroke's last millimetres, then one held target: nothing backs out (the old retreat turned the arm ~0.2 rad).
    assert np.abs(after - after[-1]).max() < 2e-3
    assert all(info["is_success"] for info in record.infos[first_success:])  # still pressed at the end
