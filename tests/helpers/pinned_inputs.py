"""Tiny policies and fixed inputs for the behaviour pins (``tests/pinned``)."""

from __future__ import annotations

import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_kadp.policy.configuration_kadp import POINTCLOUD_KEY, KADPConfig
from lerobot_kadp.policy.modeling_kadp import KADPPolicy

NUM_POINTS = 32
TINY = dict(encoder_dims=(16, 32), encoder_out_dim=32, down_dims=(16, 32), n_groups=4, traced_inference=False)
VARIANTS: dict[str, dict] = {
    "node": {},
    "node_without_constraints": {"kinematic_constraints": False},
    "joint": {"action_space": "joint"},
    "ee": {"action_space": "ee"},
    "erj": {"action_space": "erj"},
}
"""Every action space, and KADP with and without its kinematic constraints."""


def make_tiny_policy(**overrides) -> KADPPolicy:
    torch.manual_seed(0)
    features = {
        "input_features": {
            "observation.state": PolicyFeature(FeatureType.STATE, (8,)),
            POINTCLOUD_KEY: PolicyFeature(FeatureType.STATE, (NUM_POINTS, 3)),
        },
        "output_features": {"action": PolicyFeature(FeatureType.ACTION, (8,))},
    }
    return KADPPolicy(KADPConfig(device="cpu", **features, **TINY, **overrides))


def fixed_observation(policy: KADPPolicy) -> dict[str, torch.Tensor]:
    """Two arms inside their limits, a cloud in the workspace box; the same on every call."""
    q = torch.tensor([[0.1, -0.6, 0.2, -2.2, 0.1, 1.4, 0.6], [-0.3, 0.2, -0.1, -1.7, 0.3, 1.9, 1.0]])
    state = torch.cat([q, torch.tensor([[0.08], [0.02]])], dim=-1)
    states = torch.stack([state, state + 0.01 * torch.tensor([1, -1, 1, 1, -1, 1, 1, 0.0])], dim=1)
    generator = torch.Generator().manual_seed(2)
    low, high = torch.tensor([-0.4, -0.8, -0.1]), torch.tensor([1.1, 0.8, 1.3])
    cloud = low + (high - low) * torch.rand(2, 2, NUM_POINTS, 3, generator=generator)
    return {"observation.state": states, POINTCLOUD_KEY: cloud}


def fixed_training_batch(policy: KADPPolicy) -> dict[str, torch.Tensor]:
    """The fixed observation and an 8-step action chunk moving away from it."""
    batch = fixed_observation(policy)
    start = batch["observation.state"][:, -1, :7]
    lower = torch.as_tensor(policy.robot.lower, dtype=torch.float32)
    upper = torch.as_tensor(policy.robot.upper, dtype=torch.float32)
    joints = torch.clamp(start[:, None] + torch.linspace(0, 0.1, 8)[None, :, None], lower, upper)
    gripper = torch.tensor([0.0] * 4 + [1.0] * 4).expand(2, 8)[..., None]
    batch["action"] = torch.cat([joints, gripper], dim=-1)
    batch["action_is_pad"] = torch.zeros(2, 8, dtype=torch.bool)
    return batch
