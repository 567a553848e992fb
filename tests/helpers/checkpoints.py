"""A tiny untrained KADP checkpoint, saved as lerobot-train saves one."""

from __future__ import annotations

from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import OBS_IMAGES

from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.policy.modeling_kadp import KADPPolicy
from lerobot_kadp.policy.processor_kadp import make_kadp_pre_post_processors

TINY_CHECKPOINT_POINTS = 64
"""Points of ``observation.pointcloud`` the tiny checkpoint reads."""


def save_tiny_checkpoint(folder: Path, num_points: int = TINY_CHECKPOINT_POINTS, cameras: tuple[str, ...] = (),
                         image_size: int = 48) -> Path:
    """Save a small Panda point-cloud KADP policy (weights, config, both pipelines) in ``folder``,
    reading clouds of ``num_points``, or, given ``cameras`` (``front``), a camera policy reading
    those cameras' ``image_size`` square frames and no cloud (frames normalised by fixed statistics).

    Untrained: the tests that use it check plumbing and the safety of what reaches a robot,
    not skill; it is made in-process, since a 2-step lerobot-train run costs a minute.
    """
    inputs = {"observation.state": PolicyFeature(FeatureType.STATE, (8,))}
    camera_keys = tuple(f"{OBS_IMAGES}.{name}" for name in cameras)
    if camera_keys:
        inputs.update({key: PolicyFeature(FeatureType.VISUAL, (3, image_size, image_size)) for key in camera_keys})
    else:
        inputs[POINTCLOUD_KEY] = PolicyFeature(FeatureType.ENV, (num_points, 3))
    config = KADPConfig(
        device="cpu", down_dims=(32, 64), encoder_out_dim=32, input_features=inputs,
        output_features={"action": PolicyFeature(FeatureType.ACTION, (8,))},
    )
    torch.manual_seed(0)
    KADPPolicy(config).save_pretrained(folder)
    frame_stats = {"mean": torch.full((3, 1, 1), 0.5), "std": torch.full((3, 1, 1), 0.25)}
    stats = {key: frame_stats for key in camera_keys} or None
    for pipeline in make_kadp_pre_post_processors(config, dataset_stats=stats):
        pipeline.save_pretrained(folder)
    return folder
