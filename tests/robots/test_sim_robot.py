"""kadp_sim, gym_kadp's Panda as a LeRobot robot, and a policy deployed on it with lerobot-rollout.

The unit tests drive the robot directly; the last test runs LeRobot's real rollout CLI
on a small KADP checkpoint whose preprocessor builds the point cloud from the robot's
depth images, as it would on a real arm.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported, as gym_kadp does

import gymnasium as gym  # noqa: E402
from lerobot.processor import PolicyProcessorPipeline  # noqa: E402
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

import gym_kadp  # noqa: E402,F401  (registers the tasks)
from lerobot_kadp.errors import SettingError  # noqa: E402
from gym_kadp.scene import DEFAULT_POINTCLOUD_CAMERAS, DEFAULT_POINTCLOUD_RESOLUTION  # noqa: E402
from lerobot_kadp.robots.kadp_sim.config_kadp_sim import (  # noqa: E402
    DEFAULT_CAMERA_NAMES,
    DEFAULT_CAMERA_SIZE,
    JOINT_KEYS,
    KADPSimCameraConfig,
    KADPSimRobotConfig,
)
from lerobot_kadp.policy.configuration_kadp import POINTCLOUD_KEY  # noqa: E402
from lerobot_kadp.policy.depth_pointcloud import DepthToPointCloudProcessorStep  # noqa: E402
from lerobot_kadp.cli.add_depth_step import main  # noqa: E402
from lerobot_kadp.robots.kadp_sim.kadp_sim import IMAGE_PREFIX, KADPSimRobot, depth_step  # noqa: E402
from lerobot_kadp.robots.kadp_sim.kadp_sim import add_sim_depth_step as add_depth_step  # noqa: E402
from helpers.cli import run  # noqa: E402

TOLERANCE = 0.003  # metres: 1 mm depth quantisation plus the ray caster's own rounding


@pytest.fixture
def make_robot(calibration_dir):
    """Connected robots, disconnected after the test."""
    robots = []

    def make(**settings) -> KADPSimRobot:
        robot = KADPSimRobot(KADPSimRobotConfig(calibration_dir=calibration_dir, **settings))
        robot.connect()
        robots.append(robot)
        return robot

    yield make
    for robot in robots:
        if robot.is_connected:
            robot.disconnect()


def small_camera(**settings) -> dict[str, KADPSimCameraConfig]:
    return {"front": KADPSimCameraConfig(width=40, height=30, **settings)}


def images(observation: dict) -> dict:
    """A robot observation's images under the keys LeRobot gives them for a policy."""
    return {IMAGE_PREFIX + key: value for key, value in observation.items() if isinstance(value, np.ndarray)}


def nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return cKDTree(b).query(a)[0]


def ray_cast(task: str, seed: int, num_points: int) -> tuple[np.ndarray, np.ndarray]:
    """gym_kadp's own (training) cloud of an episode's first frame and all its ray hits."""
    env = gym.make(f"gym_kadp/{task}", num_points=num_points, disable_env_checker=True)
    try:
        observation, _ = env.reset(seed=seed)
        hits, _ = env.unwrapped.pointcloud_sensor.hits(env.unwrapped.data)
    finally:
        env.close()
    return observation["pointcloud"], hits


# ---------------------------------------------------------------------------- the robot
def test_default_cameras_are_the_views_gym_kadp_casts_its_clouds_from():
    assert DEFAULT_CAMERA_NAMES == DEFAULT_POINTCLOUD_CAMERAS
    assert DEFAULT_CAMERA_SIZE == DEFAULT_POINTCLOUD_RESOLUTION


def test_features_name_joints_gripper_and_each_cameras_images(calibration_dir):
    cameras = {"front": KADPSimCameraConfig(width=64, height=48, rgb=True, mask=True), "up": KADPSimCameraConfig(scene_camera="top")}
    robot = KADPSimRobot(KADPSimRobotConfig(calibration_dir=calibration_dir, cameras=cameras))
    assert robot.observation_features == {
        **{key: float for key in JOINT_KEYS}, "gripper.pos": float,
        "front_depth": (48, 64, 1), "front": (48, 64, 3), "front_mask": (48, 64, 1), "up_depth": (96, 96, 1),
    }
    assert list(robot.action_features) == [*JOINT_KEYS, "gripper_close.pos"]
    assert robot.is_calibrated and not robot.is_connected and robot.name == "kadp_sim"


def test_observation_values_match_the_features(make_robot):
    robot = make_robot(cameras={"front": KADPSimCameraConfig(width=128, height=96, rgb=True, mask=True)},
                       depth_sees_robot=True)
    observation = robot.get_observation()
    assert list(observation) == list(robot.observation_features)
    scene = robot.env.unwrapped
    np.testing.assert_allclose([observation[key] for key in JOINT_KEYS], scene.home)
    assert observation["gripper.pos"] == pytest.approx(0.08)
    depth, rgb, mask = observation["front_depth"], observation["front"], observation["front_mask"]
    assert depth.shape == (96, 128, 1) and depth.dtype == np.uint16
    assert rgb.shape == (96, 128, 3) and rgb.dtype == np.uint8
    assert mask.shape == (96, 128, 1) and mask.dtype == np.uint8 and set(np.unique(mask)) == {0, 255}
    # Millimetres: the front camera is 0.7-6 m from the table, the arm and the floor; above
    # the floor's far edge it measures nothing (0), as a depth camera out of range.
    measured = depth[depth > 0]
    assert measured.size > 0.5 * depth.size and 700 < measured.min() and measured.max() < 6000
    assert (depth[:10] == 0).mean() > 0.5
    assert POINTCLOUD_KEY not in observation and "pointcloud" not in observation  # the cloud is the policy's to build


def test_depth_step_rebuilds_the_cloud_gym_kadp_trains_on(make_robot):
    """Default cameras, robot hidden from depth, table cropped: the ray caster's cloud again."""
    robot = make_robot(task="PickCube-v0", seed=3)
    step = depth_step(robot.config, num_points=128)
    assert [c.to_dict() for c in step.cameras] == [c.to_dict() for c in robot.depth_cameras()]
    cloud = step.observation(images(robot.get_observation()))[POINTCLOUD_KEY].numpy()
    training, hits = ray_cast("PickCube-v0", 3, 128)
    assert cloud.shape == (128, 3) and cloud.dtype == np.float32
    assert nearest(cloud, hits).max() < TOLERANCE  # every point on the surface the rays see
    both_ways = np.concatenate([nearest(cloud, training), nearest(training, cloud)])
    print(f"\ndepth cloud vs gym_kadp's: mean {both_ways.mean() * 1e3:.2f} mm, max {both_ways.max() * 1e3:.2f} mm")
    assert both_ways.mean() < 0.001 and both_ways.max() < TOLERANCE


def test_the_arm_pollutes_a_cropped_cloud_and_a_mask_removes_it(make_robot):
    """Depth that sees the robot, as a real camera: the crop box keeps the arm; the mask does not."""
    robot = make_robot(task="PickCube-v0", seed=3, depth_sees_robot=True, cameras={"front": KADPSimCameraConfig(mask=True)})
    masked = depth_step(robot.config, num_points=64)
    cropped = replace(masked, cameras=[replace(c, mask_key=None) for c in masked.cameras])
    observation = images(robot.get_observation())
    _, hits = ray_cast("PickCube-v0", 3, 64)  # the cube only
    off_cube = nearest(cropped.observation(dict(observation))[POINTCLOUD_KEY].numpy(), hits)
    on_cube = nearest(masked.observation(dict(observation))[POINTCLOUD_KEY].numpy(), hits)
    print(f"\nfront camera, arm in view: crop only {np.mean(off_cube > 0.01):.0%} of points off the cube, "
          f"with the mask {np.mean(on_cube > 0.01):.0%}")
    assert np.mean(off_cube > 0.05) > 0.5
    assert on_cube.max() < TOLERANCE


def test_a_mask_of_the_manipulated_objects_gives_put_cube_in_cabinets_cube_only_cloud(make_robot):
    """PutCubeInCabinet-v0 trains on the cube alone (object_point_share=1): masks of the
    manipulated bodies rebuild that cloud from depth; masks of every task geom keep the cabinet."""
    cameras = {name: KADPSimCameraConfig(mask=True) for name in ("front", "left", "top")}
    cube_only = make_robot(task="PutCubeInCabinet-v0", seed=2, cameras=cameras, mask_objects="manipulated")
    training, _ = ray_cast("PutCubeInCabinet-v0", 2, 256)  # 255 of its 256 points on the cube
    cube = cube_only.env.unwrapped.cube_position
    cloud = depth_step(cube_only.config, num_points=64).observation(images(cube_only.get_observation()))
    cloud = cloud[POINTCLOUD_KEY].numpy()
    assert np.abs(cloud - cube).max() < 0.03  # inside the 4 cm cube's box, with a margin
    assert nearest(cloud, training).max() < 0.005
    cube_only.disconnect()
    everything = make_robot(task="PutCubeInCabinet-v0", seed=2, cameras=cameras)
    cloud = depth_step(everything.config, num_points=64).observation(images(everything.get_observation()))
    assert np.mean(np.abs(cloud[POINTCLOUD_KEY].numpy() - cube).max(axis=-1) > 0.05) > 0.5


def test_send_action_steps_the_sim_through_the_safe_controller(make_robot):
    robot = make_robot(cameras=small_camera())
    scene = robot.env.unwrapped
    home = scene.home.copy()
    target = {key: float(q) for key, q in zip(JOINT_KEYS, home)}
    target["joint1.pos"] += 1.0  # farther than one control period allows
    target["joint4.pos"] = 5.0  # beyond joint 4's upper limit
    target["gripper_close.pos"] = 1.0
    sent = robot.send_action(target)
    max_step = scene.controller.max_step
    assert sent["joint1.pos"] == pytest.approx(home[0] + max_step[0])
    assert sent["joint4.pos"] == pytest.approx(min(home[3] + max_step[3], scene.joint_upper[3]))
    assert sent["gripper_close.pos"] == 1.0
    for _ in range(5):
        sent = robot.send_action(target)
    assert sent["joint1.pos"] == pytest.approx(home[0] + 1.0)  # reached, one step at a time
    observation = robot.get_observation()
    assert observation["joint1.pos"] > home[0] + 2 * max_step[0]  # the arm follows its targets
    assert observation["joint4.pos"] <= scene.joint_upper[3] + 1e-6
    assert observation["gripper.pos"] < 0.06  # closing
    # LeRobot's return to the initial position sends the observed .pos values back.
    back = {key: observation[key] for key in (*JOINT_KEYS, "gripper.pos")}
    assert robot.send_action(back)["gripper_close.pos"] == 1.0  # the gripper keeps its last command


def test_episodes_follow_each_other_with_counted_seeds(make_robot, tmp_path):
    log = tmp_path / "episodes.jsonl"
    robot = make_robot(cameras=small_camera(), seed=7, episode_steps=3, episode_log=log)
    cube_starts = [robot.env.unwrapped.cube_position]
    target = {key: float(q) + 0.3 for key, q in zip(JOINT_KEYS, robot.env.unwrapped.home)}
    for _ in range(6):
        robot.send_action(target)
        cube_starts.append(robot.env.unwrapped.cube_position)
    assert robot.results == [{"seed": 7, "steps": 3, "success": False}, {"seed": 8, "steps": 3, "success": False}]
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert [(line["seed"], line["steps"], line["success"]) for line in lines] == [(7, 3, False), (8, 3, False)]
    # A new episode starts from home with its own seed's cube.
    np.testing.assert_allclose([robot.get_observation()[key] for key in JOINT_KEYS], robot.env.unwrapped.home)
    assert not np.allclose(cube_starts[0], cube_starts[3]) and not np.allclose(cube_starts[3], cube_starts[6])


def test_after_num_episodes_it_stops_moving_and_asks_the_program_to_stop(make_robot):
    robot = make_robot(cameras=small_camera(), episode_steps=2, num_episodes=1)
    target = {key: float(q) + 0.3 for key, q in zip(JOINT_KEYS, robot.env.unwrapped.home)}
    asked = []
    previous = signal.signal(signal.SIGINT, lambda *_: asked.append(True))
    try:
        robot.send_action(target)
        assert not asked
        last = robot.send_action(target)
        assert asked == [True] and robot.finished
    finally:
        signal.signal(signal.SIGINT, previous)
    joints = robot.env.unwrapped.joint_positions
    assert robot.send_action(target) == last  # nothing moves any more
    np.testing.assert_array_equal(robot.env.unwrapped.joint_positions, joints)


def test_bad_settings_and_misuse_say_what_was_expected(calibration_dir):
    with pytest.raises(SettingError, match=r"Unknown kadp_sim task 'Juggle-v0'; known gym_kadp tasks: \[.*'PickCube-v0'"):
        KADPSimRobotConfig(task="Juggle-v0")
    with pytest.raises(SettingError, match=r"Panda tasks on gym_kadp's own scene; 'KitchenMicrowave-v0' is not one"):
        KADPSimRobotConfig(task="KitchenMicrowave-v0")
    with pytest.raises(SettingError, match=r"'SO101PickCube-v0' is not one"):
        KADPSimRobotConfig(task="SO101PickCube-v0")  # gym_kadp's scene, another arm
    with pytest.raises(SettingError, match=r"unknown scene camera 'wrist'; the scene has \['front'"):
        KADPSimRobotConfig(cameras={"wrist": KADPSimCameraConfig()})
    with pytest.raises(SettingError, match="placement is a PickCube-v0 option"):
        KADPSimRobotConfig(task="OpenDoor-v0", placement="demo5")
    with pytest.raises(SettingError, match=r"mask_objects must be one of \['task', 'manipulated'\], got 'cube'"):
        KADPSimRobotConfig(mask_objects="cube")
    robot = KADPSimRobot(KADPSimRobotConfig(calibration_dir=calibration_dir, cameras=small_camera()))
    with pytest.raises(DeviceNotConnectedError, match="connect"):
        robot.get_observation()
    with pytest.raises(DeviceNotConnectedError, match="connect"):
        robot.send_action({key: 0.0 for key in robot.action_features})
    robot.connect()
    try:
        with pytest.raises(DeviceAlreadyConnectedError):
            robot.connect()
        with pytest.raises(ValueError, match=r"missing keys \['joint7.pos'\]"):
            robot.send_action({key: 0.0 for key in JOINT_KEYS[:6]})
        with pytest.raises(ValueError, match=r"unknown keys \['elbow.pos'\]"):
            robot.send_action({**{key: 0.0 for key in JOINT_KEYS}, "elbow.pos": 0.0})
        with pytest.raises(ValueError, match=r"must be finite; \['joint2.pos'\]"):
            robot.send_action({**{key: 0.0 for key in JOINT_KEYS}, "joint2.pos": math.nan})
    finally:
        robot.disconnect()
    assert not robot.is_connected


# ---------------------------------------------------------------------------- deployment
from helpers.checkpoints import TINY_CHECKPOINT_POINTS as NUM_POINTS  # noqa: E402


@pytest.fixture
def checkpoint(tiny_checkpoint) -> Path:
    return tiny_checkpoint


def test_add_depth_step_writes_a_deployable_copy(checkpoint, tmp_path, calibration_dir, capsys):
    before = {path.name: path.read_bytes() for path in checkpoint.iterdir()}
    output = tmp_path / "deploy"
    assert main([f"--policy_path={checkpoint}", f"--output_dir={output}", "--robot.task=PickCube-v0",
                 "--robot.cameras={front: {width: 48, height: 32, mask: true}}"]) == 0
    assert {path.name: path.read_bytes() for path in checkpoint.iterdir()} == before  # the original is untouched
    pipeline = PolicyProcessorPipeline.from_pretrained(output, config_filename="policy_preprocessor.json")
    step = pipeline.steps[0]
    assert isinstance(step, DepthToPointCloudProcessorStep) and step.num_points == NUM_POINTS
    [camera] = step.cameras
    assert (camera.key, camera.mask_key, camera.width, camera.height) == (
        "observation.images.front_depth", "observation.images.front_mask", 48, 32)
    assert [type(s) for s in pipeline.steps[1:]] == [
        type(s) for s in PolicyProcessorPipeline.from_pretrained(checkpoint, config_filename="policy_preprocessor.json").steps
    ]
    assert (output / "model.safetensors").read_bytes() == before["model.safetensors"]
    # Again into the same folder: refused, unless asked; from the copy: the step is replaced, not doubled.
    assert main([f"--policy_path={checkpoint}", f"--output_dir={output}"]) == 2
    assert "already exists" in capsys.readouterr().err
    again = add_depth_step(output, tmp_path / "again", KADPSimRobotConfig(calibration_dir=calibration_dir))
    steps = PolicyProcessorPipeline.from_pretrained(again, config_filename="policy_preprocessor.json").steps
    assert sum(isinstance(s, DepthToPointCloudProcessorStep) for s in steps) == 1 and len(steps[0].cameras) == 5
    assert main([f"--policy_path={tmp_path}", f"--output_dir={tmp_path / 'never'}"]) == 2
    assert "expected config.json and policy_preprocessor.json" in capsys.readouterr().err


def test_masked_depth_through_lerobots_inference_preparation(checkpoint, tmp_path, make_robot):
    """What lerobot-rollout does to a frame (uint8 masks scaled to [0, 1], channels first, a
    batch axis), then the saved preprocessor: the arm is in view, the cloud is the cube's."""
    from lerobot.policies.utils import prepare_observation_for_inference
    from lerobot.utils.feature_utils import build_dataset_frame, hw_to_dataset_features

    cameras = {name: KADPSimCameraConfig(mask=True) for name in ("front", "left")}
    robot = make_robot(task="PickCube-v0", seed=3, depth_sees_robot=True, cameras=cameras)
    deploy = add_depth_step(checkpoint, tmp_path / "deploy", robot.config)
    preprocessor = PolicyProcessorPipeline.from_pretrained(deploy, config_filename="policy_preprocessor.json")
    features = hw_to_dataset_features(robot.observation_features, "observation")
    frame = build_dataset_frame(features, robot.get_observation(), prefix="observation")
    batch = preprocessor(prepare_observation_for_inference(frame, torch.device("cpu"), "", "kadp_sim"))
    cloud = batch[POINTCLOUD_KEY]
    assert cloud.shape == (1, NUM_POINTS, 3) and not any(key.startswith(IMAGE_PREFIX) for key in batch)
    _, hits = ray_cast("PickCube-v0", 3, NUM_POINTS)
    assert nearest(cloud[0].numpy().astype(np.float64), hits).max() < TOLERANCE


ROLLOUT = r"""
import json, sys
from lerobot.robots import RobotConfig
from lerobot.rollout.robot_wrapper import ThreadSafeRobot
from lerobot.scripts import lerobot_rollout
from lerobot_kadp.policy.depth_pointcloud import DepthToPointCloudProcessorStep

# Watch, without changing anything: every cloud the depth step builds, every command sent.
record = {"registered_before_cli": "kadp_sim" in RobotConfig.get_known_choices(), "clouds": [], "commands": []}
build, send = DepthToPointCloudProcessorStep.observation, ThreadSafeRobot.send_action

def observation(self, batch):
    given = sorted(batch)
    out = build(self, batch)
    record["clouds"].append({"given": given, "cloud": out["observation.pointcloud"].tolist()})
    return out

def send_action(self, action):
    record["commands"].append({key: float(value) for key, value in action.items()})
    return send(self, action)

DepthToPointCloudProcessorStep.observation, ThreadSafeRobot.send_action = observation, send_action
sys.argv = ["lerobot-rollout", *sys.argv[2:]]  # python -c DRIVER -- ARGS...
try:
    lerobot_rollout.main()
finally:
    with open(RECORD, "w") as stream:
        json.dump(record, stream)
"""


@pytest.mark.e2e
def test_lerobot_rollout_runs_a_kadp_checkpoint_on_kadp_sim(checkpoint, tmp_path):
    """The real lerobot-rollout entry point (plugin discovery included): 2 episodes of 8 steps."""
    deploy = add_depth_step(checkpoint, tmp_path / "deploy", KADPSimRobotConfig(task="PickCube-v0"))
    record_file, log = tmp_path / "record.json", tmp_path / "episodes.jsonl"
    driver = ROLLOUT.replace("RECORD", repr(str(record_file)))
    done = run(
        sys.executable, "-c", driver, "--",
        "--strategy.type=base", "--robot.type=kadp_sim", "--robot.task=PickCube-v0", "--robot.seed=3",
        "--robot.episode_steps=8", "--robot.num_episodes=2", f"--robot.episode_log={log}",
        f"--robot.calibration_dir={tmp_path / 'calibration'}", f"--policy.path={deploy}",
        "--fps=10", "--duration=120", "--device=cpu", "--return_to_initial_position=false", timeout=300,
    )
    output = done.stdout + done.stderr
    assert done.returncode == 0, output[-5000:]
    assert "all 2 episodes done" in output and "Rollout finished" in output
    record = json.loads(record_file.read_text())
    assert not record["registered_before_cli"]  # lerobot-rollout found kadp_sim through the plugin

    # 16 policy commands, then the robot asked the rollout to stop: finite, inside the joint limits.
    env = gym.make("gym_kadp/PickCube-v0", disable_env_checker=True)
    lower, upper = env.unwrapped.joint_lower, env.unwrapped.joint_upper
    cubes = []
    for seed in (3, 4):
        env.reset(seed=seed)
        cubes.append(env.unwrapped.cube_position)
    env.close()
    commands = np.array([[command[key] for key in (*JOINT_KEYS, "gripper_close.pos")] for command in record["commands"]])
    assert commands.shape == (16, 8) and np.isfinite(commands).all()
    assert np.all(commands[:, :7] >= lower - 1e-6) and np.all(commands[:, :7] <= upper + 1e-6)
    assert set(commands[:, 7]) <= {0.0, 1.0}
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert [(line["seed"], line["steps"]) for line in lines] == [(3, 8), (4, 8)]

    # Each policy call got its cloud from the depth step, built from depth images alone,
    # and it shows the cube of the episode's own seed (the arm is hidden, the table cropped).
    assert len(record["clouds"]) == 16
    for tick, entry in enumerate(record["clouds"]):
        assert POINTCLOUD_KEY not in entry["given"]
        assert [key for key in entry["given"] if key.startswith(IMAGE_PREFIX)] == sorted(
            f"{IMAGE_PREFIX}{name}_depth" for name in DEFAULT_CAMERA_NAMES)
        cloud = np.asarray(entry["cloud"])
        assert cloud.shape == (1, NUM_POINTS, 3)
        distance = np.linalg.norm(cloud[0] - cubes[tick // 8], axis=1)
        assert distance.max() < 0.045, (tick, distance.max())  # the cube's half diagonal is 0.035
