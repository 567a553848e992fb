"""LeRobot's own contract for a policy, an env and a dataset, checked on ``kadp``.

LeRobot 0.6.1's repository tests every built-in policy with the same checks
(``tests/policies/test_policies.py``, ``tests/processor/test_<policy>_processor.py``,
``tests/envs/test_envs.py``, ``tests/datasets/test_datasets.py``). Those files are not part of
the package LeRobot publishes, so the checks that concern a third-party policy are restated
here, one test each, on the data this project makes (a real ``kadp-collect`` recording and the
``kadp`` env):

- ``test_get_policy_and_config_classes``: the type name resolves to the policy class and its
  config, and the config class is the one ``__init__``'s ``config`` annotation names (this
  failed for KADP: its modeling module postponed annotations, so the annotation was a string);
- ``test_policy``: built by LeRobot's factories from a dataset, a training forward pass and
  ``select_action`` leave their inputs unchanged, and the action steps the env;
- ``test_policy_defaults``, ``test_save_and_load_pretrained``,
  ``test_save_pretrained_with_state_dict``: defaults build, weights survive a save exactly,
  also when saved from a state dict (one unsharded safetensors file);
- ``test_multikey_construction``: finer-grained state/action keys beside the full ones do not
  confuse the config's state and action features;
- the processor tests: pipeline names, processing with and without dataset statistics, a
  save / load round trip, batch sizes;
- ``test_env`` / ``test_factory``: gymnasium's checker on every observation type, and
  LeRobot's env factory giving images as float32 in [0, 1];
- the dataset factory: ``make_dataset`` with the policy's delta timestamps.

What does not apply: the exact step list of another policy's pipeline (KADP's preprocessor
has its own steps, checked by name below), ACT's backbone learning rate and temporal
ensembler, VQ-BeT's buffers, and the backward-compatibility artifacts of LeRobot's own
checkpoints (``tests/policy/test_pinned_behaviour.py`` pins KADP's).
"""

from __future__ import annotations

import inspect
from copy import deepcopy

import gymnasium as gym
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import lerobot_policy_kadp  # noqa: F401  (registers kadp as LeRobot's discovery would)
from lerobot.configs.default import DatasetConfig
from lerobot.configs.train import TrainPipelineConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets import make_dataset
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.envs.factory import make_env, make_env_config
from lerobot.envs.utils import close_envs, preprocess_observation
from lerobot.policies.factory import get_policy_class, make_policy, make_policy_config, make_pre_post_processors
from lerobot.processor import DataProcessorPipeline
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.feature_utils import dataset_to_policy_features

from gym_kadp.interface import OBS_TYPES
from lerobot_kadp.feature_keys import POINTCLOUD_KEY

RECORDING_REPO_ID = "local/test_pick"  # what the session's pick_recording fixture records
SMALL = {"down_dims": (32, 64), "encoder_out_dim": 32}


def _features_of(root) -> tuple[dict[str, PolicyFeature], dict[str, PolicyFeature]]:
    features = dataset_to_policy_features(LeRobotDatasetMetadata(RECORDING_REPO_ID, root=root).features)
    outputs = {key: ft for key, ft in features.items() if ft.type is FeatureType.ACTION}
    return {key: ft for key, ft in features.items() if key not in outputs}, outputs


def _policy_config(root, **overrides):
    inputs, outputs = _features_of(root)
    return make_policy_config("kadp", device="cpu", push_to_hub=False, input_features=inputs,
                              output_features=outputs, **{**SMALL, **overrides})


def test_get_policy_and_config_classes():
    policy_class = get_policy_class("kadp")
    config = make_policy_config("kadp")
    assert policy_class.name == "kadp"
    annotation = inspect.signature(policy_class.__init__).parameters["config"].annotation
    assert inspect.isclass(annotation) and issubclass(type(config), annotation)


def test_policy_defaults_build_from_a_datasets_features(pick_recording):
    inputs, outputs = _features_of(pick_recording)
    config = make_policy_config("kadp", device="cpu")
    config.input_features, config.output_features = inputs, outputs
    policy = get_policy_class("kadp")(config)
    assert sum(p.numel() for p in policy.parameters()) > 0


def test_save_and_load_pretrained_keep_every_weight(pick_recording, tmp_path):
    config = _policy_config(pick_recording)
    policy = get_policy_class("kadp")(config)
    policy.save_pretrained(tmp_path / "plain")
    loaded = get_policy_class("kadp").from_pretrained(tmp_path / "plain", config=config)
    torch.testing.assert_close(list(policy.parameters()), list(loaded.parameters()), rtol=0, atol=0)
    # The distributed-checkpoint path: a state dict gathered beforehand, saved as one file.
    policy.save_pretrained(tmp_path / "gathered", state_dict=policy.state_dict())
    assert (tmp_path / "gathered" / "model.safetensors").is_file()
    assert not (tmp_path / "gathered" / "model.safetensors.index.json").exists()
    loaded = get_policy_class("kadp").from_pretrained(tmp_path / "gathered", config=config)
    torch.testing.assert_close(list(policy.parameters()), list(loaded.parameters()), rtol=0, atol=0)


@pytest.mark.parametrize("multikey", [False, True])
def test_finer_state_and_action_keys_do_not_replace_the_full_ones(multikey):
    state = PolicyFeature(FeatureType.STATE, (8,))
    action = PolicyFeature(FeatureType.ACTION, (8,))
    inputs = {OBS_STATE: state, POINTCLOUD_KEY: PolicyFeature(FeatureType.ENV, (64, 3))}
    outputs = {ACTION: action}
    if multikey:
        inputs = {f"{OBS_STATE}.arm": PolicyFeature(FeatureType.STATE, (7,)), **inputs}
        outputs = {f"{ACTION}.arm": PolicyFeature(FeatureType.ACTION, (7,)), **outputs}
    config = make_policy_config("kadp", device="cpu", input_features=inputs, output_features=outputs)
    assert config.robot_state_feature == state
    assert config.action_feature == action


def test_training_and_inference_leave_their_inputs_unchanged_and_the_action_steps_the_env(pick_recording):
    train = TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=RECORDING_REPO_ID, root=str(pick_recording), episodes=[0]),
        policy=make_policy_config("kadp", device="cpu", push_to_hub=False, **SMALL),
        env=make_env_config("kadp", task="PickCube-v0", num_points=128),
    )
    train.validate()
    dataset = make_dataset(train)
    preprocessor, postprocessor = make_pre_post_processors(train.policy, dataset_stats=dataset.meta.stats)
    policy = make_policy(train.policy, ds_meta=dataset.meta)
    batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=2, shuffle=True, drop_last=True)))
    batch = preprocessor(batch)
    before = deepcopy(batch)
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)
    assert set(batch) == set(before)
    assert all(torch.equal(batch[k], before[k]) if isinstance(batch[k], torch.Tensor) else batch[k] == before[k]
               for k in batch)

    envs = make_env(train.env, n_envs=2)
    try:
        env = envs[next(iter(envs))][0]
        observation, _ = env.reset(seed=1000)
        observation = preprocess_observation(observation)
        observation = preprocessor({**observation, "task": ["pick"] * 2})
        kept = deepcopy(observation)
        policy.reset()
        with torch.inference_mode():
            action = postprocessor(policy.select_action(observation))
        assert set(observation) == set(kept)
        assert all(torch.equal(observation[k], kept[k]) for k in observation if isinstance(observation[k], torch.Tensor))
        assert action.shape == (2, 8) and torch.isfinite(action).all()
        env.step(action.numpy())
    finally:
        close_envs(envs)


def test_processors_are_named_work_without_statistics_and_survive_a_save(pick_recording, tmp_path):
    config = _policy_config(pick_recording)
    stats = LeRobotDatasetMetadata(RECORDING_REPO_ID, root=pick_recording).stats
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=stats)
    assert (preprocessor.name, postprocessor.name) == ("policy_preprocessor", "policy_postprocessor")
    observation = {OBS_STATE: torch.tensor([0.0, -0.78, 0.0, -2.36, 0.0, 1.57, 0.78, 0.04]),
                   POINTCLOUD_KEY: torch.rand(128, 3)}
    processed = preprocessor(observation)
    assert processed[OBS_STATE].shape[0] == 1 and processed[POINTCLOUD_KEY].shape == (1, 128, 3)
    bare, _ = make_pre_post_processors(config, dataset_stats=None)
    assert bare(observation)[OBS_STATE].shape[0] == 1

    preprocessor.save_pretrained(tmp_path)
    loaded = DataProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    assert [type(s) for s in loaded.steps] == [type(s) for s in preprocessor.steps]
    again = loaded(observation)
    assert set(again) == set(processed)
    for key, value in processed.items():
        if isinstance(value, torch.Tensor):
            torch.testing.assert_close(again[key], value, rtol=0, atol=0)

    batched = preprocessor({OBS_STATE: observation[OBS_STATE].expand(3, 8), POINTCLOUD_KEY: torch.rand(3, 128, 3)})
    assert batched[OBS_STATE].shape[0] == 3


@pytest.mark.parametrize("obs_type", OBS_TYPES)
def test_every_observation_type_passes_gymnasiums_checker(obs_type):
    env = gym.make("gym_kadp/PickCube-v0", obs_type=obs_type, num_points=32, image_size=(32, 32),
                   pixel_cameras=("front", "wrist"))
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_env_factory_gives_images_in_zero_one():
    config = make_env_config("kadp", task="PickCube-v0", obs_type="pointcloud_pixels", num_points=32,
                             pixel_cameras=("front", "wrist"), image_width=32, image_height=32)
    envs = make_env(config, n_envs=1)
    try:
        observation, _ = envs[next(iter(envs))][0].reset(seed=0)
        observation = preprocess_observation(observation)
    finally:
        close_envs(envs)
    images = [key for key in observation if "image" in key]
    assert sorted(images) == ["observation.images.front", "observation.images.wrist"]
    for key in images:
        assert observation[key].dtype == torch.float32
        assert 0.0 <= observation[key].min() and observation[key].max() <= 1.0


def test_dataset_factory_applies_the_policys_delta_timestamps(pick_recording):
    train = TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=RECORDING_REPO_ID, root=str(pick_recording)),
        policy=make_policy_config("kadp", device="cpu", push_to_hub=False),
    )
    train.validate()
    sample = make_dataset(train)[0]
    config = train.policy
    assert sample[OBS_STATE].shape == (config.n_obs_steps, 8)
    assert sample[POINTCLOUD_KEY].shape == (config.n_obs_steps, 128, 3)
    assert sample[ACTION].shape == (config.horizon, 8)
