"""The preprocessor turns joint-space batches into node features; the policy reads the same features."""

from __future__ import annotations

import pytest
import torch
from lerobot.processor import PolicyProcessorPipeline

from lerobot_kadp.policy.feature_conversion import ACTION_FEATURES_KEY, ARM_FEATURES_KEY, CLOUD_FEATURES_KEY, FeatureSettings
from lerobot_kadp.policy.configuration_kadp import POINTCLOUD_KEY, KADPConfig
from lerobot_kadp.policy.processor_kadp import KADPArmFeaturesProcessorStep, make_kadp_pre_post_processors
from helpers.policy_batches import BATCH, features, make_policy, observation, training_batch


def preprocessor_for(policy):
    preprocessor, _ = make_kadp_pre_post_processors(policy.config)
    return preprocessor


def test_preprocessor_adds_node_features_in_the_shared_workspace_frame(panda):
    policy = make_policy()
    batch = training_batch(panda)
    processed = preprocessor_for(policy)(dict(batch))
    state = batch["observation.state"]
    nodes = policy.features.workspace.normalize(panda.fk(state[..., :7])).flatten(-2)
    assert processed[ARM_FEATURES_KEY].shape == (BATCH, 2, 8 * 3 + 1)
    torch.testing.assert_close(processed[ARM_FEATURES_KEY][..., :-1], nodes)
    torch.testing.assert_close(processed[ARM_FEATURES_KEY][..., -1], torch.ones(BATCH, 2))  # fully open
    torch.testing.assert_close(processed[CLOUD_FEATURES_KEY], policy.features.workspace.normalize(batch[POINTCLOUD_KEY]))
    targets = processed[ACTION_FEATURES_KEY]
    assert targets.shape == (BATCH, 8, 8 * 3 + 1)
    torch.testing.assert_close(targets[..., :-1], policy.features.workspace.normalize(panda.fk(batch["action"][..., :7])).flatten(-2))
    assert set(targets[..., -1].unique().tolist()) <= {-1.0, 1.0}  # the binary gripper channel
    torch.testing.assert_close(processed["observation.state"], state)  # the joints stay for the IK warm start


@pytest.mark.parametrize("action_space", ["node", "ee"])
def test_policy_gives_the_same_results_on_preprocessed_and_raw_batches(panda, action_space):
    policy = make_policy(action_space=action_space)
    preprocessor = preprocessor_for(policy)
    batch = training_batch(panda)
    torch.manual_seed(5)
    raw_loss, _ = policy.forward(dict(batch))
    torch.manual_seed(5)
    processed_loss, _ = policy.forward(preprocessor(dict(batch)))
    torch.testing.assert_close(raw_loss, processed_loss)

    policy.eval()
    obs = observation(panda)
    noise = torch.randn(policy.noise_shape(BATCH), generator=torch.Generator().manual_seed(2))
    raw = policy.predict_action_chunk(dict(obs), noise=noise)
    processed = policy.predict_action_chunk(preprocessor(dict(obs)), noise=noise)
    torch.testing.assert_close(raw, processed, rtol=0, atol=0)


def test_features_step_saves_and_loads_with_the_preprocessor(tmp_path, panda):
    config = KADPConfig(device="cpu", action_space="erj", redundant_joint=3, encoder_points=16, **features())
    preprocessor, _ = make_kadp_pre_post_processors(config)
    preprocessor.save_pretrained(tmp_path)
    loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    steps = [step for step in loaded.steps if isinstance(step, KADPArmFeaturesProcessorStep)]
    assert len(steps) == 1 and steps[0].settings.action_space == "erj" and steps[0].settings.redundant_joint == 3
    assert steps[0].settings == FeatureSettings.from_config(config)
    obs = observation(panda)
    first, second = preprocessor(dict(obs)), loaded(dict(obs))
    assert first[CLOUD_FEATURES_KEY].shape == (BATCH, 2, 16, 3)
    for key in (ARM_FEATURES_KEY, CLOUD_FEATURES_KEY):
        torch.testing.assert_close(first[key], second[key], rtol=0, atol=0)


def test_features_step_reads_settings_saved_before_a_setting_existed_and_refuses_unknown_ones():
    """The step's saved config is FeatureSettings' one field list; older checkpoints lack ik_node_weights."""
    from dataclasses import fields

    saved = KADPArmFeaturesProcessorStep(action_space="joint").get_config()
    assert set(saved) == {f.name for f in fields(FeatureSettings)}
    del saved["ik_node_weights"]
    assert KADPArmFeaturesProcessorStep(**saved).settings == FeatureSettings(action_space="joint")
    with pytest.raises(ValueError, match=r"unknown settings \['colour'\]"):
        KADPArmFeaturesProcessorStep(**saved, colour="red")


def test_non_finite_or_wrongly_sized_state_is_rejected_naming_the_key(panda):
    preprocessor = preprocessor_for(make_policy())
    obs = observation(panda)
    obs["observation.state"][0, 0, 3] = float("nan")
    with pytest.raises(ValueError, match="observation.state"):
        preprocessor(obs)
    obs = observation(panda)
    obs["observation.state"] = obs["observation.state"][..., :7]
    with pytest.raises(ValueError, match="8 values"):
        preprocessor(obs)
