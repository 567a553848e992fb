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
        point and channel. The layers and their weights are those of ``per_point``, so
        checkpoints load unchanged.

        When a gradient is wanted (training), only the winning points are run with autograd:
        see :meth:`_pooled_through_winners`. Same values; the same gradients up to the order
        of float sums.
        """
        if points.shape[-1] != 3:
            raise ValueError(f"point clouds must have shape (..., P, 3), got {tuple(points.shape)}")
        wants_gradient = torch.is_grad_enabled() and (
            points.requires_grad or any(p.requires_grad for p in self.per_point.parameters())
        )
        pooled = self._pooled_through_winners(points) if wants_gradient else self._point_features(points).max(dim=-2).values
        return self.project(self.per_point[-1](pooled))

    def _point_features(self, points: torch.Tensor) -> torch.Tensor:
        """(..., P, 3) -> (..., P, C): the per-point MLP without its last ReLU."""
        *features, _last_relu = self.per_point
        for layer in features:
            points = layer(points)
        return points

    def _pooled_through_winners(self, points: torch.Tensor) -> torch.Tensor:
        """(..., P, 3) -> (..., C): the max-pool of :meth:`_point_features`, differentiable.

        The max-pool's gradient reaches one point per channel, and the per-point MLP treats
        each point on its own, so only the points that win some channel take part in the
        backward pass (on trained PushButtonElbow-v0 clouds, 57 of 256). Every point is run
        once without autograd to find the winners; the distinct winners of each cloud (padded
        by repeats to the largest count in the batch) are run again with autograd, and each
        channel reads its winner's row. The forward values are the pooled maxima; the
        activations kept for the backward are those of the winners only.
        """
        *lead, count, _ = points.shape
        clouds = points.reshape(-1, count, 3)
        with torch.no_grad():
            # (N, C): the point each channel pools. ``max`` with indices, not ``argmax``: over the
            # point axis (not the contiguous one) PyTorch's CPU argmax measured about 2x slower.
            winners = self._point_features(clouds).max(dim=-2).indices
            ordered = winners.sort(dim=-1).values
            first = torch.ones_like(ordered, dtype=torch.bool)
            first[:, 1:] = ordered[:, 1:] != ordered[:, :-1]
            distinct_count = int(first.sum(dim=-1).max())
            # Each cloud's distinct winners first (stable), then repeats of its own winners as padding.
            keep = torch.argsort((~first).to(torch.uint8), dim=-1, stable=True)[:, :distinct_count]
            distinct = torch.gather(ordered, 1, keep)  # (N, K)
            row_of_point = torch.zeros(clouds.shape[:2], dtype=torch.long, device=points.device)
            slots = torch.arange(distinct_count, device=points.device).expand_as(distinct)
            row_of_point.scatter_(1, distinct, slots)  # a repeated point maps to one of its equal rows
            row_of_channel = torch.gather(row_of_point, 1, winners)  # (N, C)
        winning_points = torch.gather(clouds, 1, distinct[..., None].expand(-1, -1, 3))
        features = self._point_features(winning_points)  # (N, K, C), with autograd
        pooled = torch.gather(features, 1, row_of_channel[:, None, :]).squeeze(1)
        return pooled.reshape(*lead, pooled.shape[-1])
