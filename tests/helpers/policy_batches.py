"""Small KADP policies and random but valid batches for the policy tests."""

from __future__ import annotations

import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.policy.modeling_kadp import KADPPolicy

NUM_POINTS = 64
BATCH = 2


def features(num_points: int = NUM_POINTS, state_dim: int = 8, with_cloud: bool = True) -> dict:
    inputs = {"observation.state": PolicyFeature(FeatureType.STATE, (state_dim,))}
    if with_cloud:
        inputs[POINTCLOUD_KEY] = PolicyFeature(FeatureType.STATE, (num_points, 3))
    return {"input_features": inputs, "output_features": {"action": PolicyFeature(FeatureType.ACTION, (8,))}}


def make_policy(**overrides) -> KADPPolicy:
    torch.manual_seed(0)
    return KADPPolicy(KADPConfig(device="cpu", **features(), **overrides))


def observation(panda, seed: int = 0) -> dict[str, torch.Tensor]:
    """Random but valid inputs: configurations inside the limits, a random cloud in the box."""
    q = panda.random_configurations(BATCH, margin=0.1, seed=seed)
    gen = torch.Generator().manual_seed(seed)
    state = torch.cat([torch.as_tensor(q, dtype=torch.float32), torch.full((BATCH, 1), 0.08)], dim=-1)
    state = torch.stack([state, state], dim=1)  # (B, T_o=2, 8)
    low, high = torch.tensor([-0.4, -0.8, -0.1]), torch.tensor([1.1, 0.8, 1.3])
    cloud = low + (high - low) * torch.rand(BATCH, 2, NUM_POINTS, 3, generator=gen)
    return {"observation.state": state, POINTCLOUD_KEY: cloud}


def training_batch(panda, seed: int = 0) -> dict[str, torch.Tensor]:
    batch = observation(panda, seed)
    start = batch["observation.state"][:, -1, :7]
    steps = torch.linspace(0, 0.1, 8)[None, :, None]
    lower = torch.as_tensor(panda.lower, dtype=torch.float32)
    upper = torch.as_tensor(panda.upper, dtype=torch.float32)
    joints = torch.clamp(start[:, None] + steps, lower, upper)
    gripper = torch.tensor([0.0] * 4 + [1.0] * 4).expand(BATCH, 8)[..., None]
    batch["action"] = torch.cat([joints, gripper], dim=-1)
    batch["action_is_pad"] = torch.zeros(BATCH, 8, dtype=torch.bool)
    return batch
