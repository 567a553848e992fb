"""kadp_expert, gym_kadp's scripted expert as a LeRobot teleoperator of kadp_sim.

The unit tests drive a robot and the teleoperator directly, as lerobot-record does; the
last test runs LeRobot's real lerobot-record CLI and reads back the dataset it wrote.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported, as gym_kadp does

import gymnasium as gym  # noqa: E402
from lerobot.teleoperators.utils import make_teleoperator_from_config  # noqa: E402
from lerobot.utils.errors import DeviceNotConnectedError  # noqa: E402

import gym_kadp  # noqa: E402,F401  (registers the tasks)
from gym_kadp.experts.registry import make_expert  # noqa: E402
from lerobot_kadp.teleoperators.kadp_expert.config_kadp_expert import KADPExpertTeleopConfig  # noqa: E402
from lerobot_kadp.robots.kadp_sim.config_kadp_sim import (  # noqa: E402
    GRIPPER_ACTION_KEY,
    JOINT_KEYS,
    KADPSimCameraConfig,
    KADPSimRobotConfig,
)
from lerobot_kadp.teleoperators.kadp_expert.kadp_expert import KADPExpertTeleop  # noqa: E402
from lerobot_kadp.robots.kadp_sim.kadp_sim import KADPSimRobot  # noqa: E402
from helpers.cli import run, script  # noqa: E402

TASK = "PickCube-v0"
CAMERA = {"front": KADPSimCameraConfig(width=40, height=30)}


@pytest.fixture
def devices(calibration_dir):
    """Makes connected kadp_sim robots and kadp_expert teleoperators; disconnects them after the test."""
    made = []

    def robot(**settings) -> KADPSimRobot:
        config = KADPSimRobotConfig(task=TASK, cameras=CAMERA, calibration_dir=calibration_dir, **settings)
        device = KADPSimRobot(config)
        device.connect()
        made.append(device)
        return device

    def teleop(**settings) -> KADPExpertTeleop:
        device = make_teleoperator_from_config(KADPExpertTeleopConfig(calibration_dir=calibration_dir, **settings))
        device.connect()
        made.append(device)
        return device

    yield robot, teleop
    for device in made:
        if device.is_connected:
            device.disconnect()


def panda_limits() -> tuple[np.ndarray, np.ndarray]:
    env = gym.make(f"gym_kadp/{TASK}", disable_env_checker=True)
    try:
        return env.unwrapped.joint_lower.copy(), env.unwrapped.joint_upper.copy()
    finally:
        env.close()


def first_planned_action(seed: int) -> np.ndarray:
    """The first action of a fresh expert on a fresh env reset to ``seed``."""
    env = gym.make(f"gym_kadp/{TASK}", disable_env_checker=True)
    try:
        env.reset(seed=seed)
        expert = make_expert(TASK)
        expert.reset(env)
        return expert.act({})
    finally:
        env.close()


def as_array(action: dict[str, float]) -> np.ndarray:
    return np.array([action[key] for key in (*JOINT_KEYS, GRIPPER_ACTION_KEY)])


def test_lerobot_builds_it_with_the_robots_action_features(devices):
    robot, teleop = devices
    expert = teleop()
    assert type(expert) is KADPExpertTeleop and expert.name == "kadp_expert"
    assert expert.action_features == robot().action_features
    assert expert.feedback_features == {} and expert.is_calibrated


def test_without_a_kadp_sim_robot_it_says_what_is_missing(devices, calibration_dir):
    _, teleop = devices
    unconnected = KADPExpertTeleop(KADPExpertTeleopConfig(calibration_dir=calibration_dir))
    with pytest.raises(DeviceNotConnectedError):
        unconnected.get_action()
    with pytest.raises(RuntimeError, match=r"kadp_expert cannot act: a kadp_sim robot must be connected in this"):
        teleop().get_action()


def test_it_follows_the_robot_named_by_id_and_refuses_to_guess(devices):
    robot, teleop = devices
    robot(id="left")
    right = robot(id="right", seed=5)
    with pytest.raises(RuntimeError, match=r"several kadp_sim robots are connected \(ids \['left', 'right'\]\)"):
        teleop().get_action()
    with pytest.raises(RuntimeError, match=r"a kadp_sim robot with id 'middle' must be connected.*\['left', 'right'\]"):
        teleop(robot_id="middle").get_action()
    np.testing.assert_allclose(as_array(teleop(robot_id="right").get_action()), first_planned_action(5), atol=1e-6)
    assert right.episode_step == 0  # the teleoperator reads the simulation, it does not step it


def test_the_expert_replans_each_episode_the_robot_starts(devices, tmp_path):
    """Two whole PickCube episodes, as lerobot-record runs them: both succeed, so the
    expert planned the second episode from its own initial state."""
    robot, teleop = devices
    log = tmp_path / "episodes.jsonl"
    arm, expert = robot(seed=3, episode_log=log), teleop()
    lower, upper = panda_limits()
    first_actions: dict[int, np.ndarray] = {}
    while arm.episode < 2:
        arm.get_observation()
        action = expert.get_action()
        command = as_array(action)
        if arm.episode_step == 0:
            first_actions[arm.episode] = command
        assert np.isfinite(command).all() and command[7] in (0.0, 1.0)
        assert np.all(command[:7] >= lower) and np.all(command[:7] <= upper)
        arm.send_action(action)
        assert arm.episode_step < 100  # PickCube's step limit: the expert succeeds long before it
    outcomes = [json.loads(line) for line in log.read_text().splitlines()]
    assert [(line["seed"], line["success"]) for line in outcomes] == [(3, True), (4, True)]
    for episode, seed in ((0, 3), (1, 4)):
        np.testing.assert_allclose(first_actions[episode], first_planned_action(seed), atol=1e-6)


@pytest.mark.e2e
def test_lerobot_record_records_expert_demonstrations_on_kadp_sim(tmp_path):
    """The real lerobot-record entry point (plugin discovery, no display, no terminal):
    2 episodes of 6 s at 10 Hz with one 64 x 48 depth camera."""
    root, log, calibration = tmp_path / "dataset", tmp_path / "episodes.jsonl", tmp_path / "calibration"
    episode_time_s, fps = 6, 10
    done = run(
        script("lerobot-record"),
        "--robot.type=kadp_sim", f"--robot.task={TASK}", "--robot.cameras={front: {width: 64, height: 48}}",
        f"--robot.episode_log={log}", f"--robot.calibration_dir={calibration}",
        "--teleop.type=kadp_expert", f"--teleop.calibration_dir={calibration}",
        "--dataset.repo_id=local/kadp_sim_demo", f"--dataset.root={root}", f"--dataset.fps={fps}",
        "--dataset.num_episodes=2", f"--dataset.episode_time_s={episode_time_s}", "--dataset.reset_time_s=0",
        "--dataset.single_task=pick the cube", "--dataset.push_to_hub=false", "--display_data=false",
        timeout=240, extra_env={"DISPLAY": "", "WAYLAND_DISPLAY": "", "HF_LEROBOT_HOME": str(tmp_path / "hf")},
    )
    output = done.stdout + done.stderr
    assert done.returncode == 0, output[-5000:]

    import pandas as pd
    from lerobot.datasets import LeRobotDataset

    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["robot_type"] == "kadp_sim" and info["fps"] == fps and info["total_episodes"] == 2
    features = info["features"]
    assert features["action"]["names"] == [*JOINT_KEYS, GRIPPER_ACTION_KEY]
    assert features["observation.state"]["names"] == [*JOINT_KEYS, "gripper.pos"]
    depth = features["observation.images.front_depth"]
    assert depth["shape"] == [48, 64, 1] and depth["info"]["is_depth_map"] and depth["info"]["depth_unit"] == "mm"
    assert [key for key in features if key.startswith("observation.images.")] == ["observation.images.front_depth"]

    frames = pd.read_parquet(root / "data" / "chunk-000" / "file-000.parquet")
    lengths = frames.groupby("episode_index").size().to_dict()
    assert sorted(lengths) == [0, 1] and sum(lengths.values()) == info["total_frames"] == len(frames)
    for length in lengths.values():  # wall-clock windows: about episode_time_s * fps, fewer on a busy machine
        assert episode_time_s * fps // 3 <= length <= episode_time_s * fps + 1, lengths

    # The expert's commands: finite, inside the Panda's joint limits, gripper open or closed.
    actions = np.stack(frames["action"].to_numpy())
    lower, upper = panda_limits()
    assert np.isfinite(actions).all() and set(np.unique(actions[:, 7])) <= {0.0, 1.0}
    assert np.all(actions[:, :7] >= lower) and np.all(actions[:, :7] <= upper)
    np.testing.assert_allclose(actions[0], first_planned_action(0), atol=1e-6)

    # The first frame is the robot at seed 0's start: its joints and its depth image.
    check = KADPSimRobot(KADPSimRobotConfig(task=TASK, cameras={"front": KADPSimCameraConfig(width=64, height=48)},
                                            calibration_dir=calibration))
    check.connect()
    try:
        start = check.get_observation()
    finally:
        check.disconnect()
    dataset = LeRobotDataset("local/kadp_sim_demo", root=root)
    first = dataset[0]
    np.testing.assert_allclose(first["observation.state"].numpy()[:7], [start[key] for key in JOINT_KEYS], atol=1e-5)
    recorded, rendered = first["observation.images.front_depth"].numpy()[0], start["front_depth"][..., 0].astype(float)
    measured = rendered > 0
    assert measured.mean() > 0.5
    assert np.all(np.abs(recorded[measured] - rendered[measured]) <= 2 + 0.005 * rendered[measured])  # 12-bit log video

    # The simulated task's own episodes: the expert solves the first long before the recording ends.
    outcomes = [json.loads(line) for line in log.read_text().splitlines()]
    assert outcomes and outcomes[0]["seed"] == 0 and outcomes[0]["success"], outcomes
