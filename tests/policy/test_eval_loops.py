"""KADP in LeRobot's own evaluation loop (``lerobot_eval.rollout``): episodes do not leak."""

from __future__ import annotations

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.processor import PolicyProcessorPipeline
from lerobot.scripts.lerobot_eval import rollout

from lerobot_kadp.policy.configuration_kadp import POINTCLOUD_KEY, KADPConfig
from lerobot_kadp.envs.configs import KADPEnvConfig
from lerobot_kadp.policy.modeling_kadp import KADPPolicy
from lerobot_kadp.policy.processor_kadp import make_kadp_pre_post_processors

NUM_POINTS = 64


def _fresh(checkpoint) -> tuple[KADPPolicy, PolicyProcessorPipeline, PolicyProcessorPipeline]:
    policy = KADPPolicy.from_pretrained(checkpoint).eval()
    preprocessor, postprocessor = make_kadp_pre_post_processors(policy.config)
    return policy, preprocessor, postprocessor


def _episode(env, policy, preprocessor, postprocessor, seed: int) -> torch.Tensor:
    """One rollout() on ``seed``, the sampling noise seeded the same way each time."""
    torch.manual_seed(1234)
    identity = PolicyProcessorPipeline(steps=[])
    return rollout(env, policy, identity, identity, preprocessor, postprocessor, seeds=[seed])["action"]


def test_second_episode_equals_a_fresh_policy_on_the_same_seed(tmp_path):
    """Nothing the policy or its pipelines remember crosses policy.reset() (all rollout() calls)."""
    torch.manual_seed(0)
    inputs = {
        "observation.state": PolicyFeature(FeatureType.STATE, (8,)),
        POINTCLOUD_KEY: PolicyFeature(FeatureType.STATE, (NUM_POINTS, 3)),
    }
    config = KADPConfig(
        device="cpu", input_features=inputs, output_features={"action": PolicyFeature(FeatureType.ACTION, (8,))},
        down_dims=(32, 64), encoder_out_dim=32,
    )
    KADPPolicy(config).save_pretrained(tmp_path)
    env_config = KADPEnvConfig(task="PickCube-v0", num_points=NUM_POINTS, episode_length=10)
    env = env_config.create_envs(n_envs=1)["kadp"][0]
    try:
        reused = _fresh(tmp_path)
        first = _episode(env, *reused, seed=3)
        second = _episode(env, *reused, seed=4)
        alone = _episode(env, *_fresh(tmp_path), seed=4)
    finally:
        env.close()
    assert second.shape == alone.shape == (1, 10, 8)
    assert not torch.equal(first, second)  # the two episodes differ, so a leak would show
    torch.testing.assert_close(second, alone, rtol=0, atol=0)
