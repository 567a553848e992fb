"""SO101PickCube-v0: LeRobot's SO-101 interface, point clouds, and the scripted expert."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gym_kadp  # noqa: F401  (registers the tasks)
from gym_kadp.experts.base import run_episode
from gym_kadp.experts.registry import make_expert
from gym_kadp.scene import ROBOT_VISUAL_GROUP, TASK_GROUP
from gym_kadp.so101_base import GRIPPER_HOLDING_TORQUE
from gym_kadp.tasks.so101_pick_cube import CUBE_HALF_SIZE
from lerobot_kadp.diagnostics.grasp_tolerance import aim_off
from lerobot_kadp.envs.configs import KADPEnvConfig
from lerobot_kadp.kinematics import load_robot

TASK = "SO101PickCube-v0"


@pytest.fixture(scope="module")
def env():
    environment = gym.make(f"gym_kadp/{TASK}", num_points=128, pointcloud_resolution=(48, 48))
    yield environment
    environment.close()


def test_the_interface_is_lerobots_so101_convention(env):
    observation, _ = env.reset(seed=0)
    task = env.unwrapped
    robot = load_robot("so101")
    assert observation["agent_pos"].shape == (6,) and env.action_space.shape == (6,)
    assert np.allclose(observation["agent_pos"][:5], np.degrees(robot.home), atol=1e-3)
    assert observation["agent_pos"][5] == pytest.approx(100.0)  # the jaw starts fully open
    assert np.allclose(env.action_space.low[:5], np.degrees(robot.lower), atol=1e-3)
    assert (env.action_space.low[5], env.action_space.high[5]) == (0.0, 100.0)
    # Degrees in, radians inside: holding the observed pose keeps the arm where it is.
    for _ in range(3):
        observation, *_ = env.step(observation["agent_pos"])
    assert np.allclose(task.joint_positions, robot.home, atol=0.02)
    with pytest.raises(ValueError, match=r"6 finite values \['shoulder_pan.pos'"):
        env.step(np.zeros(8))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(6, np.nan))


def test_commands_beyond_the_limits_are_clamped_inside(env):
    env.reset(seed=1)
    task = env.unwrapped
    for _ in range(25):
        env.step(np.array([500.0, -500.0, 500.0, -500.0, 500.0, 0.0], dtype=np.float32))
        arm_targets = task.data.ctrl[task.arm_actuators]
        assert np.all(arm_targets >= task.joint_lower - 1e-9) and np.all(arm_targets <= task.joint_upper + 1e-9)
    assert task.data.ctrl[task.finger_actuators][0] == pytest.approx(task.gripper_closed_target)


def test_the_point_cloud_sees_the_cube_not_the_robot(env):
    observation, _ = env.reset(seed=2)
    task = env.unwrapped
    cloud = observation["pointcloud"]
    assert cloud.shape == (128, 3) and np.all(np.isfinite(cloud))
    assert np.abs(cloud - task.cube_position).max() < CUBE_HALF_SIZE * 1.8
    robot_groups = set(task.model.geom_group[task.robot_geom].tolist())
    assert TASK_GROUP not in robot_groups and ROBOT_VISUAL_GROUP in robot_groups


def test_the_expert_picks_the_cube_in_at_least_19_of_20_seeds(env):
    expert = make_expert(TASK)
    outcomes = []
    for seed in range(20):
        record = run_episode(env, expert, seed=seed, finish_plan=True)
        outcomes.append(record.success)
        actions = np.asarray(record.actions)
        assert actions.shape[1] == 6 and set(np.unique(actions[:, 5])) <= {0.0, 100.0}
        assert np.all(actions >= env.action_space.low) and np.all(actions <= env.action_space.high)
    assert sum(outcomes) >= 19, outcomes


def test_the_grasp_holds_when_it_lands_millimetres_off_as_a_learned_one_does(env):
    """At the follower's holding torque the jaw squeezes the cube instead of knocking it away:
    the expert aiming 5 mm to the side or 8 mm off along the closing direction still lifts it
    (at the servo's full torque it lifted it on 0-1 of 20 seeds), while 16 mm short of the cube
    the moving jaw never reaches it."""
    task = env.unwrapped
    assert task.model.actuator_forcerange[task.finger_actuators][0].tolist() == [
        -GRIPPER_HOLDING_TORQUE, GRIPPER_HOLDING_TORQUE]
    expert = make_expert(TASK)
    for offset_mm, lifts in (((0, 5), True), ((0, -5), True), ((8, 0), True), ((-8, 0), True), ((16, 0), False)):
        aim_off(expert, np.array([*offset_mm, 0.0]) / 1000)
        outcomes = [run_episode(env, expert, seed=seed).success for seed in (1000, 1001)]
        assert outcomes == [lifts, lifts], (offset_mm, outcomes)


def test_the_lerobot_env_config_reads_the_tasks_robot():
    so101 = KADPEnvConfig(task=TASK, num_points=64)
    assert so101.features["action"].shape == (6,) and so101.features["agent_pos"].shape == (6,)
    assert KADPEnvConfig(task="PickCube-v0").features["agent_pos"].shape == (8,)


def test_a_jaw_torque_beyond_the_servo_is_refused_before_the_scene_is_built():
    with pytest.raises(ValueError, match=r"jaw_torque must be in \(0, 3.35\] N m.*got 5.0"):
        gym.make(f"gym_kadp/{TASK}", jaw_torque=5.0)
    with pytest.raises(ValueError, match=r"got 0"):
        gym.make(f"gym_kadp/{TASK}", jaw_torque=0)
