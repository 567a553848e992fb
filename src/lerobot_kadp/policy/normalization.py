"""Normalisation maps: one 3D map shared by point cloud and nodes, joints by their limits.

KADP's premise is that observation and action live in one 3D space. Normalising the
point cloud and the nodes with separate per-feature statistics would give them different
coordinates; instead one affine map of the workspace box, with the same scale on every
axis, takes both to roughly [-1, 1].
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


class WorkspaceNormalizer(torch.nn.Module):
    """p -> (p - centre) / scale, with one scale (the box's largest half-extent)."""

    def __init__(self, low: Sequence[float], high: Sequence[float]) -> None:
        super().__init__()
        low_t = torch.as_tensor(low, dtype=torch.float32)
        high_t = torch.as_tensor(high, dtype=torch.float32)
        if low_t.shape != (3,) or high_t.shape != (3,) or not torch.all(high_t > low_t):
            raise ValueError(f"workspace box needs low < high, 3 values each; got low={low}, high={high}")
        self.register_buffer("center", (high_t + low_t) / 2)
        self.register_buffer("scale", ((high_t - low_t) / 2).max())

    def normalize(self, points: torch.Tensor) -> torch.Tensor:
        return (points - self.center.to(points)) / self.scale.to(points)

    def denormalize(self, points: torch.Tensor) -> torch.Tensor:
        return points * self.scale.to(points) + self.center.to(points)


class JointNormalizer(torch.nn.Module):
    """Joint angles to [-1, 1] over their limits, and back."""

    def __init__(self, lower: Sequence[float], upper: Sequence[float]) -> None:
        super().__init__()
        lower_t = torch.as_tensor(lower, dtype=torch.float32)
        upper_t = torch.as_tensor(upper, dtype=torch.float32)
        if lower_t.shape != upper_t.shape or not torch.all(upper_t > lower_t):
            raise ValueError("joint limits need lower < upper, one pair per joint")
        self.register_buffer("center", (upper_t + lower_t) / 2)
        self.register_buffer("half_range", (upper_t - lower_t) / 2)

    def normalize(self, q: torch.Tensor) -> torch.Tensor:
        return (q - self.center.to(q)) / self.half_range.to(q)

    def denormalize(self, u: torch.Tensor) -> torch.Tensor:
        return u * self.half_range.to(u) + self.center.to(u)
