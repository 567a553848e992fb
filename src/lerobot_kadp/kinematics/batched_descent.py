"""Warm-started node IK for many targets at once: mink's QP step, solved for all of them together.

A policy's chunk asks for one IK per action step and per environment, every one
warm-started next to its answer (the joints the arm is at, or the previous denoising
step's answer). One mink call per target builds and solves a small QP in Python, and at
8 environments x 16 steps that per-target overhead, not the arithmetic, is what the IK
costs. This module takes the same step for every target in one go:

    minimise  1/2 dq^T H dq + c^T dq   subject to  lower - q <= dq <= upper - q
    H = J^T W J + (damping + lm_damping * e^T W e) I,   c = J^T W e

which is exactly the QP mink builds for :class:`~lerobot_kadp.kinematics.ik.NodePositionTask`
with a box joint limit (``W``: the node weights, ``e``: stacked node errors, ``J``: the
node Jacobian). The box QP of each target (7 unknowns for a Panda) is solved exactly by
an active-set iteration that runs on the whole batch at once with numpy; MuJoCo computes
the nodes and Jacobians (C calls, a few microseconds per configuration). The stopping
rules per target (tolerance, stall, iteration cap, best point kept) are those of
:meth:`~lerobot_kadp.kinematics.ik.NodeIK._descend`, so a target gets the same answer
whether it is solved alone or in a batch, and the same as mink's up to the QP solver's
precision.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


def solve_box_qp(
    hessian: np.ndarray, linear: np.ndarray, lower: np.ndarray, upper: np.ndarray, tolerance: float = 1e-12
) -> np.ndarray:
    """argmin 1/2 x^T H x + c^T x over lower <= x <= upper, for a batch of problems.

    Args:
        hessian: (N, n, n) symmetric positive definite.
        linear: (N, n).
        lower, upper: (N, n) with lower <= upper.

    A primal active-set iteration, vectorised: every pass solves each problem with its
    active bounds held, then frees the bounds whose multiplier has the wrong sign and
    holds the free variables that left the box. A problem of n unknowns settles in at most
    a few passes; the answer is clipped to the box in any case.
    """
    size = linear.shape[1]
    x = -np.linalg.solve(hessian, linear[..., None])[..., 0]
    at_lower = x < lower - tolerance
    at_upper = x > upper + tolerance
    if not (at_lower.any() or at_upper.any()):
        return np.clip(x, lower, upper)  # the common case: no bound is active
    identity = np.eye(size)
    for _ in range(2 * size + 2):
        held = at_lower | at_upper
        x_held = np.where(at_lower, lower, np.where(at_upper, upper, 0.0))
        # Held rows become x_i = bound; free rows keep H_ff x_f = -c_f - H_fh x_h.
        system = np.where(held[:, :, None] | held[:, None, :], identity, hessian)
        free_rhs = -linear - np.einsum("nij,nj->ni", hessian, x_held)
        x = np.linalg.solve(system, np.where(held, x_held, free_rhs)[..., None])[..., 0]
        gradient = np.einsum("nij,nj->ni", hessian, x) + linear
        release_lower = at_lower & (gradient < -tolerance)
        release_upper = at_upper & (gradient > tolerance)
        hold_lower = ~held & (x < lower - tolerance)
        hold_upper = ~held & (x > upper + tolerance)
        if not (release_lower.any() or release_upper.any() or hold_lower.any() or hold_upper.any()):
            break
        at_lower = (at_lower & ~release_lower) | hold_lower
        at_upper = (at_upper & ~release_upper) | hold_upper
    return np.clip(x, lower, upper)


@dataclass(frozen=True)
class DescentSettings:
    """The part of :class:`~lerobot_kadp.kinematics.ik.IKOptions` the descent uses."""

    tolerance: float
    stall_tolerance: float
    lm_damping: float
    damping: float


class BatchedNodeDescent:
    """Descends many node targets from their warm starts at once; not thread-safe (one MjData)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        site_ids: np.ndarray,
        weights: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        settings: DescentSettings,
    ) -> None:
        self._model = model
        self._data = mujoco.MjData(model)
        self._site_ids = np.asarray(site_ids)
        self._row_weights = np.repeat(np.asarray(weights, dtype=np.float64), 3)
        self._lower = lower
        self._upper = upper
        self._settings = settings
        self._site_jacobian = np.zeros((3, model.nv))

    def _nodes(self, q: np.ndarray) -> np.ndarray:
        """Nodes (M, K, 3) of configurations (M, nv)."""
        model, data, sites = self._model, self._data, self._site_ids
        nodes = np.empty((len(q), len(sites), 3))
        for index, configuration in enumerate(q):
            data.qpos[:] = configuration
            mujoco.mj_kinematics(model, data)
            nodes[index] = data.site_xpos[sites]
        return nodes

    def _jacobians(self, q: np.ndarray) -> np.ndarray:
        """Stacked node Jacobians (M, 3K, nv) of configurations (M, nv)."""
        model, data, sites = self._model, self._data, self._site_ids
        jacobians = np.empty((len(q), 3 * len(sites), model.nv))
        for index, configuration in enumerate(q):
            data.qpos[:] = configuration
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            for k, site in enumerate(sites):
                mujoco.mj_jacSite(model, data, self._site_jacobian, None, int(site))
                jacobians[index, 3 * k : 3 * k + 3] = self._site_jacobian
        return jacobians

    @staticmethod
    def _mean_distance(nodes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        difference = nodes - targets
        return np.sqrt(np.einsum("mki,mki->mk", difference, difference)).mean(axis=-1)

    def descend(
        self,
        targets: np.ndarray,
        q_start: np.ndarray,
        max_iterations: int,
        pinned_joint: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best joints met, their mean node residual and the iterations spent, per target.

        Args:
            targets: (M, K, 3) node targets, metres.
            q_start: (M, nv) warm starts, inside the limits (a pinned joint already set).
            max_iterations: cap on steps per target.
            pinned_joint: a joint the steps may not move (its Jacobian column is zeroed).
        """
        settings = self._settings
        q = np.array(q_start, dtype=np.float64)
        nodes = self._nodes(q)
        residual = self._mean_distance(nodes, targets)
        best_q, best_residual = q.copy(), residual.copy()
        iterations = np.zeros(len(q), dtype=np.int64)
        running = np.flatnonzero(residual > settings.tolerance) if max_iterations > 0 else np.array([], int)
        identity = np.eye(self._model.nv)
        while running.size:
            q_now = q[running]
            jacobian = self._jacobians(q_now)
            if pinned_joint is not None:
                jacobian[:, :, pinned_joint] = 0.0
            error = (nodes[running] - targets[running]).reshape(len(running), -1)
            weighted_error = self._row_weights * error
            mu = settings.lm_damping * np.einsum("ni,ni->n", weighted_error, error)
            weighted_jacobian = self._row_weights[:, None] * jacobian
            hessian = np.matmul(jacobian.transpose(0, 2, 1), weighted_jacobian)
            hessian += (settings.damping + mu)[:, None, None] * identity
            linear = np.einsum("nik,ni->nk", jacobian, weighted_error)
            step = solve_box_qp(hessian, linear, self._lower - q_now, self._upper - q_now)
            iterations[running] += 1
            finite = np.all(np.isfinite(step), axis=1)
            moved = running[finite] if not finite.all() else running
            q_moved = np.clip(q_now[finite] + step[finite], self._lower, self._upper)
            q[moved] = q_moved
            nodes[moved] = self._nodes(q_moved)
            previous = residual[moved]
            now = self._mean_distance(nodes[moved], targets[moved])
            residual[moved] = now
            improved = now < best_residual[moved]
            best_q[moved[improved]], best_residual[moved[improved]] = q_moved[improved], now[improved]
            keep_going = (
                (now > settings.tolerance)
                & (iterations[moved] < max_iterations)
                & (previous - now >= settings.stall_tolerance * previous)
            )
            running = moved[keep_going]
        return best_q, best_residual, iterations
