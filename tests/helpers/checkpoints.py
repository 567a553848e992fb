"""A tiny untrained KADP checkpoint, saved as lerobot-train saves one."""

from __future__ import annotations

from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.policy.modeling_kadp import KADPPolicy
from lerobot_kadp.policy.processor_kadp import make_kadp_pre_post_processors

TINY_CHECKPOINT_POINTS = 64
"""Points of ``observation.pointcloud`` the tiny checkpoint reads."""


def save_tiny_checkpoint(folder: Path, num_points: int = TINY_CHECKPOINT_POINTS) -> Path:
    """Save a small Panda point-cloud KADP policy (weights, config, both pipelines) in ``folder``,
    reading clouds of ``num_points``.

    Untrained: the tests that use it check plumbing and the safety of what reaches a robot,
    not skill; it is made in-process, since a 2-step lerobot-train run costs a minute.
    """
    config = KADPConfig(
        device="cpu", down_dims=(32, 64), encoder_out_dim=32,
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (8,)),
                        POINTCLOUD_KEY: PolicyFeature(FeatureType.ENV, (num_points, 3))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (8,))},
    )
    torch.manual_seed(0)
    KADPPolicy(config).save_pretrained(folder)
    for pipeline in make_kadp_pre_post_processors(config):
        pipeline.save_pretrained(folder)
    return folder
