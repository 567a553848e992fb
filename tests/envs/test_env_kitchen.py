"""The FrankaKitchen tasks behind gym_kadp's interface: observations, actions, success."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import gym_kadp  # noqa: F401  (registers the tasks)
from gym_kadp.experts.base import run_episode
from gym_kadp.experts.kitchen import (
    GraspCandidate,
    KitchenHingeCabinetExpert,
    KitchenMicrowaveExpert,
    KitchenSlideCabinetExpert,
    minimum_jerk_fractions,
    ramped_fractions,
)
from gym_kadp.tasks.kitchen import KitchenHingeCabinetEnv, KitchenMicrowaveEnv, KitchenSlideCabinetEnv

SMALL = {"num_points": 128, "pointcloud_resolution": (24, 24)}


@pytest.fixture(scope="module")
def microwave() -> KitchenMicrowaveEnv:
    env = KitchenMicrowaveEnv(**SMALL)
    yield env
    env.close()


@pytest.fixture(scope="module")
def slide() -> KitchenSlideCabinetEnv:
    env = KitchenSlideCabinetEnv(**SMALL)
    yield env
    env.close()


@pytest.mark.parametrize("task", ["KitchenMicrowave-v0", "KitchenHingeCabinet-v0", "KitchenSlideCabinet-v0"])
def test_registered_tasks_build_and_reset(task):
    env = gym.make(f"gym_kadp/{task}", **SMALL)
    observation, info = env.reset(seed=0)
    assert env.spec.max_episode_steps == 200
    assert env.action_space.shape == (8,) and env.action_space.dtype == np.float32
    assert info["is_success"] is False
    assert env.observation_space.contains(observation)
    env.close()


def test_observation_keys_shapes_dtypes(microwave):
    observation, _ = microwave.reset(seed=3)
    assert set(observation) == {"agent_pos", "pointcloud"}
    assert observation["agent_pos"].shape == (8,) and observation["agent_pos"].dtype == np.float32
    assert observation["pointcloud"].shape == (128, 3) and observation["pointcloud"].dtype == np.float32
    assert np.all(np.isfinite(observation["agent_pos"])) and np.all(np.isfinite(observation["pointcloud"]))
    # Gripper opening (metres) after the 7 joints: FrankaKitchen starts with it open.
    assert 0.06 < observation["agent_pos"][7] <= 0.09


def test_reset_is_deterministic_per_seed(microwave):
    first, _ = microwave.reset(seed=7)
    again, _ = microwave.reset(seed=7)
    other, _ = microwave.reset(seed=8)
    np.testing.assert_array_equal(first["agent_pos"], again["agent_pos"])
    np.testing.assert_array_equal(first["pointcloud"], again["pointcloud"])
    assert not np.allclose(first["agent_pos"][:7], other["agent_pos"][:7])


def test_pointcloud_has_no_robot_or_floor_points(microwave):
    microwave.reset(seed=0)
    points, geoms = microwave.pointcloud_sensor.hits(microwave.data)
    assert len(points) > 100
    assert not microwave.robot_geom[geoms].any()
    assert (geoms != microwave.model.geom("floor").id).all()


def test_pointcloud_can_include_the_robot():
    env = KitchenMicrowaveEnv(include_robot=True, **SMALL)
    env.reset(seed=0)
    points, geoms = env.pointcloud_sensor.hits(env.data)
    assert env.robot_geom[geoms].any()
    assert (geoms != env.model.geom("floor").id).all()
    env.close()


def test_pointcloud_is_in_the_robot_base_frame(microwave):
    """FrankaKitchen's base is at z = 1.8 m: points must be near the handle's base-frame position."""
    observation, _ = microwave.reset(seed=0)
    handle, _ = microwave.site_pose("microhandle_site")
    points, _ = microwave.pointcloud_sensor.hits(microwave.data)
    cloud = microwave.pointcloud_sensor.to_base(points)
    assert abs(handle[2]) < 0.05  # the handle is level with the base, 1.8 m above the floor
    assert np.min(np.linalg.norm(cloud - handle, axis=1)) < 0.06  # bar radius 2 cm + ray spacing
    assert observation["pointcloud"][:, 2].max() < 1.5  # world heights would reach above 2 m


def test_joint_targets_are_reached(microwave):
    """Absolute targets -> FrankaKitchen velocity actions (plus gravity offset) settle on the target."""
    microwave.reset(seed=0)
    target = microwave.joint_positions + np.array([0.1, 0.1, -0.1, 0.1, 0.1, 0.1, 0.1])
    for _ in range(15):
        _, _, _, _, info = microwave.step(np.append(target, 0.0).astype(np.float32))
    np.testing.assert_allclose(microwave.joint_positions, target, atol=5e-3)
    assert info["is_success"] is False


def test_gripper_command_closes_the_fingers(microwave):
    microwave.reset(seed=0)
    hold = microwave.joint_positions
    for _ in range(5):
        microwave.step(np.append(hold, 1.0))
    assert microwave.gripper_opening < 0.005


@pytest.mark.parametrize("bad", [np.full(8, np.nan), np.zeros(7), np.zeros((2, 8))])
def test_invalid_actions_raise(microwave, bad):
    microwave.reset(seed=0)
    if bad.shape == (8,):
        bad = np.append(microwave.joint_positions, np.nan)
    with pytest.raises(ValueError):
        microwave.step(bad)


def test_success_is_frankakitchens_completion_signal(slide):
    slide.reset(seed=0)
    hold = np.append(slide.joint_positions, 0.0)
    _, reward, terminated, _, info = slide.step(hold)
    assert not info["is_success"] and not terminated and reward == 0.0
    joint = slide.model.joint("slide_cabinet").id
    slide.data.qpos[slide.model.jnt_qposadr[joint]] = 0.3  # FrankaKitchen's goal is 0.37 +- 0.3
    _, reward, terminated, _, info = slide.step(hold)
    assert info["is_success"] and terminated and reward == 1.0


def test_slide_cabinet_expert_succeeds(slide):
    expert = KitchenSlideCabinetExpert()
    for seed in (0, 1):
        record = run_episode(slide, expert, seed)
        assert record.success, f"seed {seed}: slide cabinet at {record.infos[-1]['task_state']}"
        assert len(record.actions) < 200


@pytest.mark.parametrize(
    "env_class, expert_class",
    [(KitchenMicrowaveEnv, KitchenMicrowaveExpert), (KitchenHingeCabinetEnv, KitchenHingeCabinetExpert)],
    ids=["microwave", "hinge_cabinet"],
)
def test_hinged_door_experts_succeed(env_class, expert_class):
    """The gripper holds the bar turned towards the hinge, so the pull presses it into a pad."""
    env = env_class(**SMALL)
    expert = expert_class()
    record = run_episode(env, expert, seed=5)
    assert record.success, f"{env_class.__name__}: door at {record.infos[-1]['task_state']}"
    assert len(record.actions) < 200
    assert record.infos[-1]["arm_scene_contact_steps"] == 0
    env.close()


def test_hinge_cabinet_expert_keeps_its_wrist_clear_of_the_left_door():
    """Its executed episode keeps the asked clearance from the neighbouring door, which the
    wrist of a grip turned 20 deg towards the hinge passes at 2.4 cm."""
    env = KitchenHingeCabinetEnv(**SMALL)
    expert = KitchenHingeCabinetExpert()
    model, data = env.model, env.data
    left_door = [g for g in range(model.ngeom) if model.body(model.geom_bodyid[g]).name == "hingeleftdoor"
                 and model.geom_contype[g] | model.geom_conaffinity[g]]
    moving = [g for g in range(model.ngeom) if env.robot_geom[g] and model.body_weldid[model.geom_bodyid[g]]
              and model.geom_contype[g] | model.geom_conaffinity[g]]
    observation, _ = env.reset(seed=3)
    expert.reset(env)
    nearest, success = 1.0, False
    for _ in range(200):
        observation, _, terminated, truncated, info = env.step(expert.act(observation))
        nearest = min(nearest, min(mujoco.mj_geomDistance(model, data, g, h, 0.1, None) for g in moving for h in left_door))
        if terminated or truncated:
            success = info["is_success"]
            break
    assert success
    assert nearest >= expert.required_clearance - 2e-3  # the arm tracks its plan within ~2 mm
    assert expert.opening_plan(env).clearance >= expert.required_clearance
    env.close()


def test_a_plan_with_clearance_beats_a_shorter_cramped_one():
    path = np.zeros((3, 7))
    roomy = GraspCandidate(np.eye(3), np.zeros(3), path + [[0.0], [0.2], [0.4]], 0.0, clearance=0.05,
                           required_clearance=0.035)
    cramped = GraspCandidate(np.eye(3), np.zeros(3), path, 0.0, clearance=0.02, required_clearance=0.035)
    colliding = GraspCandidate(np.eye(3), np.zeros(3), path, 0.0, penetration=0.01, required_clearance=0.035)
    assert min([cramped, colliding, roomy], key=GraspCandidate.key) is roomy
    assert min([cramped, colliding], key=GraspCandidate.key) is cramped
    # Without a clearance asked for, the shorter plan wins as before.
    cramped.required_clearance = roomy.required_clearance = 0.0
    assert min([roomy, cramped], key=GraspCandidate.key) is cramped


def test_a_ramped_pull_is_on_its_way_where_a_minimum_jerk_one_still_looks_still():
    steps = 40
    ramped, smooth = ramped_fractions(steps, 4), minimum_jerk_fractions(steps)
    assert ramped[-1] == pytest.approx(1.0) and np.all(np.diff(ramped) > 0)
    tenth = steps // 10
    assert smooth[tenth - 1] < 0.01 < 0.05 < ramped[tenth - 1]
    average = 1.0 / steps
    assert np.diff(ramped, prepend=0.0).max() <= 1.875 * average


def test_hinge_cabinet_expert_pulls_right_after_it_closes():
    """No stretch of standing still between the closed grip and the pull."""
    env = KitchenHingeCabinetEnv(**SMALL)
    expert = KitchenHingeCabinetExpert()
    observation, _ = env.reset(seed=2)
    expert.reset(env)
    site = env.model.site("end_effector").id
    closed_at, moves = None, []
    for step in range(200):
        action = expert.act(observation)
        before = env.data.site_xpos[site].copy()
        observation, _, terminated, truncated, _ = env.step(action)
        if closed_at is None and action[-1] > 0.5:
            closed_at = step
        if closed_at is not None:
            moves.append(np.linalg.norm(env.data.site_xpos[site] - before))
        if terminated or truncated:
            break
    still = np.asarray(moves) < 1e-3
    # The gripper still for the closing and the short hold, then moving every step.
    assert closed_at is not None and still[: expert.closed_hold_steps].all()
    first_move = int(np.argmin(still))
    assert first_move <= expert.closed_hold_steps + 1 and not still[first_move:first_move + 20].any()
    env.close()


def test_kitchen_expert_reuses_its_opening_plan(slide):
    """The scene is fixed, so the plan from the pre-grasp on is shared between seeds."""
    expert = KitchenSlideCabinetExpert()
    slide.reset(seed=11)
    expert.reset(slide)
    first, start_first = expert.opening_plan(slide), expert._actions[0, :7].copy()
    slide.reset(seed=12)
    expert.reset(slide)
    assert expert.opening_plan(slide) is first
    assert not np.allclose(expert._actions[0, :7], start_first)  # each episode starts from its own joints
    np.testing.assert_allclose(expert._actions[-1, :7], first.path[-1])


@pytest.mark.parametrize("task", ["KitchenMicrowave-v0", "KitchenHingeCabinet-v0", "KitchenSlideCabinet-v0"])
def test_the_kitchen_tasks_robot_has_the_limits_the_env_executes(task):
    """The policy's IK and command clamp use the same limits FrankaKitchen clips its targets to."""
    from lerobot_kadp.kinematics import load_robot

    env = gym.make(f"gym_kadp/{task}", **SMALL)
    robot = load_robot(gym_kadp.task_robot(task))
    np.testing.assert_allclose(robot.lower, env.unwrapped.joint_lower, atol=1e-6)
    np.testing.assert_allclose(robot.upper, env.unwrapped.joint_upper, atol=1e-6)
    # Joint 6 is where the kitchen is tighter than the arm's model.
    assert robot.lower[5] == 0.0 and load_robot("panda").lower[5] < 0.0
    env.close()


def test_the_wrist_camera_rides_on_the_hand_as_in_the_other_panda_scenes():
    """Camera recordings take a fixed and a wrist camera on every task: FrankaKitchen's model has
    no wrist camera, so the env places one on the hand where the other scenes mount theirs."""
    from gym_kadp.tasks.pick_cube import PickCubeEnv

    def hand_frame_pose(model, data, position, rotation):
        hand = model.body("panda0_link7").id
        hand_rotation = data.xmat[hand].reshape(3, 3)
        return hand_rotation.T @ (position - data.xpos[hand]), hand_rotation.T @ rotation

    panda = PickCubeEnv(num_points=64, pointcloud_resolution=(16, 16))
    panda.reset(seed=0)
    mounted = panda.model.camera("wrist").id
    expected = hand_frame_pose(panda.model, panda.data, panda.data.cam_xpos[mounted],
                               panda.data.cam_xmat[mounted].reshape(3, 3))
    panda.close()

    env = KitchenMicrowaveEnv(obs_type="pixels", pixel_cameras=("front", "wrist"), image_size=(48, 48), **SMALL)
    try:
        observation, _ = env.reset(seed=0)
        before = observation["pixels"]["wrist"].astype(float)
        assert before.shape == (48, 48, 3) and set(observation["pixels"]) == {"front", "wrist"}
        for _ in range(2):  # at two arm configurations
            got = hand_frame_pose(env.model, env.data, *env.wrist_camera_world_pose())
            assert np.allclose(got[0], expected[0], atol=1e-6) and np.allclose(got[1], expected[1], atol=1e-6)
            env.data.qpos[6] += 1.0  # turn the hand about its last joint
            mujoco.mj_forward(env.model, env.data)
        after = env._render_camera("wrist").astype(float)
        assert np.abs(after - before).mean() > 10  # the view turned with the hand
    finally:
        env.close()
    with pytest.raises(ValueError, match="point-cloud camera 'wrist'"):
        KitchenMicrowaveEnv(pointcloud_cameras=("front", "wrist"), **SMALL)
