"""PutCubeInCabinet-v0: seeding, observations, the expert, and what counts as success."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers.observation_checks import assert_observation_contract

import gym_kadp  # noqa: F401  (registers the gym_kadp/* ids)
from gym_kadp.experts.base import run_episode
from gym_kadp.experts.cabinet import INSERT_POSTURE, PutCubeInCabinetExpert
from gym_kadp.experts.pick_cube import SITE_ABOVE_GRASP
from gym_kadp.experts.planner import ArmPlanner, forward_rotation, retime_without_stops, top_down_rotation
from gym_kadp.experts.timing import minimum_jerk
from gym_kadp.tasks.cabinet import CUBE_X_RANGE, CUBE_Y_RANGE, CUBE_YAW_RANGE
from gym_kadp.tasks.pick_cube import CUBE_HALF_SIZE

NUM_POINTS = 128


def make_env():
    return gym.make(
        "gym_kadp/PutCubeInCabinet-v0", num_points=NUM_POINTS,
        pointcloud_resolution=(16, 16), pointcloud_cameras=("front",),
    )


@pytest.fixture(scope="module")
def env():
    environment = make_env()
    yield environment
    environment.close()


@pytest.fixture(scope="module")
def planner() -> ArmPlanner:
    return ArmPlanner()


def on_floor(env, x: float, y: float = 0.0) -> list[float]:
    return [x, y, env.unwrapped.cabinet.floor_z + CUBE_HALF_SIZE]


def test_reset_is_deterministic_and_within_the_documented_ranges(env):
    task = env.unwrapped
    first, _ = env.reset(seed=11)
    pose = np.append(task.cube_position, task.cube_yaw)
    second, _ = env.reset(seed=11)
    np.testing.assert_array_equal(np.append(task.cube_position, task.cube_yaw), pose)
    np.testing.assert_array_equal(first["pointcloud"], second["pointcloud"])
    np.testing.assert_array_equal(first["agent_pos"], second["agent_pos"])

    poses = []
    for seed in range(8):
        env.reset(seed=seed)
        x, y, z = task.cube_position
        poses.append((x, y, task.cube_yaw))
        assert CUBE_X_RANGE[0] <= x <= CUBE_X_RANGE[1]
        assert CUBE_Y_RANGE[0] <= y <= CUBE_Y_RANGE[1]
        assert CUBE_YAW_RANGE[0] <= task.cube_yaw <= CUBE_YAW_RANGE[1]
        assert z == pytest.approx(CUBE_HALF_SIZE)
    assert len({np.round(p, 6).tobytes() for p in map(np.asarray, poses)}) == len(poses)


def test_observation_matches_its_space_and_sees_the_cabinet(env):
    observation, info = env.reset(seed=3)
    assert_observation_contract(env, observation, NUM_POINTS, floor_tolerance=1e-4)
    cloud = observation["pointcloud"]
    # The cabinet is a task fixture (TASK_GROUP), so its front edge shows in the cloud.
    assert np.any(cloud[:, 0] > env.unwrapped.cabinet.front_x - 0.01)
    assert info["arm_scene_contacts"] == 0 and not info["is_success"]


def cube_points(cloud: np.ndarray, cube: np.ndarray) -> int:
    return int((np.abs(cloud - cube).max(axis=1) < CUBE_HALF_SIZE + 1e-3).sum())


def test_the_cloud_is_the_cube_by_default_and_uniform_sampling_is_one_flag_away():
    kwargs = {"num_points": 256, "pointcloud_resolution": (48, 48)}
    balanced = gym.make("gym_kadp/PutCubeInCabinet-v0", object_point_share=0.5, **kwargs)
    segmented = gym.make("gym_kadp/PutCubeInCabinet-v0", **kwargs)
    uniform = gym.make("gym_kadp/PutCubeInCabinet-v0", object_point_share=0.0, **kwargs)
    try:
        observation, _ = balanced.reset(seed=1000)
        cloud = observation["pointcloud"]
        cube = balanced.unwrapped.cube_position
        assert segmented.unwrapped.object_point_share == 1.0
        alone, _ = segmented.reset(seed=1000)
        assert cube_points(alone["pointcloud"], cube) == 255  # one point is left to the rest of the scene
        assert cube_points(cloud, cube) >= 100  # 128 reserved; a few may be repeats of the same hit
        # The other half still covers the cabinet, out to its back wall.
        assert cloud[:, 0].max() > balanced.unwrapped.cabinet.back_x
        spread, _ = uniform.reset(seed=1000)
        assert cube_points(spread["pointcloud"], cube) < 30
    finally:
        balanced.close()
        segmented.close()
        uniform.close()


def test_an_object_point_share_outside_zero_one_is_refused():
    with pytest.raises(ValueError, match=r"object_point_share must be in \[0, 1\]"):
        gym.make("gym_kadp/PutCubeInCabinet-v0", num_points=64, object_point_share=1.5)


def test_cabinet_is_a_fixture_not_a_manipulated_body(env):
    task = env.unwrapped
    assert task.manipulated_bodies == ("cube",)
    cabinet_body = task.model.body("cabinet").id
    assert task.model.body_dofnum[cabinet_body] == 0 and task.model.body_parentid[cabinet_body] == 0


def test_only_a_level_gripper_fits_at_the_back(env, planner):
    """The design claim: a wrist pointing down hits the top where a level one fits."""
    task = env.unwrapped
    env.reset(seed=0)
    cube = np.array(on_floor(env, 0.7))
    task.data.qpos[task.finger_qpos] = 0.04
    poses = {
        "down": (cube + [0.0, 0.0, SITE_ABOVE_GRASP], top_down_rotation(0.0), task.home),
        "level": (cube + [-SITE_ABOVE_GRASP, 0.0, 0.022], forward_rotation(0.0), INSERT_POSTURE),
    }
    contacts = {}
    for name, (site, rotation, posture) in poses.items():
        q = planner.solve_pose(site, rotation, posture, posture=posture)
        np.testing.assert_allclose(planner.gripper_position(q), site, atol=2e-3)
        task.data.qpos[task.arm_qpos] = q
        task.set_cube_pose([0.45, -0.3, CUBE_HALF_SIZE])  # out of the way; updates contacts
        contacts[name] = task.contact_counts()["robot_scene"]
    assert contacts["down"] > 0
    assert contacts["level"] == 0


@pytest.mark.parametrize("seed", [0, 37])
def test_expert_puts_the_cube_in_the_back_without_touching_the_cabinet(seed):
    environment = make_env()
    try:
        record = run_episode(environment, PutCubeInCabinetExpert(), seed)
        task = environment.unwrapped
        assert record.success
        assert task.cube_position[0] >= task.cabinet.back_half_x
        assert record.infos[-1]["arm_scene_contact_steps"] == 0
        assert len(record.actions) < task.max_episode_steps
    finally:
        environment.close()


def test_joined_moves_keep_their_path_and_duration_but_stop_only_at_the_ends():
    start, corner, end = np.zeros(7), np.full(7, 0.5), np.r_[np.full(3, 0.5), np.full(4, 1.0)]
    first, second = minimum_jerk(start, corner, 20), minimum_jerk(corner, end, 10)
    speeds = lambda path: np.linalg.norm(np.diff(np.vstack([start, path]), axis=0), axis=1)  # noqa: E731
    separate = speeds(np.vstack([first, second]))
    assert separate[19:21].max() < 0.1 * separate.max()  # separately: nearly still at the corner
    joined = retime_without_stops(start, [first, second])
    assert speeds(joined)[19:21].min() > 0.3 * speeds(joined).max()  # joined: going strong there
    assert joined.shape == (30, 7)
    np.testing.assert_allclose(joined[-1], end, atol=1e-12)
    # on the same polyline: every point lies on one of the two straight legs
    on_first = np.abs(joined - joined[:, :1]).max(axis=1) < 1e-12
    on_second = np.all(np.isclose(joined[:, :3], 0.5), axis=1)
    assert np.all(on_first | on_second)
    assert speeds(joined)[2:-2].min() > 0.05 * speeds(joined).max()  # it slows down only at the ends


def still_runs(joint_targets: np.ndarray) -> list[tuple[int, int]]:
    """(first step, length) of each run of steps at which the joint targets do not move."""
    still = np.abs(np.diff(joint_targets, axis=0)).max(axis=1) < 1e-4
    edges = np.flatnonzero(np.diff(np.r_[0, still.astype(int), 0])).reshape(-1, 2)
    return [(int(start), int(end - start)) for start, end in edges]


def slowest_mid_motion(joint_targets: np.ndarray, ramp_steps: int = 6) -> float:
    """Slowest step of a motion, away from its first and last ``ramp_steps``, over its fastest:
    a motion made of moves that each start and end at rest nearly stops where two meet."""
    speeds = np.linalg.norm(np.diff(joint_targets, axis=0), axis=1)
    return float(speeds[ramp_steps:-ramp_steps].min() / speeds.max())


def test_expert_stands_still_only_where_the_gripper_acts():
    """Still only to close the fingers on the cube and to let it go: never on the way to the
    cube, never between the lift, the swing, the descent and the insertion. A policy stalled
    wherever the arm stood still with nothing else in view changing."""
    environment = make_env()
    try:
        record = run_episode(environment, PutCubeInCabinetExpert(), 3, finish_plan=True)
        actions = np.asarray(record.actions)
        closed = np.flatnonzero(actions[:, 7] > 0.5)
        approach = still_runs(actions[: closed[0] + 1, :7])
        assert len(approach) == 1, f"stops on the way to the cube: {approach}"
        (start, length), = approach
        assert start + length == closed[0] and length <= 2  # only arrived, right before closing
        carrying = still_runs(actions[closed[0] : closed[-1] + 1, :7])
        assert len(carrying) == 2, f"stops while carrying: {carrying}"  # closing, before the release
        assert carrying[0][0] == 0 and carrying[0][1] < 4  # the lift starts once the fingers closed
        # Nor do the moves crawl where they meet: over the cube, at the lift's end.
        assert slowest_mid_motion(actions[: start + 1, :7]) > 0.25
        lift_to_release = actions[closed[0] + carrying[0][1] : closed[0] + carrying[1][0] + 1, :7]
        assert slowest_mid_motion(lift_to_release) > 0.25
        assert record.success
    finally:
        environment.close()


def test_success_needs_the_cube_resting_in_the_back_half(env):
    task = env.unwrapped
    cabinet = task.cabinet
    env.reset(seed=0)
    task.set_cube_pose(on_floor(env, (cabinet.back_half_x + cabinet.back_x) / 2))
    assert task._is_success(), "positive control: a cube resting at the back is a success"

    near_misses = {
        "dropped in front of the cabinet": [cabinet.front_x - 0.05, 0.0, CUBE_HALF_SIZE],
        "in the front half": on_floor(env, cabinet.front_x + 0.04),
        "just short of the back half": on_floor(env, cabinet.back_half_x - 0.005),
        "beside the cabinet": [0.7, cabinet.side_y[1] + 0.1, CUBE_HALF_SIZE],
        "on top of the cabinet": [0.7, 0.0, cabinet.top_z + cabinet.wall + CUBE_HALF_SIZE],
        "hovering above the floor": [0.7, 0.0, cabinet.floor_z + CUBE_HALF_SIZE + 0.03],
    }
    for name, position in near_misses.items():
        task.set_cube_pose(position)
        assert not task._is_success(), name


def test_a_cube_still_moving_is_not_resting(env):
    task = env.unwrapped
    env.reset(seed=0)
    task.set_cube_pose(on_floor(env, 0.7))
    task.data.qvel[task._cube_qvel] = 0.3
    assert not task._is_success()


def test_a_cube_held_by_the_fingers_is_not_released(env, planner):
    task = env.unwrapped
    env.reset(seed=0)
    cube = np.array(on_floor(env, 0.7))
    site = cube - [SITE_ABOVE_GRASP, 0.0, 0.0]
    q = planner.solve_pose(site, forward_rotation(0.0), INSERT_POSTURE, posture=INSERT_POSTURE)
    task.data.qpos[task.arm_qpos] = q
    task.data.qpos[task.finger_qpos] = CUBE_HALF_SIZE - 0.001  # pressed onto the cube's faces
    task.set_cube_pose(cube)
    assert task.cube_in_back_half()
    assert task.cube_touches_fingers()
    assert not task._is_success()

    task.data.qpos[task.finger_qpos] = 0.04  # the same pose with the gripper open
    task.set_cube_pose(cube)
    assert not task.cube_touches_fingers()
    assert task._is_success()


def test_nan_action_raises(env):
    env.reset(seed=0)
    action = np.append(env.unwrapped.home, 0.0).astype(np.float32)
    action[2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        env.step(action)


def test_a_scene_with_few_hits_beside_the_object_still_gives_a_full_cloud():
    """Farthest point sampling of a handful of points (fewer than fpsample's default tree needs)."""
    from gym_kadp.pointcloud import downsample

    rng = np.random.default_rng(0)
    for hits in (2, 5, 17, 31):
        points = rng.uniform(-1, 1, size=(hits, 3))
        cloud = downsample(points, 1)
        assert cloud.shape == (1, 3)
        picked = downsample(points, hits - 1)
        assert len({tuple(p) for p in picked}) == hits - 1  # distinct points, no repeats
