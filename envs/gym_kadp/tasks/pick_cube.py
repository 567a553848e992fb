"""PickCube-v0: lift a cube placed anywhere in a 20 cm x 20 cm square.

Randomisation: the cube's centre is uniform in x in [0.4, 0.6], y in [-0.1, 0.1] (metres,
robot base frame), yaw 0. With ``placement`` set to ``demo5``, ``demo13`` or ``eval25``
(the paper's spatial-generalisation protocol), the episode with seed i puts the cube at
position i (modulo the set) of :func:`paper_placements` instead. Success: the cube's
bottom is at least 5 cm above the table while both fingers touch it (lifted and held,
not pushed or tossed).
"""

from __future__ import annotations

import mujoco
import numpy as np

from gym_kadp.base import PandaTaskEnv
from gym_kadp.tasks.cube_lift import CubeLiftTask

CUBE_HALF_SIZE = 0.02
WORKSPACE_CENTER = np.array([0.5, 0.0])
WORKSPACE_HALF_WIDTH = 0.1
LIFT_HEIGHT = 0.05


class PickCubeEnv(CubeLiftTask, PandaTaskEnv):
    task_description = "Pick up the red cube and lift it."
    max_episode_steps = 100
    cube_half_size = CUBE_HALF_SIZE
    lift_height = LIFT_HEIGHT
    cube_holding_bodies = ("panda0_leftfinger", "panda0_rightfinger")

    def __init__(self, placement: str | None = None, **kwargs) -> None:
        self.placements = None if placement is None else paper_placements(placement)
        self.placement = placement
        super().__init__(**kwargs)

    def _build_task(self, spec: mujoco.MjSpec) -> None:
        self._add_cube(spec, (0.5, 0.0), mass=0.05, friction=[1.5, 0.01, 0.001])

    def _randomize(self, rng: np.random.Generator) -> None:
        offset = rng.uniform(-WORKSPACE_HALF_WIDTH, WORKSPACE_HALF_WIDTH, size=2)
        xy = WORKSPACE_CENTER + offset
        if self.placements is not None:
            xy = self.placements[(self.episode_seed or 0) % len(self.placements)]
        self._place_cube(xy)


def placement_grid(points_per_side: int) -> np.ndarray:
    """Evenly spaced cube positions over the square, ``(points_per_side**2, 2)``."""
    axis = np.linspace(-WORKSPACE_HALF_WIDTH, WORKSPACE_HALF_WIDTH, points_per_side)
    xx, yy = np.meshgrid(axis, axis, indexing="ij")
    return WORKSPACE_CENTER + np.stack([xx.ravel(), yy.ravel()], axis=1)


def paper_placements(mode: str) -> np.ndarray:
    """Cube positions of the paper's spatial-generalisation protocol.

    ``demo5``: centre and corners; ``demo13``: centre, corners, edge midpoints and the
    midpoints between centre and corners; ``eval25``: a 5 x 5 evaluation grid.
    """
    h = WORKSPACE_HALF_WIDTH
    corners = [(-h, -h), (-h, h), (h, -h), (h, h)]
    if mode == "demo5":
        offsets = [(0.0, 0.0), *corners]
    elif mode == "demo13":
        edges = [(-h, 0.0), (h, 0.0), (0.0, -h), (0.0, h)]
        inner = [(x / 2, y / 2) for x, y in corners]
        offsets = [(0.0, 0.0), *corners, *edges, *inner]
    elif mode == "eval25":
        return placement_grid(5)
    else:
        raise ValueError(f"Unknown placement mode {mode!r}; known: demo5, demo13, eval25")
    return WORKSPACE_CENTER + np.asarray(offsets)
