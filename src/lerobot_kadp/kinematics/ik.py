"""Whole-body inverse kinematics from node targets to joints, solved with mink.

The problem is the paper's F_ik: minimise sum_i lambda_i ||FK_i(q) - p_i||^2 subject to
the joint limits. mink linearises it around the current q and solves one QP per
iteration (a Levenberg-Marquardt step that respects the limits), which we repeat until
the mean node error is below a tolerance, the step stalls, or an iteration cap.

All nodes form ONE mink task (:class:`NodePositionTask`): stacking their position
errors and Jacobians once per iteration is what makes this several times cheaper than
one FrameTask per node.

Warm-started targets (a policy's chunks, every environment's at once) take the same QP
step for the whole batch in one go (:mod:`lerobot_kadp.kinematics.batched_descent`); cold
solves, with their closed-form seed and restarts, run through mink one target at a time.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from lerobot_kadp.kinematics.batched_descent import BatchedNodeDescent, DescentSettings
from lerobot_kadp.kinematics.model import KinematicModel
from lerobot_kadp.kinematics.seeding import SequentialAxisSeed


@dataclass(frozen=True)
class IKOptions:
    """Settings of the node IK.

    Args:
        tolerance: stop once the mean node error is below this (metres).
        max_iterations: cap on mink iterations per start.
        stall_tolerance: stop once an iteration improves the mean node error by less than
            this fraction: a local minimum, or the closest the arm gets to an
            unreachable target.
        lm_damping: mink's Levenberg-Marquardt scale; large errors get damped steps,
            which keeps unreachable targets from throwing the arm around.
        damping: constant Tikhonov damping of every step.
        restart_residual: a cold solve whose closed-form seed ends above this mean node
            error (metres) is tried again from home and from random starts, and the best
            answer is kept. Warm starts are trusted (they are the policy's hot path),
            unless ``restart_warm`` is set.
        random_restarts: number of extra, deterministic random starts for cold solves.
        restart_warm: also restart warm solves that end above ``restart_residual``.
        solver: QP solver name, as qpsolvers knows it.
    """

    tolerance: float = 1e-5
    max_iterations: int = 50
    stall_tolerance: float = 1e-3
    lm_damping: float = 0.1
    damping: float = 1e-9
    restart_residual: float = 1e-3
    random_restarts: int = 4
    restart_warm: bool = False
    solver: str = "daqp"


@dataclass(frozen=True)
class IKResult:
    """Answer of :meth:`NodeIK.solve`; arrays keep the targets' leading dimensions.

    Attributes:
        q: joints (..., num_joints), always finite and inside the limits.
        residual: mean node distance FK(q) to target, metres (...,).
        iterations: mink iterations spent, all starts included (...,).
    """

    q: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray


class NodePositionTask(mink.Task):
    """All node positions as one mink task, each node weighted by its lambda.

    The error is FK(q) - p stacked over nodes (3 rows each) and the Jacobian the
    stacked site position Jacobians, so one task costs one pass over the nodes.
    """

    def __init__(self, model: mujoco.MjModel, site_ids: np.ndarray, weights: np.ndarray, lm_damping: float):
        super().__init__(cost=np.repeat(np.sqrt(weights), 3), gain=1.0, lm_damping=lm_damping)
        self._site_ids = site_ids
        self._jacobian = np.zeros((3 * len(site_ids), model.nv))
        self.target = np.zeros((len(site_ids), 3))
        self.pinned_joint: int | None = None
        """A joint the task may not move: its Jacobian column is zeroed, so the QP leaves it be.
        Set for the length of one solve by :meth:`pinning`."""

    @contextmanager
    def pinning(self, joint: int | None) -> Iterator[None]:
        """Hold ``joint`` (None: none) still for the solves inside the ``with`` block."""
        self.pinned_joint = joint
        try:
            yield
        finally:
            self.pinned_joint = None

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return (configuration.data.site_xpos[self._site_ids] - self.target).ravel()

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        for k, site_id in enumerate(self._site_ids):
            mujoco.mj_jacSite(
                configuration.model, configuration.data, self._jacobian[3 * k : 3 * k + 3], None, int(site_id)
            )
        if self.pinned_joint is not None:
            self._jacobian[:, self.pinned_joint] = 0.0
        return self._jacobian


class JointBoxLimit(mink.Limit):
    """mink's configuration limit for an arm whose joints are all limited hinges or slides.

    For such joints the tangent space is the joint space itself, so the limit rows are
    ``q_min - q <= dq <= q_max - q`` with a constant G; ``mink.ConfigurationLimit`` builds
    the same rows through MuJoCo's general ``mj_differentiatePos`` on every call, which
    costs about a fifth of an IK iteration of a 7-joint arm.
    """

    def __init__(self, model: mujoco.MjModel, gain: float = 1.0) -> None:
        if not self.applies_to(model):
            raise ValueError("JointBoxLimit needs a model whose joints are all limited hinges or slides")
        self.lower = model.jnt_range[:, 0].copy()
        self.upper = model.jnt_range[:, 1].copy()
        self.gain = gain
        identity = np.eye(model.nv)
        self._G = np.vstack([identity, -identity])

    @staticmethod
    def applies_to(model: mujoco.MjModel) -> bool:
        simple = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        return (
            model.njnt == model.nq == model.nv
            and all(int(kind) in simple for kind in model.jnt_type)
            and bool(np.all(model.jnt_limited))
        )

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        del dt  # position limits do not depend on the step length
        q = configuration.q
        return mink.Constraint(G=self._G, h=self.gain * np.concatenate([self.upper - q, q - self.lower]))


class NodeIK:
    """Node IK for one kinematic model; not thread-safe (it owns one MjData)."""

    def __init__(
        self,
        kinematic_model: KinematicModel,
        home: np.ndarray,
        node_weights: np.ndarray | None = None,
        options: IKOptions | None = None,
    ) -> None:
        self.options = options or IKOptions()
        self._model = kinematic_model.model
        self._site_ids = kinematic_model.node_site_ids
        self.num_nodes = len(self._site_ids)
        self.num_joints = self._model.nq
        self.lower = kinematic_model.lower
        self.upper = kinematic_model.upper
        self.home = np.clip(np.asarray(home, dtype=np.float64), self.lower, self.upper)
        weights = np.ones(self.num_nodes) if node_weights is None else np.asarray(node_weights, dtype=float)
        if weights.shape != (self.num_nodes,) or not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise ValueError(f"node_weights must be {self.num_nodes} finite values >= 0, got {node_weights!r}")
        if not np.any(weights > 0):
            raise ValueError("node_weights must give at least one node a positive weight")
        self.node_weights = weights
        self._configuration = mink.Configuration(self._model)
        self._task = NodePositionTask(self._model, self._site_ids, weights, self.options.lm_damping)
        box = JointBoxLimit.applies_to(self._model)
        self._limits = [JointBoxLimit(self._model) if box else mink.ConfigurationLimit(self._model, gain=1.0)]
        self._batched = BatchedNodeDescent(
            self._model, self._site_ids, weights, self.lower, self.upper,
            DescentSettings(self.options.tolerance, self.options.stall_tolerance, self.options.lm_damping,
                            self.options.damping),
        ) if box else None
        self.batched_warm_starts = self._batched is not None
        """Warm-started targets take the batched step (True) or go through mink one at a time
        (False: the reference path, for A/B checks); always False for arms with non-box joints."""
        self._seed = SequentialAxisSeed(self._model, self._site_ids)
        rng = np.random.default_rng(0)
        self._random_starts = rng.uniform(self.lower, self.upper, size=(self.options.random_restarts, self.num_joints))

    # ------------------------------------------------------------------ validation
    def _validate(
        self, nodes: np.ndarray, q_init: np.ndarray | None, chain: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        expected = f"(..., {self.num_nodes}, 3)"
        nodes = np.asarray(nodes, dtype=np.float64)
        if nodes.ndim < 2 or nodes.shape[-2:] != (self.num_nodes, 3):
            raise ValueError(f"IK targets must have shape {expected}, got {nodes.shape}")
        if not np.all(np.isfinite(nodes)):
            raise ValueError(f"IK targets of shape {expected} must be finite; got NaN or inf")
        if q_init is None:
            return nodes, None
        q_init = np.asarray(q_init, dtype=np.float64)
        leading = nodes.shape[:-2]
        if chain and len(leading) > 0 and q_init.shape[:-1] != leading:
            # A chained solve starts each chunk from one configuration: (..., J) per chunk.
            q_init = np.expand_dims(q_init, axis=-2)
        if q_init.shape[-1:] != (self.num_joints,):
            raise ValueError(
                f"q_init must have shape (..., {self.num_joints}) matching targets {leading}, got {q_init.shape}"
            )
        try:
            q_init = np.broadcast_to(q_init, (*leading, self.num_joints))
        except ValueError:
            raise ValueError(
                f"q_init of shape {q_init.shape} does not broadcast to the targets' leading dims {leading}"
            ) from None
        if not np.all(np.isfinite(q_init)):
            raise ValueError(f"q_init of shape (..., {self.num_joints}) must be finite; got NaN or inf")
        return nodes, q_init

    # ------------------------------------------------------------------ solving
    def solve(
        self,
        nodes: np.ndarray,
        q_init: np.ndarray | None = None,
        chain: bool = False,
        pinned_joint: int | None = None,
        pinned_values: np.ndarray | None = None,
        max_iterations: int | None = None,
    ) -> IKResult:
        """Solve every target in a batch ``(..., num_nodes, 3)``.

        Args:
            nodes: node targets in the base frame, metres.
            q_init: warm start, shape ``(..., num_joints)`` or broadcastable to it; None
                means a cold start from the closed-form seed (and restarts). With
                ``chain``, one configuration per chunk, ``(..., num_joints)`` without the
                time axis, is enough.
            chain: treat the last leading axis as time (an action chunk): frame t starts
                from the answer of frame t-1, frame 0 from ``q_init``.
            pinned_joint / pinned_values: hold joint ``pinned_joint`` at ``pinned_values``
                (radians, shape ``(...)``, clipped to its limits) and solve for the
                others: the redundant joint of the ERJ action space.
            max_iterations: this call's cap on mink iterations per start, instead of
                the options' (a cheap, approximate solve where precision buys nothing).
        """
        nodes, q_init = self._validate(nodes, q_init, chain)
        leading = nodes.shape[:-2]
        if chain and len(leading) == 0:
            raise ValueError(f"chain=True needs targets of shape (..., T, {self.num_nodes}, 3)")
        flat_pins = self._validate_pins(pinned_joint, pinned_values, leading)
        flat_nodes = nodes.reshape(-1, self.num_nodes, 3)
        flat_init = None if q_init is None else q_init.reshape(-1, self.num_joints)
        q = np.empty((len(flat_nodes), self.num_joints))
        residual = np.empty(len(flat_nodes))
        iterations = np.empty(len(flat_nodes), dtype=np.int64)
        horizon = leading[-1] if chain else 1
        if max_iterations is not None and max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
        cap = max_iterations or self.options.max_iterations
        with self._task.pinning(pinned_joint):
            if flat_init is not None and self._batched is not None and self.batched_warm_starts:
                q, residual, iterations = self._solve_warm_batch(
                    flat_nodes, flat_init, horizon if chain else None, pinned_joint, flat_pins, cap
                )
            else:
                for i, target in enumerate(flat_nodes):
                    if chain and i % horizon != 0:
                        start = q[i - 1]
                    else:
                        start = None if flat_init is None else flat_init[i]
                    pin = None if flat_pins is None else (pinned_joint, flat_pins[i])
                    q[i], residual[i], iterations[i] = self.solve_one(target, start, cap, pin)
        return IKResult(
            q=q.reshape(*leading, self.num_joints),
            residual=residual.reshape(leading),
            iterations=iterations.reshape(leading),
        )

    def _solve_warm_batch(
        self,
        targets: np.ndarray,
        q_init: np.ndarray,
        horizon: int | None,
        pinned_joint: int | None,
        pins: np.ndarray | None,
        cap: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every warm-started target at once: (M, K, 3) targets, (M, J) starts, ``cap`` iterations each.

        With ``horizon`` (a chain), frame t of every chunk starts from frame t-1's answer,
        so the batch runs frame by frame, all chunks together; otherwise in one go.
        Targets that end above ``restart_residual`` are retried cold when ``restart_warm``.
        """
        starts = np.clip(q_init, self.lower, self.upper)
        if pins is not None:
            starts[:, pinned_joint] = pins
        if horizon is None:
            q, residual, iterations = self._batched.descend(targets, starts, cap, pinned_joint)
        else:
            q, residual = np.empty_like(starts), np.empty(len(targets))
            iterations = np.empty(len(targets), dtype=np.int64)
            for frame in range(horizon):
                rows = np.arange(frame, len(targets), horizon)
                if frame == 0:
                    frame_starts = starts[rows]
                else:
                    frame_starts = q[rows - 1]
                    if pins is not None:
                        frame_starts[:, pinned_joint] = pins[rows]
                q[rows], residual[rows], iterations[rows] = self._batched.descend(
                    targets[rows], frame_starts, cap, pinned_joint
                )
        if self.options.restart_warm:
            for i in np.flatnonzero(residual > self.options.restart_residual):
                self._task.target[:] = targets[i]
                pin = None if pins is None else (pinned_joint, pins[i])
                for start in self._cold_starts(targets[i]):
                    candidate, candidate_residual, used = self._descend(start, cap, pin)
                    iterations[i] += used
                    if candidate_residual < residual[i]:
                        q[i], residual[i] = candidate, candidate_residual
                    if residual[i] <= self.options.restart_residual:
                        break
        return q, residual, iterations

    def solve_one(
        self,
        target: np.ndarray,
        q_init: np.ndarray | None = None,
        cap: int | None = None,
        pin: tuple[int, float] | None = None,
    ) -> tuple[np.ndarray, float, int]:
        """One already-validated target ``(num_nodes, 3)``: (q, residual, iterations).

        ``cap``: mink iterations per start (None: the options'); ``pin``: (joint, value)
        that every start takes, for a solve inside :meth:`NodePositionTask.pinning` of that joint.
        """
        cap = cap or self.options.max_iterations
        self._task.target[:] = target
        if q_init is not None:
            best_q, best_residual, spent = self._descend(np.clip(q_init, self.lower, self.upper), cap, pin)
            if not self.options.restart_warm or best_residual <= self.options.restart_residual:
                return best_q, best_residual, spent
        else:
            best_q, best_residual, spent = None, np.inf, 0
        for start in self._cold_starts(target):
            q, residual, used = self._descend(start, cap, pin)
            spent += used
            if residual < best_residual:
                best_q, best_residual = q, residual
            if best_residual <= self.options.restart_residual:
                break
        return best_q, best_residual, spent

    def _cold_starts(self, target: np.ndarray):
        yield self._seed(target, self.node_weights, self.home)
        yield self.home
        yield from self._random_starts

    def _validate_pins(
        self, pinned_joint: int | None, pinned_values: np.ndarray | None, leading: tuple[int, ...]
    ) -> np.ndarray | None:
        """Pinned values, flat and clipped to the joint's limits, or None when nothing is pinned."""
        if pinned_joint is None:
            if pinned_values is not None:
                raise ValueError("pinned_values given without pinned_joint")
            return None
        if not 0 <= pinned_joint < self.num_joints:
            raise ValueError(f"pinned_joint must be in [0, {self.num_joints}), got {pinned_joint}")
        if pinned_values is None:
            raise ValueError(f"pinned_joint={pinned_joint} needs pinned_values of shape {leading}")
        values = np.asarray(pinned_values, dtype=np.float64)
        if values.shape != leading or not np.all(np.isfinite(values)):
            raise ValueError(f"pinned_values must be finite with shape {leading}, got {values.shape}")
        return np.clip(values, self.lower[pinned_joint], self.upper[pinned_joint]).reshape(-1)

    def _descend(self, q0: np.ndarray, cap: int, pin: tuple[int, float] | None) -> tuple[np.ndarray, float, int]:
        """Iterate mink from ``q0`` (joint ``pin[0]`` set to ``pin[1]``), at most ``cap`` times;
        returns the best feasible point met, its residual and the iterations spent."""
        options = self.options
        configuration = self._configuration
        if pin is not None:
            q0 = q0.copy()
            q0[pin[0]] = pin[1]
        configuration.update(q0)
        residual = self._residual()
        best_q, best_residual = configuration.q.copy(), residual
        iteration = 0
        while residual > options.tolerance and iteration < cap:
            try:
                step = mink.solve_ik(
                    configuration,
                    [self._task],
                    dt=1.0,
                    solver=options.solver,
                    damping=options.damping,
                    limits=self._limits,
                )
            except mink.NoSolutionFound:
                break
            iteration += 1
            if not np.all(np.isfinite(step)):
                break
            q = np.clip(configuration.q + step, self.lower, self.upper)
            configuration.update(q)
            previous, residual = residual, self._residual()
            if residual < best_residual:
                best_q, best_residual = q, residual
            if previous - residual < options.stall_tolerance * previous:
                break
        return best_q, best_residual, iteration

    def _residual(self) -> float:
        errors = self._configuration.data.site_xpos[self._site_ids] - self._task.target
        return float(np.sqrt(np.einsum("ij,ij->i", errors, errors)).mean())
