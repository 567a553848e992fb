"""Initial guesses for IK without a warm start.

Each node is rigidly attached to the subtree of one joint (the deepest joint above its
body). Walking the chain from the base, once joints before ``j`` are set, the nodes that
joint ``j`` moves last lie on circles around its axis, so the angle that best turns them
onto their targets has a closed form (a weighted 2D Procrustes about the axis). For a
node set that places a node after every joint, off its axis (``node8``), this recovers a
consistent configuration exactly and is the seed that makes cold-start IK find the
global solution; joints without such nodes keep the fallback value.
"""

from __future__ import annotations

import mujoco
import numpy as np


def deepest_joint_of_sites(model: mujoco.MjModel, site_ids: np.ndarray) -> np.ndarray:
    """For each site, the id of the last joint on its path from the world (-1 if none)."""
    owners = np.full(len(site_ids), -1, dtype=np.int64)
    for k, site_id in enumerate(site_ids):
        body = int(model.site_bodyid[site_id])
        while body > 0 and model.body_jntnum[body] == 0:
            body = int(model.body_parentid[body])
        if body > 0:
            owners[k] = int(model.body_jntadr[body] + model.body_jntnum[body] - 1)
    return owners


class SequentialAxisSeed:
    """Closed-form, joint-by-joint configuration guess from node targets (hinge chains)."""

    def __init__(self, model: mujoco.MjModel, site_ids: np.ndarray) -> None:
        self._model = model
        self._data = mujoco.MjData(model)
        self._site_ids = site_ids
        owners = deepest_joint_of_sites(model, site_ids)
        self._nodes_of_joint = [np.flatnonzero(owners == j) for j in range(model.njnt)]
        self._lower = model.jnt_range[:, 0]
        self._upper = model.jnt_range[:, 1]

    @property
    def observed_joints(self) -> np.ndarray:
        """Joints that some node determines; the others keep their fallback value."""
        return np.array([len(nodes) > 0 for nodes in self._nodes_of_joint])

    def __call__(self, targets: np.ndarray, weights: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        model, data = self._model, self._data
        q = fallback.astype(np.float64).copy()
        for joint, nodes in enumerate(self._nodes_of_joint):
            if len(nodes) == 0:
                continue
            q[joint] = 0.0
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            axis = data.xaxis[joint]
            anchor = data.xanchor[joint]
            current = data.site_xpos[self._site_ids[nodes]] - anchor
            wanted = targets[nodes] - anchor
            current -= np.outer(current @ axis, axis)
            wanted -= np.outer(wanted @ axis, axis)
            w = weights[nodes]
            sine = float(np.sum(w * (np.cross(current, wanted) @ axis)))
            cosine = float(np.sum(w * np.einsum("ij,ij->i", current, wanted)))
            angle = np.arctan2(sine, cosine) if (sine or cosine) else fallback[joint]
            q[joint] = self._wrap_into_limits(joint, angle)
        return q

    def _wrap_into_limits(self, joint: int, angle: float) -> float:
        """The turn equivalent to ``angle`` (mod 2*pi) inside the limits, else the nearest limit."""
        lower, upper = self._lower[joint], self._upper[joint]
        for candidate in (angle, angle - 2 * np.pi, angle + 2 * np.pi):
            if lower <= candidate <= upper:
                return float(candidate)
        return float(np.clip(angle, lower, upper))
