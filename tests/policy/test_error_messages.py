"""Errors that say where the problem is: the setting at fault, the sample and frame holding a NaN."""

from __future__ import annotations

import pytest
import torch

from lerobot_kadp.errors import SettingError
from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.policy.feature_conversion import FeatureConverter, FeatureSettings


@pytest.mark.parametrize("horizon", [0, 1, -3])
def test_a_horizon_shorter_than_the_observation_is_named_as_the_fault(horizon):
    with pytest.raises(SettingError) as refused:
        KADPConfig(device="cpu", horizon=horizon)
    message = str(refused.value)
    assert message.startswith("horizon must be >= n_obs_steps = 2") and message.endswith(f"got {horizon}")
    assert "n_action_steps" not in message  # not blamed on the setting the user left alone


def test_a_horizon_that_fits_the_observation_still_checks_n_action_steps():
    with pytest.raises(SettingError, match=r"n_action_steps must be in \[1, horizon - n_obs_steps \+ 1 = 2\]"):
        KADPConfig(device="cpu", horizon=3)


@pytest.fixture(scope="module")
def converter() -> FeatureConverter:
    return FeatureConverter(FeatureSettings())


def _chunk_with_nan(sample: int, step: int, value: int) -> torch.Tensor:
    actions = torch.zeros(4, 8, 8)
    actions[sample, step, value] = float("nan")
    return actions


def test_a_nan_action_names_the_sample_step_and_joint(converter):
    with pytest.raises(ValueError, match=r"^'action' contains NaN or inf at batch sample 2, step 5 of 8, joint 2;"):
        converter.action_features(_chunk_with_nan(2, 5, 1))
    with pytest.raises(ValueError, match=r"at batch sample 0, step 0 of 8, the gripper;"):
        converter.action_features(_chunk_with_nan(0, 0, 7))


def test_a_nan_action_names_its_episode_and_frame_when_the_batch_says_them(converter):
    batch = {"episode_index": torch.tensor([0, 0, 7, 7]), "frame_index": torch.tensor([1, 2, 40, 41]),
             "index": torch.tensor([1, 2, 400, 401])}
    with pytest.raises(ValueError, match=r"at batch sample 2 \(episode 7, frame 40, dataset index 400\), step 5 of 8"):
        converter.action_features(_chunk_with_nan(2, 5, 1), origin=batch)
    # LeRobot's processor pipeline carries the episode and the dataset index (not the frame).
    with pytest.raises(ValueError, match=r"at batch sample 3 \(episode 7, dataset index 401\), step 1 of 8"):
        converter.action_features(_chunk_with_nan(3, 1, 0), origin={k: batch[k] for k in ("episode_index", "index")})


def test_a_nan_state_names_its_sample(converter):
    state = torch.zeros(3, 2, 8)
    state[1, 0, 6] = float("inf")
    with pytest.raises(ValueError, match=r"'observation.state' contains NaN or inf at batch sample 1, step 0 of 2, joint 7"):
        converter.observation_features(state, torch.zeros(3, 2, 16, 3))


def test_the_training_preprocessor_names_the_episode_of_a_nan_action():
    """What lerobot-train runs on a dataset batch: the preprocessor, which carries the batch's
    episode_index and index to the conversion."""
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_kadp.feature_keys import POINTCLOUD_KEY
    from lerobot_kadp.policy.processor_kadp import make_kadp_pre_post_processors

    config = KADPConfig(device="cpu", input_features={
        "observation.state": PolicyFeature(FeatureType.STATE, (8,)),
        POINTCLOUD_KEY: PolicyFeature(FeatureType.ENV, (16, 3))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (8,))})
    preprocessor, _ = make_kadp_pre_post_processors(config)
    state = torch.tensor([0.0, -0.78, 0.0, -2.36, 0.0, 1.57, 0.78, 0.04]).expand(4, 2, 8).clone()
    batch = {"observation.state": state, POINTCLOUD_KEY: torch.rand(4, 2, 16, 3),
             "action": state[:, :1].expand(4, 8, 8).clone(), "action_is_pad": torch.zeros(4, 8, dtype=torch.bool),
             "episode_index": torch.tensor([3, 3, 5, 5]), "index": torch.tensor([30, 31, 50, 51])}
    batch["action"][2, 4, 3] = float("nan")
    with pytest.raises(ValueError, match=r"at batch sample 2 \(episode 5, dataset index 50\), step 4 of 8, joint 4"):
        preprocessor(batch)
