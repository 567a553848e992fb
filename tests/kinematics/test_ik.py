"""Inverse kinematics with mink: accuracy, cold-start uniqueness, safety, errors, batching."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_kadp.kinematics import load_robot


def nodes_of(robot, q: np.ndarray) -> np.ndarray:
    return robot.fk(torch.as_tensor(q, dtype=torch.float64)).numpy()


def inside_limits(robot, q: np.ndarray) -> bool:
    return bool(np.all((q >= robot.lower) & (q <= robot.upper)))


def test_warm_round_trip_on_reachable_targets(panda):
    rng = np.random.default_rng(0)
    start = panda.random_configurations(100, margin=0.05, seed=10)
    goal = np.clip(start + rng.normal(0, 0.05, start.shape), panda.lower, panda.upper)
    result = panda.ik(nodes_of(panda, goal), q_init=start)
    assert result.q.shape == (100, 7) and result.residual.shape == (100,)
    assert np.max(result.residual) < 1e-4
    assert np.max(np.abs(result.q - goal)) < 1e-3
    np.testing.assert_allclose(
        np.linalg.norm(nodes_of(panda, result.q) - nodes_of(panda, goal), axis=-1).mean(-1),
        result.residual,
        atol=2e-7,  # pytorch-kinematics and MuJoCo agree to ~1e-8 m
    )


def test_cold_start_recovers_the_configuration_node8(panda):
    """node8 determines q: without q_init, IK finds the same joints for >= 95%."""
    truth = panda.random_configurations(300, margin=0.05, seed=11)
    result = panda.ik(nodes_of(panda, truth))
    recovered = np.max(np.abs(result.q - truth), axis=-1) < 1e-2
    assert recovered.mean() >= 0.95


def test_limits_and_finiteness_on_unreachable_and_random_targets(panda):
    rng = np.random.default_rng(1)
    unreachable = rng.uniform([-3, -3, -2], [3, 3, 3], size=(60, 8, 3))
    noisy = nodes_of(panda, panda.random_configurations(60, seed=12)) + rng.normal(0, 0.05, (60, 8, 3))
    huge = rng.normal(0, 1e6, size=(10, 8, 3))
    targets = np.concatenate([unreachable, noisy, huge])
    for q_init in (None, panda.random_configurations(len(targets), seed=13)):
        result = panda.ik(targets, q_init=q_init)
        assert np.all(np.isfinite(result.q)) and np.all(np.isfinite(result.residual))
        assert inside_limits(panda, result.q)


def test_warm_start_outside_limits_is_brought_inside(panda):
    target = nodes_of(panda, panda.home)
    result = panda.ik(target, q_init=panda.upper + 1.0)
    assert inside_limits(panda, result.q)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_targets_raise(panda, bad):
    target = nodes_of(panda, panda.home)
    target[3, 1] = bad
    with pytest.raises(ValueError, match=r"\(\.\.\., 8, 3\)"):
        panda.ik(target)


@pytest.mark.parametrize("shape", [(8,), (7, 3), (8, 2), (2, 9, 3)])
def test_wrongly_shaped_targets_raise_naming_the_shape(panda, shape):
    with pytest.raises(ValueError, match=r"\(\.\.\., 8, 3\)"):
        panda.ik(np.zeros(shape))


def test_bad_warm_start_raises(panda):
    target = nodes_of(panda, panda.home)
    with pytest.raises(ValueError, match=r"\(\.\.\., 7\)"):
        panda.ik(target, q_init=np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        panda.ik(target, q_init=np.full(7, np.nan))


def test_batch_keeps_leading_dims_and_equals_loop(panda):
    q = panda.random_configurations(6, margin=0.05, seed=14).reshape(2, 3, 7)
    start = np.clip(q + 0.03, panda.lower, panda.upper)
    batched = panda.ik(nodes_of(panda, q), q_init=start)
    assert batched.q.shape == (2, 3, 7) and batched.residual.shape == (2, 3)
    assert batched.iterations.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            single = panda.ik(nodes_of(panda, q[i, j]), q_init=start[i, j])
            np.testing.assert_array_equal(single.q, batched.q[i, j])
            assert single.residual == batched.residual[i, j]


def test_q_init_broadcasts_over_the_batch(panda):
    q = panda.random_configurations(4, margin=0.3, seed=15)
    goal = np.clip(panda.home + 0.02 * (q - panda.home), panda.lower, panda.upper)
    result = panda.ik(nodes_of(panda, goal), q_init=panda.home)
    assert result.q.shape == (4, 7)
    assert np.max(result.residual) < 1e-4


def test_chain_warm_starts_frame_to_frame(panda):
    start = panda.random_configurations(1, margin=0.1, seed=16)[0]
    trajectory = start + np.linspace(0.0, 0.3, 16)[:, None] * np.ones(7) * 0.1
    trajectory = np.clip(trajectory, panda.lower, panda.upper)
    targets = nodes_of(panda, trajectory)
    chained = panda.ik(targets, q_init=start, chain=True)
    assert chained.q.shape == (16, 7)
    assert np.max(np.abs(chained.q - trajectory)) < 1e-3
    # Frame t of a chained solve is the warm solve from frame t-1's answer.
    again = panda.ik(targets[5], q_init=chained.q[4])
    np.testing.assert_array_equal(again.q, chained.q[5])


def test_node_weights_select_what_ik_tracks():
    robot = load_robot("panda", "node8", node_weights=[1, 1, 1, 1, 1, 1, 0, 0])
    q = robot.random_configurations(1, margin=0.1, seed=17)[0]
    target = nodes_of(robot, q)
    target[6:] += 0.5  # unreachable finger targets, weighted out
    result = robot.ik(target, q_init=np.clip(q + 0.05, robot.lower, robot.upper))
    arm_error = np.linalg.norm(nodes_of(robot, result.q)[:6] - target[:6], axis=-1)
    assert arm_error.max() < 1e-4


def test_invalid_node_weights_raise():
    robot = load_robot("panda", "node8", node_weights=[1.0] * 7)
    with pytest.raises(ValueError, match="8 finite values"):
        robot.ik(np.zeros((8, 3)))


@pytest.mark.parametrize("nodes", ["node5", "node3"])
def test_ablation_node_sets_solve_warm(nodes):
    robot = load_robot("panda", nodes)
    q = robot.random_configurations(20, margin=0.1, seed=18)
    goal = np.clip(q + 0.03, robot.lower, robot.upper)
    result = robot.ik(nodes_of(robot, goal), q_init=q)
    assert result.q.shape == (20, 7)
    assert np.median(result.residual) < 1e-4
    assert inside_limits(robot, result.q)


def test_chain_accepts_one_start_per_chunk(panda):
    start = panda.random_configurations(2, margin=0.1, seed=19)
    trajectory = np.clip(start[:, None, :] + np.linspace(0, 0.05, 4)[None, :, None], panda.lower, panda.upper)
    result = panda.ik(nodes_of(panda, trajectory), q_init=start, chain=True)
    assert result.q.shape == (2, 4, 7)
    assert np.max(np.abs(result.q - trajectory)) < 1e-3


def test_a_call_can_cap_its_iterations_and_the_next_call_is_uncapped(panda):
    start = panda.random_configurations(20, margin=0.1, seed=4)
    goal = np.clip(start + 0.4, panda.lower, panda.upper)  # far enough to need several iterations
    capped = panda.ik(nodes_of(panda, goal), q_init=start, max_iterations=2)
    assert np.all(capped.iterations <= 2) and inside_limits(panda, capped.q)
    full = panda.ik(nodes_of(panda, goal), q_init=start)
    assert full.iterations.max() > 2 and full.residual.mean() < capped.residual.mean()
    with pytest.raises(ValueError, match="max_iterations"):
        panda.ik(nodes_of(panda, goal), q_init=start, max_iterations=0)


def test_joint_box_limit_gives_minks_configuration_limit_rows(panda):
    """The cheaper limit is the same constraint: identical G and h for hinge-only arms."""
    import mink

    from lerobot_kadp.kinematics.ik import JointBoxLimit

    model = panda.kinematic_model.model
    box, reference = JointBoxLimit(model), mink.ConfigurationLimit(model, gain=1.0)
    configuration = mink.Configuration(model)
    for q in panda.random_configurations(20, seed=4):
        configuration.update(q)
        ours, theirs = box.compute_qp_inequalities(configuration, 0.1), reference.compute_qp_inequalities(configuration, 0.1)
        np.testing.assert_allclose(ours.G, theirs.G, atol=0)
        np.testing.assert_allclose(ours.h, theirs.h, atol=1e-12)


def test_joint_box_limit_refuses_a_model_with_other_joints():
    import mujoco

    from lerobot_kadp.kinematics.ik import JointBoxLimit

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    assert not JointBoxLimit.applies_to(model)
    with pytest.raises(ValueError, match="limited hinges or slides"):
        JointBoxLimit(model)
