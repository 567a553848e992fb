"""A dataset in the layout lerobot-record writes for an so101_follower with a front and a wrist camera
(motor names, degrees, AV1 video) trains KADP from its cameras with lerobot-train and evaluates with
lerobot-eval, given only the flags a user would pass anyway."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.cli import run, script

WIDTH, HEIGHT = 64, 48
CAMERA_KEYS = ("observation.images.front", "observation.images.wrist")


def test_the_robot_type_lerobot_records_for_an_so101_trains_the_so101():
    """LeRobot's SO follower names itself for both the SO-100 and the SO-101 (``so_follower`` in 0.6);
    an unnamed policy takes the SO-101 for it, a named arm is kept, an unknown type changes nothing."""
    from lerobot.robots.so_follower import SO101Follower

    from lerobot_kadp.errors import SettingError
    from lerobot_kadp.kinematics.registry import get_description
    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    recorded_type = SO101Follower.name  # what lerobot-record writes as robot_type
    config = KADPConfig()
    assert config.robot == "panda"
    assert config.adopt_dataset_robot(recorded_type) == "so101"
    # Everything the arm decides follows it: its node set, its gripper scale, its workspace box.
    so101 = get_description("so101")
    assert (config.robot, config.nodes, config.gripper_max_opening) == ("so101", so101.node_set_default, 1.0)
    assert config.workspace_low == tuple(so101.workspace_low)
    # ... and the dataset's joint names are then checked against the SO-101's convention.
    names = list(so101.convention.state_names)
    config.set_dataset_feature_metadata({"observation.state": {"names": names}, "action": {"names": names}})
    with pytest.raises(SettingError, match="expects"):
        config.set_dataset_feature_metadata({"observation.state": {"names": names[::-1]}})

    named = KADPConfig(robot="panda")
    assert named.adopt_dataset_robot(recorded_type) is None and named.robot == "panda"
    assert KADPConfig().adopt_dataset_robot("koch_follower") is None


@pytest.mark.e2e
def test_lerobot_record_so101_camera_dataset_trains_and_evaluates_with_ordinary_flags(tmp_path):
    pytest.importorskip("scservo_sdk", reason="LeRobot builds its SO follower only with the Feetech SDK: "
                        "pip install 'lerobot[feetech]'")
    import torch
    from helpers.lerobot_record_layout import record_so101_two_camera_dataset
    from lerobot.configs.dataset import DatasetRecordConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.processor import PolicyProcessorPipeline, TransitionKey
    from lerobot.robots.so_follower import SO101Follower

    import lerobot_policy_kadp  # noqa: F401  (registers KADP's processor steps, as LeRobot's CLIs do)
    from lerobot_kadp.kinematics import load_robot
    from lerobot_kadp.policy.configuration_kadp import KADPConfig
    from lerobot_kadp.policy.joint_convention_processor import (
        KADPJointConventionProcessorStep,
    )

    recorded = record_so101_two_camera_dataset(tmp_path / "data", "local/so101_record", width=WIDTH, height=HEIGHT)
    info = json.loads((recorded.root / "meta" / "info.json").read_text())
    assert info["robot_type"] == SO101Follower.name and info["fps"] == DatasetRecordConfig().fps
    for key in CAMERA_KEYS:
        assert info["features"][key]["dtype"] == "video" and info["features"][key]["shape"] == [HEIGHT, WIDTH, 3]
    assert "observation.pointcloud" not in info["features"]
    frames = LeRobotDataset(recorded.repo_id, root=recorded.root)
    states = np.stack([frames[i]["observation.state"].numpy() for i in range(len(frames))])
    assert len(frames) == recorded.episodes * recorded.frames_per_episode
    # Degrees (more than one radian's worth on a joint) and a 0-100 gripper, as a real recording has.
    assert np.abs(states[:, :5]).max() > 57.3 and states[0, 5] == pytest.approx(100.0, abs=1.0)

    out = tmp_path / "train"
    done = run(
        # No --policy.robot, no --policy.observation: the arm and the cameras come from the dataset.
        script("lerobot-train"), "--policy.type=kadp", f"--dataset.repo_id={recorded.repo_id}",
        f"--dataset.root={recorded.root}", "--steps=2", "--batch_size=2", "--log_freq=1", "--num_workers=0",
        f"--output_dir={out}", "--policy.push_to_hub=false", timeout=900,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    log = done.stdout + done.stderr
    losses = [float(part.split(":")[1]) for part in log.split() if part.startswith("loss:")]
    assert len(losses) == 2 and all(np.isfinite(losses)), losses
    assert "KADP: robot 'so101'" in log
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    saved = json.loads((checkpoint / "config.json").read_text())
    assert saved["robot"] == "so101" and saved["trained_robot_type"] == SO101Follower.name
    assert sorted(saved["input_features"]) == sorted(("observation.state", *CAMERA_KEYS))
    assert all(saved["input_features"][key]["shape"] == [3, HEIGHT, WIDTH] for key in CAMERA_KEYS)
    policy_config = KADPConfig.from_pretrained(checkpoint)
    assert policy_config.camera_keys == CAMERA_KEYS and not policy_config.uses_pointcloud

    # The saved preprocessor reads the dataset's degrees as radians and its 0-100 gripper as an opening.
    preprocessor = PolicyProcessorPipeline.from_pretrained(checkpoint, config_filename="policy_preprocessor.json")
    [convention] = [step for step in preprocessor.steps if isinstance(step, KADPJointConventionProcessorStep)]
    internal = convention({TransitionKey.OBSERVATION: {"observation.state": torch.from_numpy(states)}})
    internal = internal[TransitionKey.OBSERVATION]["observation.state"].numpy()
    np.testing.assert_allclose(internal[:, :5], np.deg2rad(states[:, :5]), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(internal[:, 5], states[:, 5] / 100.0, atol=1e-6)
    so101 = load_robot("so101")
    assert np.all(internal[:, :5] >= so101.lower - 1e-4) and np.all(internal[:, :5] <= so101.upper + 1e-4)

    # The env's SO-101 has the same two cameras: evaluating asks only for them and their frame size.
    eval_out, episode_log = tmp_path / "eval", tmp_path / "episodes.jsonl"
    done = run(
        script("lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=kadp", "--env.task=SO101PickCube-v0",
        "--env.obs_type=pixels", "--env.pixel_cameras=[front,wrist]", f"--env.image_width={WIDTH}",
        f"--env.image_height={HEIGHT}", "--env.episode_length=5", f"--env.episode_log={episode_log}",
        "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={eval_out}", timeout=900,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    result = json.loads((eval_out / "eval_info.json").read_text())
    assert result["overall"]["n_episodes"] == 1 and 0.0 <= result["overall"]["pc_success"] <= 100.0
    assert [json.loads(line)["steps"] for line in episode_log.read_text().splitlines()] == [5]
    metrics = json.loads((done.stdout + done.stderr).split("chunk metrics: ")[1].splitlines()[0])
    assert metrics["chunks"] >= 1 and np.isfinite(metrics["command_ik_error_mm_mean"])
