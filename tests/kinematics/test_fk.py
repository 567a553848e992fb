"""Forward kinematics: exactness against MuJoCo, gradients, batching, devices."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch


def mujoco_nodes(robot, q: np.ndarray) -> np.ndarray:
    model = robot.kinematic_model.model
    data = mujoco.MjData(model)
    out = []
    for row in q:
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        out.append(data.site_xpos[robot.kinematic_model.node_site_ids].copy())
    return np.stack(out)


def test_fk_matches_mujoco_on_random_configurations(panda):
    q = panda.random_configurations(200, seed=0)
    ours = panda.fk(torch.as_tensor(q, dtype=torch.float64)).numpy()
    assert ours.shape == (200, 8, 3)
    np.testing.assert_allclose(ours, mujoco_nodes(panda, q), atol=1e-5, rtol=0)


def test_fk_float32_also_within_1e_5(panda):
    q = panda.random_configurations(100, seed=1)
    ours = panda.fk(torch.as_tensor(q, dtype=torch.float32)).numpy()
    assert np.max(np.abs(ours - mujoco_nodes(panda, q))) < 1e-5


def test_fk_keeps_leading_dimensions(panda):
    q = torch.as_tensor(panda.random_configurations(24, seed=2)).reshape(2, 3, 4, 7)
    nodes = panda.fk(q)
    assert nodes.shape == (2, 3, 4, 8, 3)
    np.testing.assert_allclose(nodes[1, 2, 3].numpy(), panda.fk(q[1, 2, 3]).numpy(), atol=1e-12)
    assert panda.fk(q[0, 0, 0]).shape == (8, 3)


def test_fk_gradients_match_finite_differences(panda):
    q = torch.as_tensor(panda.random_configurations(3, margin=0.1, seed=4), dtype=torch.float64)
    q.requires_grad_(True)
    assert torch.autograd.gradcheck(panda.fk, (q,), eps=1e-6, atol=1e-6)


def test_fk_rejects_wrong_joint_count(panda):
    with pytest.raises(ValueError, match=r"\(\.\.\., 7\)"):
        panda.fk(torch.zeros(3, 6))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_fk_on_cuda_matches_cpu(panda):
    q = torch.as_tensor(panda.random_configurations(64, seed=5))
    np.testing.assert_allclose(panda.fk(q.cuda()).cpu().numpy(), panda.fk(q).numpy(), atol=1e-6)


def test_small_cpu_batches_without_gradient_give_the_differentiable_result(panda):
    """FK of a small no-grad CPU batch runs on MuJoCo; it must be the same map as the autograd path."""
    q = torch.as_tensor(panda.random_configurations(60, seed=3)).reshape(3, 4, 5, 7)
    fast = panda.fk(q)
    tracked = q.clone().requires_grad_(True)
    differentiable = panda.fk(tracked)
    assert fast.shape == (3, 4, 5, 8, 3) and fast.dtype == q.dtype and not fast.requires_grad
    np.testing.assert_allclose(fast.numpy(), differentiable.detach().numpy(), atol=1e-6, rtol=0)
    differentiable.sum().backward()
    assert torch.isfinite(tracked.grad).all() and tracked.grad.abs().sum() > 0
    assert panda.fk(q[0, 0, 0].float()).dtype == torch.float32


def test_fk_rejects_joints_of_the_wrong_size(panda):
    with pytest.raises(ValueError, match=r"\(\.\.\., 7\)"):
        panda.fk(torch.zeros(2, 6))
