"""Farthest point sampling to a fixed point count: the one rule every cloud of the project follows.

The simulator's ray-cast clouds (``gym_kadp.pointcloud``), clouds rebuilt from depth images
(:mod:`lerobot_kadp.geometry.depth_camera`) and the policy's own thinning of a larger cloud
(:mod:`lerobot_kadp.policy.networks.point_encoder`) all call :func:`farthest_point_indices`,
so a cloud is thinned the same way wherever it is made.
"""

from __future__ import annotations

import fpsample
import numpy as np

DEFAULT_TREE_HEIGHT = 5
"""fpsample's KD-tree height for clouds made from sensors (ray caster, depth cameras)."""


def farthest_point_indices(
    points: np.ndarray, count: int, start_index: int = 0, tree_height: int = DEFAULT_TREE_HEIGHT
) -> np.ndarray:
    """Indices (int64, shape ``(count,)``) of ``count`` of the ``(P, 3)`` ``points``.

    With more than ``count`` points: farthest point sampling (fpsample's bucketed KD-line
    variant) from point ``start_index`` (modulo P); the tree is made shallower for small
    clouds, since fpsample needs ``2**height <= P``. With at most ``count`` points every
    point is taken in order and the list is repeated up to ``count``.

    Raises:
        ValueError: ``points`` is empty or not ``(P, 3)``.
    """
    shape = np.shape(points)
    if len(shape) != 2 or shape[1] != 3 or shape[0] == 0:
        raise ValueError(f"farthest point sampling needs a non-empty (P, 3) array of points, got shape {shape}")
    if shape[0] <= count:
        return np.resize(np.arange(shape[0]), count).astype(np.int64)
    cloud = np.ascontiguousarray(points, dtype=np.float32)
    height = min(tree_height, int(np.log2(shape[0])))
    index = fpsample.bucket_fps_kdline_sampling(cloud, count, h=height, start_idx=start_index % shape[0])
    return np.asarray(index, dtype=np.int64)


def farthest_points(
    points: np.ndarray, count: int, start_index: int = 0, tree_height: int = DEFAULT_TREE_HEIGHT
) -> np.ndarray:
    """Exactly ``count`` of ``points`` as float32 ``(count, 3)``: :func:`farthest_point_indices` applied."""
    return np.asarray(points, dtype=np.float32)[farthest_point_indices(points, count, start_index, tree_height)]
