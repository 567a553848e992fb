"""The batched warm-started IK: the same QP step and answers as mink, target by target."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
import torch

from lerobot_kadp.kinematics import load_robot
from lerobot_kadp.kinematics.batched_descent import solve_box_qp


def nodes_of(robot, q: np.ndarray) -> np.ndarray:
    return robot.fk(torch.as_tensor(q, dtype=torch.float64)).numpy()


def random_box_qps(count: int, size: int, seed: int):
    rng = np.random.default_rng(seed)
    factors = rng.normal(size=(count, size + 2, size))
    hessian = np.einsum("nki,nkj->nij", factors, factors) + 1e-3 * np.eye(size)
    linear = rng.normal(scale=3.0, size=(count, size))
    lower = -rng.uniform(0.0, 1.0, size=(count, size))
    upper = rng.uniform(0.0, 1.0, size=(count, size))
    return hessian, linear, lower, upper


def test_box_qp_matches_a_qp_solver_with_bounds_active():
    hessian, linear, lower, upper = random_box_qps(200, 7, seed=0)
    ours = solve_box_qp(hessian, linear, lower, upper)
    active = 0
    for i in range(len(ours)):
        reference = qpsolvers.solve_qp(hessian[i], linear[i], lb=lower[i], ub=upper[i], solver="daqp")
        np.testing.assert_allclose(ours[i], reference, atol=1e-7)
        active += int(np.any(np.isclose(reference, lower[i]) | np.isclose(reference, upper[i])))
    assert active > 150  # the test exercises the active set, not only interior optima


def test_box_qp_interior_optimum_is_the_newton_step():
    hessian, linear, _, _ = random_box_qps(20, 7, seed=1)
    wide = np.full((20, 7), 1e9)
    np.testing.assert_allclose(
        solve_box_qp(hessian, linear, -wide, wide), -np.linalg.solve(hessian, linear[..., None])[..., 0], rtol=1e-9
    )


def _mink_one_by_one(robot, targets, starts, pinned_joint=None, pins=None):
    solver = robot.ik_solver
    q, residual = np.empty_like(starts), np.empty(len(targets))
    with solver._task.pinning(pinned_joint):
        for i, (target, start) in enumerate(zip(targets, starts)):
            pin = None if pins is None else (pinned_joint, pins[i])
            q[i], residual[i], _ = solver.solve_one(target, start, pin=pin)
    return q, residual


def _warm_problems(robot, count: int, seed: int):
    """Warm starts with goals nearby, a third of them pushed past the limits (unreachable)."""
    rng = np.random.default_rng(seed)
    starts = robot.random_configurations(count, margin=0.02, seed=seed)
    goals = starts + rng.normal(0, 0.08, starts.shape)
    goals[: count // 3] += np.sign(goals[: count // 3] - robot.home) * 0.5
    return nodes_of(robot, goals) + rng.normal(0, 0.002, (count, robot.num_nodes, 3)), starts


@pytest.mark.parametrize("nodes", ["node8", "node5"])
def test_warm_batch_gives_minks_answers(nodes):
    robot = load_robot("panda", nodes)
    targets, starts = _warm_problems(robot, 60, seed=3)
    batched = robot.ik(targets, q_init=starts)
    q_mink, residual_mink = _mink_one_by_one(robot, targets, starts)
    assert np.all(batched.q >= robot.lower) and np.all(batched.q <= robot.upper)
    np.testing.assert_allclose(batched.residual, residual_mink, atol=1e-6)
    assert np.median(np.abs(batched.q - q_mink).max(axis=-1)) < 1e-6


def test_a_target_gets_the_same_answer_alone_or_in_a_batch(panda):
    targets, starts = _warm_problems(panda, 24, seed=4)
    together = panda.ik(targets, q_init=starts)
    for i in (0, 7, 23):
        alone = panda.ik(targets[i : i + 1], q_init=starts[i : i + 1])
        np.testing.assert_allclose(alone.q[0], together.q[i], atol=1e-10)
        assert alone.iterations[0] == together.iterations[i]


def test_chained_batch_equals_chunks_solved_one_by_one(panda):
    targets, starts = _warm_problems(panda, 4 * 6, seed=5)
    chunks = targets.reshape(4, 6, panda.num_nodes, 3)
    together = panda.ik(chunks, q_init=starts[:4], chain=True)
    for b in range(4):
        alone = panda.ik(chunks[b], q_init=starts[b], chain=True)
        np.testing.assert_allclose(alone.q, together.q[b], atol=1e-10)
    # Frame t starts from frame t-1's answer: mink, frame by frame, agrees.
    q_prev = starts[0]
    for t in range(6):
        q_mink, _ = _mink_one_by_one(panda, chunks[0, t : t + 1], q_prev[None])
        np.testing.assert_allclose(together.q[0, t], q_mink[0], atol=1e-5)
        q_prev = together.q[0, t]


def test_pinned_joint_holds_in_the_batch(panda):
    targets, starts = _warm_problems(panda, 12, seed=6)
    pins = np.linspace(panda.lower[2], panda.upper[2], 12)
    result = panda.ik(targets, q_init=starts, pinned_joint=2, pinned_values=pins)
    np.testing.assert_allclose(result.q[:, 2], pins, atol=1e-12)
    q_mink, residual_mink = _mink_one_by_one(panda, targets, starts, pinned_joint=2, pins=pins)
    np.testing.assert_allclose(result.residual, residual_mink, atol=1e-6)
