"""LeRobot's SO-101 convention (degrees, gripper 0-100) <-> KADP's units, through the processors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.errors import SettingError
from lerobot_kadp.policy.joint_convention_processor import (
    KADPJointCommandConventionProcessorStep,
    KADPJointConventionProcessorStep,
)
from lerobot_kadp.kinematics import load_robot
from lerobot_kadp.kinematics.registry import get_description
from lerobot_kadp.policy.processor_kadp import make_kadp_pre_post_processors

SO101_NAMES = ["shoulder_pan.pos", "shoulder_lift.pos", "elbow_flex.pos", "wrist_flex.pos", "wrist_roll.pos", "gripper.pos"]


@pytest.fixture(scope="module")
def convention():
    return get_description("so101").convention


def test_the_so101_convention_is_lerobots(convention):
    assert list(convention.state_names) == SO101_NAMES == list(convention.action_names)
    assert convention.robot_type == "so101_follower"
    internal = convention.state_to_internal(torch.tensor([90.0, -45.0, 0.0, 180.0, -30.0, 100.0]), 1.0)
    assert torch.allclose(internal, torch.tensor([math.pi / 2, -math.pi / 4, 0.0, math.pi, -math.pi / 6, 1.0]))
    assert convention.state_to_internal(torch.tensor([0.0] * 5 + [0.0]), 1.0)[-1] == 0.0  # 0 = closed
    # Action: gripper.pos 0 is a closed target (command 1), 100 an open one (command 0).
    commands = convention.action_to_internal(torch.tensor([[0.0] * 5 + [0.0], [0.0] * 5 + [100.0], [0.0] * 5 + [40.0]]))
    assert commands[:, -1].tolist() == pytest.approx([1.0, 0.0, 0.6])


def test_conversions_round_trip(convention):
    rng = np.random.default_rng(0)
    degrees = torch.as_tensor(rng.uniform(-150, 150, size=(4, 3, 5)))
    state = torch.cat([degrees, torch.as_tensor(rng.uniform(0, 100, size=(4, 3, 1)))], dim=-1)
    assert torch.allclose(convention.state_from_internal(convention.state_to_internal(state, 1.0), 1.0), state)
    # Actions round-trip exactly for the gripper values a binary policy sends (closed, open).
    action = torch.cat([degrees, torch.as_tensor(rng.choice([0.0, 100.0], size=(4, 3, 1)))], dim=-1)
    assert torch.allclose(convention.action_from_internal(convention.action_to_internal(action)), action)
    with pytest.raises(ValueError, match="must end in 6 values"):
        convention.state_to_internal(torch.zeros(3, 8), 1.0)


def test_a_so101_dataset_batch_becomes_node_features():
    config = KADPConfig(device="cpu", robot="so101")
    preprocessor, _ = make_kadp_pre_post_processors(config)
    robot = load_robot("so101")
    q = robot.random_configurations(6, seed=1).reshape(3, 2, 5)
    state = torch.cat([torch.as_tensor(np.degrees(q)), torch.full((3, 2, 1), 100.0, dtype=torch.float64)], dim=-1).float()
    action = torch.cat([torch.as_tensor(np.degrees(np.repeat(q[:, :1], 8, axis=1))), torch.zeros(3, 8, 1, dtype=torch.float64)], dim=-1).float()
    out = preprocessor({"observation.state": state, "observation.pointcloud": torch.zeros(3, 2, 32, 3), "action": action})
    assert torch.allclose(out["observation.state"][..., :5], torch.as_tensor(q, dtype=torch.float32), atol=1e-6)
    nodes = robot.fk(torch.as_tensor(q))
    workspace_scale = (torch.tensor(config.workspace_high) - torch.tensor(config.workspace_low)).max() / 2
    center = (torch.tensor(config.workspace_high) + torch.tensor(config.workspace_low)) / 2
    expected = ((nodes - center) / workspace_scale).reshape(3, 2, -1).float()
    assert torch.allclose(out["observation.arm_features"][..., :-1], expected, atol=1e-5)
    assert torch.all(out["observation.arm_features"][..., -1] == 1.0)  # gripper.pos 100: fully open
    assert torch.all(out["action_arm_features"][..., -1] == 1.0)  # gripper.pos 0 target: close


def test_commands_leave_in_degrees_inside_the_limits():
    config = KADPConfig(device="cpu", robot="so101")
    _, postprocessor = make_kadp_pre_post_processors(config)
    robot = load_robot("so101")
    wild = torch.tensor([[10.0, -10.0, 0.2, 0.3, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    out = postprocessor(wild)
    assert torch.allclose(out[0, :5], torch.as_tensor(np.degrees([robot.upper[0], robot.lower[1], 0.2, 0.3, 0.0]), dtype=torch.float32))
    assert out[:, 5].tolist() == [0.0, 100.0]  # close, open


def test_the_steps_survive_the_processor_json(tmp_path):
    config = KADPConfig(device="cpu", robot="so101")
    preprocessor, postprocessor = make_kadp_pre_post_processors(config)
    preprocessor.save_pretrained(tmp_path)
    postprocessor.save_pretrained(tmp_path)
    from lerobot.processor import PolicyProcessorPipeline

    for name, step_type in (("policy_preprocessor.json", KADPJointConventionProcessorStep),
                            ("policy_postprocessor.json", KADPJointCommandConventionProcessorStep)):
        loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename=name)
        steps = [step for step in loaded.steps if isinstance(step, step_type)]
        assert len(steps) == 1 and steps[0].joint_scale == pytest.approx([180 / math.pi] * 5)


def test_panda_pipelines_have_no_conversion_step():
    preprocessor, postprocessor = make_kadp_pre_post_processors(KADPConfig(device="cpu"))
    kinds = {type(step) for step in [*preprocessor.steps, *postprocessor.steps]}
    assert not kinds & {KADPJointConventionProcessorStep, KADPJointCommandConventionProcessorStep}


def test_dataset_names_are_checked_against_the_robots_joints():
    config = KADPConfig(device="cpu", robot="so101")
    config.set_dataset_feature_metadata({"observation.state": {"names": SO101_NAMES}, "action": {"names": SO101_NAMES}})
    swapped = [SO101_NAMES[1], SO101_NAMES[0], *SO101_NAMES[2:]]
    with pytest.raises(SettingError, match=r"'observation.state' names \['shoulder_lift.pos'.*expects \['shoulder_pan.pos'"):
        config.set_dataset_feature_metadata({"observation.state": {"names": swapped}, "action": {"names": SO101_NAMES}})
    with pytest.raises(SettingError, match="'action' names"):
        config.set_dataset_feature_metadata({"observation.state": {"names": SO101_NAMES}, "action": {"names": ["a"] * 6}})
    # The Panda records in KADP's own units and names; nothing to check.
    KADPConfig(device="cpu").set_dataset_feature_metadata({"observation.state": {"names": ["x"] * 8}})
