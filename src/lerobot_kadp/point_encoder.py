"""A DP3-style point-cloud encoder: a shared per-point MLP, then max-pooling.

DP3 showed that this simple, order-invariant encoder beats heavier point backbones for
policy learning from few demonstrations; its input here is the point cloud in the shared
workspace normalisation, so the features live in the same frame as the nodes.
"""

from __future__ import annotations

import torch
from torch import nn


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
        if points.shape[-1] != 3:
            raise ValueError(f"point clouds must have shape (..., P, 3), got {tuple(points.shape)}")
        return self.project(self.per_point(points).max(dim=-2).values)
