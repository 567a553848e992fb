"""A DP3-style point-cloud encoder: a shared per-point MLP, then max-pooling.

DP3 showed that this simple, order-invariant encoder beats heavier point backbones for
policy learning from few demonstrations; its input here is the point cloud in the shared
workspace normalisation, so the features live in the same frame as the nodes.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from lerobot_kadp.geometry.point_sampling import farthest_point_indices


ENCODER_TREE_HEIGHT = 3
"""fpsample's tree height for the policy's own thinning; the checkpoints were trained with it."""


def farthest_point_subsample(points: torch.Tensor, count: int) -> torch.Tensor:
    """(..., P, 3) -> (..., count, 3) by farthest point sampling, starting from point 0.

    Any cloud is thinned evenly over its extent rather than by index, and repeated
    points (gym_kadp pads a scene with fewer hits than ``num_points`` by repeating them)
    are picked only once every distinct point has been. Clouds with at most ``count``
    points pass unchanged.
    """
    if points.shape[-2] <= count:
        return points
    flat = points.detach().reshape(-1, points.shape[-2], 3).cpu().float().numpy()
    indices = np.stack([farthest_point_indices(cloud, count, tree_height=ENCODER_TREE_HEIGHT) for cloud in flat])
    index = torch.as_tensor(indices, dtype=torch.long, device=points.device)
    gathered = torch.gather(points.reshape(-1, points.shape[-2], 3), 1, index[..., None].expand(-1, -1, 3))
    return gathered.reshape(*points.shape[:-2], count, 3)


class PointCloudEncoder(nn.Module):
    """(..., P, 3) points -> (..., out_dim) feature, invariant to point order."""

    def __init__(self, hidden_dims: tuple[int, ...] = (64, 128, 256), out_dim: int = 64) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = 3
        for dim in hidden_dims:
            layers += [nn.Linear(width, dim), nn.LayerNorm(dim), nn.ReLU()]
            width = dim
        self.per_point = nn.Sequential(*layers)
        self.project = nn.Sequential(nn.Linear(width, out_dim), nn.LayerNorm(out_dim))
        self.out_dim = out_dim

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """Max-pool of the per-point MLP, projected.

        The last ReLU runs after the max-pool rather than before: ReLU is non-decreasing, so
        max_p ReLU(y_p) = ReLU(max_p y_p) exactly, and the gradient reaches the same winning
        points; the ReLU and its backward then touch one value per channel instead of one per
        point and channel (the largest tensors of the training step). The layers and their
        weights are those of ``per_point``, so checkpoints load unchanged.
        """
        if points.shape[-1] != 3:
            raise ValueError(f"point clouds must have shape (..., P, 3), got {tuple(points.shape)}")
        *features, last_relu = self.per_point
        per_point = points
        for layer in features:
            per_point = layer(per_point)
        return self.project(last_relu(per_point.max(dim=-2).values))
