"""The SO-101 task through the real CLIs: kadp-collect -> lerobot-train -> lerobot-eval, tiny settings."""

from __future__ import annotations

import pytest

import json

import numpy as np

from helpers.cli import run, script

POINTS = "64"
SO101_NAMES = ["shoulder_pan.pos", "shoulder_lift.pos", "elbow_flex.pos", "wrist_flex.pos", "wrist_roll.pos", "gripper.pos"]


@pytest.mark.e2e
def test_so101_pick_cube_records_trains_and_evaluates(tmp_path):
    data = tmp_path / "data"
    done = run(script("kadp-collect"), "--task", "SO101PickCube-v0", "--episodes", "1", "--num-points", POINTS,
               "--root", str(data), "--repo-id", "local/so101_demo", "--no-progress")
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["episodes_kept"] == 1 and summary["complete"]
    info = json.loads((data / "meta" / "info.json").read_text())
    assert info["robot_type"] == "so101_follower"
    for key in ("observation.state", "action"):
        assert info["features"][key]["names"] == SO101_NAMES and info["features"][key]["shape"] == [6]

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    frames = LeRobotDataset("local/so101_demo", root=data)
    states = np.stack([frames[i]["observation.state"].numpy() for i in range(len(frames))])
    actions = np.stack([frames[i]["action"].numpy() for i in range(len(frames))])
    # LeRobot's convention: degrees (a wrist beyond 57 degrees is more than 1 "radian"), gripper 0-100.
    assert np.abs(states[:, :5]).max() > 57.3 and states[0, 5] > 95.0
    assert set(np.unique(actions[:, 5])) == {0.0, 100.0}

    # kadp-train-ik-mlp mixes in the dataset's joints in radians, converted as the policy's preprocessor does.
    from lerobot_kadp.cli.train_ik_mlp import dataset_joints
    from lerobot_kadp.kinematics import load_robot

    so101 = load_robot("so101")
    joints = dataset_joints("local/so101_demo", data, so101.num_joints, convention=so101.description.convention)
    assert joints.shape == (len(frames), so101.num_joints)
    assert np.all(joints >= so101.lower - 1e-4) and np.all(joints <= so101.upper + 1e-4)  # radians, not degrees
    # the joint that moves most moves by as many radians as the recording's degrees say
    span_rad, span_deg = np.ptp(joints, axis=0), np.ptp(states[:, :5], axis=0)
    np.testing.assert_allclose(span_rad, np.deg2rad(span_deg), rtol=1e-3, atol=1e-4)

    out = tmp_path / "train"
    env_args = ["--env.type=kadp", "--env.task=SO101PickCube-v0", f"--env.num_points={POINTS}", "--env.episode_length=10"]
    done = run(
        # No --policy.robot: the policy takes the arm the dataset names (robot_type so101_follower).
        script("lerobot-train"), "--policy.type=kadp", "--dataset.repo_id=local/so101_demo",
        f"--dataset.root={data}", *env_args, "--policy.device=cpu", "--policy.push_to_hub=false", "--steps=2",
        "--batch_size=2", "--env_eval_freq=0", "--save_freq=2", "--log_freq=1", "--num_workers=0", f"--output_dir={out}",
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    losses = [float(part.split(":")[1]) for part in (done.stdout + done.stderr).split() if part.startswith("loss:")]
    assert len(losses) == 2 and all(np.isfinite(losses))
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["robot"] == "so101" and config["nodes"] == "node6" and config["gripper_max_opening"] == 1.0
    pre = json.loads((checkpoint / "policy_preprocessor.json").read_text())
    assert "kadp_joint_convention_processor" in [step.get("registry_name") for step in pre["steps"]]

    eval_out = tmp_path / "eval"
    episode_log = tmp_path / "episodes.jsonl"
    done = run(
        script("lerobot-eval"), f"--policy.path={checkpoint}", *env_args, f"--env.episode_log={episode_log}",
        "--eval.n_episodes=1", "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={eval_out}", timeout=900,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    result = json.loads((eval_out / "eval_info.json").read_text())
    assert result["overall"]["n_episodes"] == 1 and 0.0 <= result["overall"]["pc_success"] <= 100.0
    assert [json.loads(line)["steps"] for line in episode_log.read_text().splitlines()] == [10]

    # A Panda policy, named, on the SO-101's dataset is refused, naming the joints it expected.
    done = run(
        script("lerobot-train"), "--policy.type=kadp", "--policy.robot=panda", "--dataset.repo_id=local/so101_demo",
        f"--dataset.root={data}",
        *env_args, "--policy.device=cpu", "--policy.push_to_hub=false", "--steps=1", f"--output_dir={tmp_path / 'bad'}",
    )
    assert done.returncode != 0 and "'observation.state' must have shape (8,)" in done.stderr
