"""A checkpoint deployed on an env or robot that does not give what it was trained on: the point count,
the cameras, the arm, the cloud itself (depth images without the depth-to-cloud step) are refused
with both values named, another task is warned about once (lerobot_kadp.policy.deployment_checks)."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.processor import PolicyProcessorPipeline

import lerobot_policy_kadp  # noqa: F401  (registers kadp_sim, whose task lookup names --robot.task, as the CLIs do)
from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.policy.deployment_checks import DeploymentCheck, DeploymentMismatchError
from lerobot_kadp.policy.modeling_kadp import KADPPolicy
from lerobot_kadp.policy.processor_kadp import make_kadp_pre_post_processors

from helpers.checkpoints import TINY_CHECKPOINT_POINTS
from helpers.cli import run, script

PICK_TASK = "Pick up the red cube and lift it."  # gym_kadp's PickCube-v0, what kadp-collect records
BUTTON_TASK = "Press the red button with the elbow."  # PushButtonElbow-v0
RECORDING_POINTS = 128  # the pick_recording fixture's clouds
FRONT = "observation.images.front"
CHECK_LOGGER = "lerobot_kadp.policy.deployment_checks"


def _load(folder: Path) -> tuple[KADPPolicy, PolicyProcessorPipeline]:
    policy = KADPPolicy.from_pretrained(folder)
    policy.eval()
    return policy, PolicyProcessorPipeline.from_pretrained(folder, config_filename="policy_preprocessor.json")


def _state(policy: KADPPolicy, batch: int = 1) -> torch.Tensor:
    home = torch.as_tensor(policy.robot.home, dtype=torch.float32)
    return torch.cat([home, torch.tensor([0.08])]).expand(batch, -1).clone()


def _eval_observation(policy: KADPPolicy, points: int, task: str = "") -> dict:
    """One step as lerobot-eval hands it to the preprocessor: a batch axis, the env's task per env."""
    return {"observation.state": _state(policy), POINTCLOUD_KEY: torch.rand(1, points, 3) * 0.3 + 0.3, "task": [task]}


@pytest.fixture(scope="module")
def tiny(tiny_checkpoint) -> tuple[KADPPolicy, PolicyProcessorPipeline]:
    return _load(tiny_checkpoint)


@pytest.fixture(scope="module")
def pick_checkpoint(pick_recording, tmp_path_factory) -> Path:
    """A small untrained checkpoint made as lerobot-train makes one: LeRobot's make_policy from the
    PickCube recording's metadata (so it records the dataset's task and robot type), saved with both pipelines."""
    from lerobot.datasets import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    meta = LeRobotDatasetMetadata("local/test_pick", root=pick_recording)
    config = KADPConfig(device="cpu", down_dims=(32, 64), encoder_out_dim=32)
    torch.manual_seed(0)
    policy = make_policy(config, ds_meta=meta)
    folder = tmp_path_factory.mktemp("pick_checkpoint") / "pretrained_model"
    policy.save_pretrained(folder)
    for pipeline in make_kadp_pre_post_processors(policy.config):
        pipeline.save_pretrained(folder)
    return folder


# ---------------------------------------------------------------------------- what a checkpoint records
def test_training_from_a_dataset_records_its_task_and_robot_type(pick_checkpoint):
    saved = json.loads((pick_checkpoint / "config.json").read_text())
    assert saved["trained_tasks"] == [PICK_TASK] and saved["trained_robot_type"] == "panda"
    assert saved["input_features"][POINTCLOUD_KEY]["shape"] == [RECORDING_POINTS, 3]
    policy = KADPPolicy.from_pretrained(pick_checkpoint)
    check = policy.deployment_check
    assert (check.trained_tasks, check.trained_robot_type, check.cloud_points) == ((PICK_TASK,), "panda", RECORDING_POINTS)
    assert check.checkpoint == str(pick_checkpoint)


def test_the_command_rate_is_the_datasets_fps_unless_one_is_set(pick_checkpoint, pick_recording):
    from gym_kadp.arm_env import CONTROL_PERIOD
    from lerobot.datasets import LeRobotDatasetMetadata

    from lerobot_kadp.policy.configuration_kadp import DEFAULT_CONTROL_FPS

    meta = LeRobotDatasetMetadata("local/test_pick", root=pick_recording)
    assert json.loads((pick_checkpoint / "config.json").read_text())["control_fps"] == float(meta.fps)
    assert DEFAULT_CONTROL_FPS == 1.0 / CONTROL_PERIOD  # a policy made without a dataset runs at gym_kadp's rate
    recorded_at_30 = KADPConfig(device="cpu")
    recorded_at_30.remember_training_data(type("Meta", (), {"fps": 30, "tasks": None, "robot_type": None})())
    assert recorded_at_30.control_fps == 30.0
    assert recorded_at_30.max_joint_step([3.0]) == [0.1]  # 3 rad/s over one 30 Hz period
    named = KADPConfig(device="cpu", control_fps=50.0)
    named.remember_training_data(type("Meta", (), {"fps": 30, "tasks": None, "robot_type": None})())
    assert named.control_fps == 50.0
    assert KADPConfig(device="cpu").command_rate == DEFAULT_CONTROL_FPS


def test_a_checkpoint_saved_before_the_fields_existed_loads_and_checks_no_task(tiny_checkpoint, tmp_path, caplog):
    old = tmp_path / "old"
    shutil.copytree(tiny_checkpoint, old)
    config = json.loads((old / "config.json").read_text())
    for name in ("trained_tasks", "trained_robot_type"):
        config.pop(name)
    (old / "config.json").write_text(json.dumps(config))
    policy, preprocessor = _load(old)
    assert policy.config.trained_tasks is None and policy.config.trained_robot_type is None
    with caplog.at_level(logging.WARNING, logger=CHECK_LOGGER):
        action = policy.select_action(preprocessor(_eval_observation(policy, TINY_CHECKPOINT_POINTS, BUTTON_TASK)))
    assert action.shape == (1, 8) and not caplog.records  # unknown task: nothing to compare with


# ---------------------------------------------------------------------------- the point count
def test_a_cloud_of_another_point_count_is_refused_naming_both_counts_and_the_flag(tiny):
    policy, preprocessor = tiny
    policy.reset()
    assert policy.select_action(preprocessor(_eval_observation(policy, TINY_CHECKPOINT_POINTS))).shape == (1, 8)
    for points in (128, 63, 1024):
        policy.reset()
        with pytest.raises(DeploymentMismatchError) as refused:
            policy.select_action(preprocessor(_eval_observation(policy, points)))
        message = str(refused.value)
        assert f"clouds of {TINY_CHECKPOINT_POINTS} points" in message and f"clouds of {points} points" in message
        assert f"--env.num_points={TINY_CHECKPOINT_POINTS}" in message
    # RTC's path (lerobot-rollout --inference.type=rtc) calls predict_action_chunk on the preprocessed batch.
    with pytest.raises(DeploymentMismatchError, match=f"--env.num_points={TINY_CHECKPOINT_POINTS}"):
        policy.predict_action_chunk(preprocessor(_eval_observation(policy, 128)))
    # And a raw batch, without the preprocessor.
    with pytest.raises(ValueError, match="clouds of 128 points"):
        policy.predict_action_chunk({"observation.state": _state(policy), POINTCLOUD_KEY: torch.rand(1, 2, 128, 3)})


def test_the_shapes_are_checked_once_per_new_set_of_shapes(tiny, monkeypatch):
    policy, preprocessor = tiny
    policy.reset()
    calls = []
    original = DeploymentCheck.check_observation
    monkeypatch.setattr(DeploymentCheck, "check_observation", lambda self, batch: calls.append(1) or original(self, batch))
    policy.deployment_check._accepted.clear()
    for _ in range(6):  # 6 steps, 2 chunks
        policy.select_action(preprocessor(_eval_observation(policy, TINY_CHECKPOINT_POINTS)))
    assert len(calls) == 2  # the observation's shapes, and the stacked history's (the first chunk)


# ---------------------------------------------------------------------------- the arm
def test_a_state_of_another_arm_is_refused_naming_both_widths(tiny):
    policy, preprocessor = tiny
    so101_state = torch.zeros(1, 6)
    with pytest.raises(DeploymentMismatchError) as refused:
        policy.predict_action_chunk({"observation.state": so101_state, POINTCLOUD_KEY: torch.rand(1, 64, 3)})
    message = str(refused.value)
    assert "'panda'" in message and "= 8 values" in message and "with 6 values" in message
    # Through the saved preprocessor (as lerobot-eval and lerobot-rollout run it) the arm's own
    # feature step refuses first, with both widths as well.
    with pytest.raises(ValueError, match=r"must end in 8 values \(7 joints of 'panda' \+ gripper\), got shape \(1, 6\)"):
        preprocessor({"observation.state": so101_state, POINTCLOUD_KEY: torch.rand(1, 64, 3), "task": [""]})


def test_the_arm_error_names_the_robot_type_the_dataset_was_recorded_on(pick_checkpoint):
    policy, _ = _load(pick_checkpoint)
    with pytest.raises(DeploymentMismatchError, match="recorded on robot type 'panda'.*with 6 values"):
        policy.predict_action_chunk({"observation.state": torch.zeros(1, 6), POINTCLOUD_KEY: torch.rand(1, 128, 3)})


# ---------------------------------------------------------------------------- the cameras
@pytest.fixture(scope="module")
def camera_check() -> DeploymentCheck:
    config = KADPConfig(
        device="cpu", observation="cameras",
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (8,)),
                        FRONT: PolicyFeature(FeatureType.VISUAL, (3, 40, 40)),
                        POINTCLOUD_KEY: PolicyFeature(FeatureType.ENV, (64, 3))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (8,))},
    )
    return DeploymentCheck.from_config(config)


def test_a_camera_policy_refuses_an_observation_without_its_camera_naming_both_key_sets(camera_check):
    assert camera_check.cameras == {FRONT: (3, 40, 40)} and camera_check.cloud_points is None
    given = {"observation.state": torch.zeros(1, 8), "observation.images.overview": torch.zeros(1, 3, 40, 40)}
    with pytest.raises(DeploymentMismatchError) as refused:
        camera_check(given)
    message = str(refused.value)
    assert f"reads the cameras ['{FRONT}']" in message and "camera keys are ['observation.images.overview']" in message
    assert "--env.pixel_cameras='[front]'" in message and "--rename_map" in message
    with pytest.raises(DeploymentMismatchError, match=r"camera keys are \[\]"):  # a point-cloud env
        camera_check({"observation.state": torch.zeros(1, 8), POINTCLOUD_KEY: torch.rand(1, 64, 3)})


def test_camera_frames_of_another_size_are_refused_naming_both_sizes(camera_check):
    with pytest.raises(DeploymentMismatchError) as refused:
        camera_check({"observation.state": torch.zeros(1, 8), FRONT: torch.zeros(1, 3, 256, 256)})
    message = str(refused.value)
    assert "(3, 40, 40)" in message and "(3, 256, 256)" in message
    assert "--env.image_height=40 --env.image_width=40" in message
    camera_check({"observation.state": torch.zeros(1, 2, 8), FRONT: torch.zeros(1, 2, 3, 40, 40)})  # the trained size


# ---------------------------------------------------------------------------- the task
def test_another_task_is_warned_about_once_naming_both_and_the_policy_goes_on(pick_checkpoint, caplog):
    policy, preprocessor = _load(pick_checkpoint)
    with caplog.at_level(logging.WARNING, logger=CHECK_LOGGER):
        for task in (PICK_TASK, "", PICK_TASK):  # the trained task, or none given: nothing said
            assert policy.select_action(preprocessor(_eval_observation(policy, RECORDING_POINTS, task))).shape == (1, 8)
        assert not caplog.records
        for _ in range(3):
            assert policy.select_action(preprocessor(_eval_observation(policy, RECORDING_POINTS, BUTTON_TASK))).shape == (1, 8)
        policy.reset()  # a new episode does not repeat it
        policy.select_action(preprocessor(_eval_observation(policy, RECORDING_POINTS, BUTTON_TASK)))
    [warning] = caplog.records
    assert warning.levelno == logging.WARNING
    assert f"trained on the task {PICK_TASK!r}" in warning.getMessage()
    assert f"asks for {BUTTON_TASK!r}" in warning.getMessage()


def test_lerobot_rollouts_single_task_string_is_checked_too(pick_checkpoint, caplog):
    check = KADPPolicy.from_pretrained(pick_checkpoint).deployment_check
    with caplog.at_level(logging.WARNING, logger=CHECK_LOGGER):
        check.check_task("pick up cube")  # prepare_observation_for_inference writes --task as a string
        check.check_task(["pick up cube"])
    assert len(caplog.records) == 1 and "'pick up cube'" in caplog.records[0].getMessage()


# ---------------------------------------------------------------------------- depth images, no depth step
def _robot_frame(policy: KADPPolicy) -> dict:
    """What lerobot-rollout hands the preprocessor for a robot with a depth camera (kadp_sim's ``front``)."""
    from lerobot.policies.utils import prepare_observation_for_inference

    frame = {"observation.state": _state(policy)[0].numpy(),
             "observation.images.front_depth": np.full((32, 48, 1), 900, dtype=np.uint16)}
    return prepare_observation_for_inference(frame, torch.device("cpu"), "", "kadp_sim")


def test_depth_images_without_the_depth_step_name_the_command_that_adds_it(tiny, tiny_checkpoint):
    policy, preprocessor = tiny
    policy.reset()
    with pytest.raises(DeploymentMismatchError) as refused:
        policy.select_action(preprocessor(_robot_frame(policy)))
    message = str(refused.value)
    assert "depth images ['observation.images.front_depth'] and no cloud" in message
    assert "lacks the depth-to-cloud step (kadp_depth_to_pointcloud)" in message
    assert f"kadp-add-depth-step --policy_path={tiny_checkpoint} --output_dir={tiny_checkpoint}_depth --robot.task=" in message
    assert "--cameras_file=" in message and f"lerobot-rollout --policy.path={tiny_checkpoint}_depth" in message


def test_the_depth_step_command_names_the_checkpoint_the_cli_loaded_and_its_sim_task(pick_checkpoint):
    from lerobot.configs.policies import PreTrainedConfig

    config = PreTrainedConfig.from_pretrained(pick_checkpoint)
    config.pretrained_path = "someone/kadp_pick"  # what lerobot-rollout's --policy.path sets (a Hub id here)
    policy = KADPPolicy.from_pretrained(pick_checkpoint, config=config)
    preprocessor = PolicyProcessorPipeline.from_pretrained(pick_checkpoint, config_filename="policy_preprocessor.json")
    with pytest.raises(DeploymentMismatchError) as refused:
        policy.select_action(preprocessor(_robot_frame(policy)))
    assert ("kadp-add-depth-step --policy_path=someone/kadp_pick --output_dir=someone/kadp_pick_depth "
            "--robot.task=PickCube-v0 ") in str(refused.value)


def test_no_cloud_and_no_depth_image_names_the_env_flags(tiny):
    policy, _ = tiny
    with pytest.raises(DeploymentMismatchError, match="(?s)has none.*--env.obs_type=pointcloud.*kadp-add-depth-step"):
        policy.predict_action_chunk({"observation.state": _state(policy), FRONT: torch.zeros(1, 3, 32, 32)})


# ---------------------------------------------------------------------------- the real lerobot-eval
EVAL_ARGS = ("--env.type=kadp", "--eval.n_episodes=1", "--eval.batch_size=1", "--env.episode_length=5",
             "--policy.device=cpu")


@pytest.mark.e2e
def test_lerobot_eval_refuses_another_point_count_naming_both(tiny_checkpoint, tmp_path):
    done = run(script("lerobot-eval"), f"--policy.path={tiny_checkpoint}", *EVAL_ARGS, "--env.task=PickCube-v0",
               "--env.num_points=128", f"--output_dir={tmp_path / 'eval'}")
    log = done.stdout + done.stderr
    assert done.returncode != 0, log[-3000:]
    assert "DeploymentMismatchError" in log and "clouds of 64 points" in log and "clouds of 128 points" in log, log[-3000:]
    assert "--env.num_points=64" in log
    assert not (tmp_path / "eval" / "eval_info.json").exists()


@pytest.mark.e2e
def test_lerobot_eval_on_another_task_warns_once_and_runs(pick_checkpoint, tmp_path):
    done = run(script("lerobot-eval"), f"--policy.path={pick_checkpoint}", *EVAL_ARGS, "--env.task=PushButtonElbow-v0",
               f"--env.num_points={RECORDING_POINTS}", f"--output_dir={tmp_path / 'eval'}")
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-3000:]
    assert log.count(f"trained on the task {PICK_TASK!r}, but the env or robot asks for {BUTTON_TASK!r}") == 1, log[-3000:]
    assert json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]["n_episodes"] == 1


@pytest.mark.e2e
def test_lerobot_rollout_on_kadp_sim_without_the_depth_step_gives_a_command_that_works(pick_checkpoint, tmp_path):
    """The real lerobot-rollout refuses the bare checkpoint; the kadp_sim command it prints, run as
    printed, writes the copy with the depth step (the copy's rollouts: tests/robots/test_sim_robot.py)."""
    checkpoint = tmp_path / "pick"
    shutil.copytree(pick_checkpoint, checkpoint)  # the suggested copy goes beside it
    done = run(
        script("lerobot-rollout"), "--strategy.type=base", "--robot.type=kadp_sim", "--robot.task=PickCube-v0",
        "--robot.episode_steps=4", "--robot.num_episodes=1", f"--robot.calibration_dir={tmp_path / 'calibration'}",
        f"--policy.path={checkpoint}", "--fps=10", "--duration=60", "--device=cpu",
        "--return_to_initial_position=false", timeout=300,
    )
    log = done.stdout + done.stderr
    assert done.returncode != 0, log[-3000:]
    assert "lacks the depth-to-cloud step" in log, log[-3000:]
    [line] = [line for line in log.splitlines() if line.startswith("  kadp_sim:   ")]
    command = line.removeprefix("  kadp_sim:   ").split(" (and ")[0].split()
    assert command == ["kadp-add-depth-step", f"--policy_path={checkpoint}", f"--output_dir={checkpoint}_depth",
                       "--robot.task=PickCube-v0"]
    done = run(script(command[0]), *command[1:])
    assert done.returncode == 0, done.stderr[-3000:]
    steps = json.loads(Path(f"{checkpoint}_depth", "policy_preprocessor.json").read_text())["steps"]
    assert steps[0]["registry_name"] == "kadp_depth_to_pointcloud"
    assert steps[0]["config"]["num_points"] == RECORDING_POINTS
