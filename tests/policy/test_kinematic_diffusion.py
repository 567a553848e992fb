"""The kinematics-aware forward and reverse processes (Algorithms 1 and 2)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_kadp.policy.kinematic_diffusion import KinematicDiffusion
from lerobot_kadp.policy.normalization import JointNormalizer, WorkspaceNormalizer

WORKSPACE = WorkspaceNormalizer(low=[-0.3, -0.8, -0.1], high=[1.1, 0.8, 1.2])


@pytest.fixture(scope="module")
def trajectory(panda):
    """A smooth 8-step joint trajectory (B=2) and its normalised nodes."""
    start = panda.random_configurations(2, margin=0.2, seed=30)
    steps = np.linspace(0, 0.2, 8)[None, :, None]
    q = np.clip(start[:, None, :] + steps, panda.lower, panda.upper)
    q_t = torch.as_tensor(q, dtype=torch.float32)
    return q_t, WORKSPACE.normalize(panda.fk(q_t))


def test_workspace_map_is_one_isotropic_affine_map():
    points = torch.tensor([[0.4, 0.0, 0.5], [1.1, 0.8, 1.2]])
    normalized = WORKSPACE.normalize(points)
    torch.testing.assert_close(WORKSPACE.denormalize(normalized), points)
    # Same scale on every axis: distances shrink by one factor.
    ratio = torch.linalg.norm(normalized[1] - normalized[0]) / torch.linalg.norm(points[1] - points[0])
    assert ratio.item() == pytest.approx(1 / WORKSPACE.scale.item(), rel=1e-5)


def test_joint_normalizer_maps_limits_to_unit_box(panda):
    joints = JointNormalizer(panda.lower, panda.upper)
    limits = torch.as_tensor(np.stack([panda.lower, panda.upper]), dtype=torch.float32)
    torch.testing.assert_close(joints.normalize(limits), torch.tensor([[-1.0] * 7, [1.0] * 7]))


def test_forward_process_stays_on_the_kinematic_manifold(panda, trajectory):
    """FK(IK(A_k)) is within 1e-4 m of A_k at every noise level, with constraints."""
    q, nodes = trajectory
    process = KinematicDiffusion(panda, WORKSPACE, constrained=True)
    generator = torch.Generator().manual_seed(0)
    for k in (0, 10, 50, 99):
        noise = torch.randn(process.noise_shape(2, 8), generator=generator)
        noisy = process.add_noise(nodes, q, noise, torch.full((2,), k))
        assert noisy.shape == nodes.shape
        metric = WORKSPACE.denormalize(noisy).double().numpy()
        # Warm start inside the limits: noisy joints may leave the box, FK is still defined.
        u_k = process.train_scheduler.add_noise(process.joints.normalize(q), noise, torch.full((2,), k))
        warm = np.clip(process.joints.denormalize(u_k).double().numpy(), panda.lower, panda.upper)
        inside = np.all(np.abs(u_k.numpy()) <= 1.0, axis=-1)
        result = panda.ik(metric, q_init=warm)
        back = panda.fk(torch.as_tensor(result.q)).numpy()
        errors = np.linalg.norm(back - metric, axis=-1).mean(-1)
        assert np.all(errors[inside] < 1e-4)
    clean = process.add_noise(nodes, q, torch.zeros(process.noise_shape(2, 8)), torch.zeros(2, dtype=torch.long))
    assert torch.allclose(clean, nodes, atol=1e-2)  # abar_0 is just below 1


def test_constrained_forward_process_needs_joints(panda, trajectory):
    _, nodes = trajectory
    process = KinematicDiffusion(panda, WORKSPACE, constrained=True)
    with pytest.raises(ValueError, match="clean_joints"):
        process.add_noise(nodes, None, torch.zeros(2, 8, 7), torch.zeros(2, dtype=torch.long))


def test_unconstrained_forward_process_is_plain_node_diffusion(panda, trajectory):
    q, nodes = trajectory
    process = KinematicDiffusion(panda, WORKSPACE, constrained=False)
    noise = torch.randn(process.noise_shape(2, 8), generator=torch.Generator().manual_seed(1))
    assert noise.shape == nodes.shape
    noisy = process.add_noise(nodes, None, noise, torch.full((2,), 99))
    expected = process.train_scheduler.add_noise(nodes, noise, torch.full((2,), 99))
    torch.testing.assert_close(noisy, expected)


def _oracle(target: torch.Tensor):
    """A denoiser that always predicts the same chunk (a perfectly trained network)."""
    return lambda nodes, timesteps: target.expand_as(nodes).clone()


@pytest.mark.parametrize("intermediate_ik_iterations", [None, 1])
def test_sampling_with_constraints_is_feasible_and_reaches_the_target(panda, trajectory, intermediate_ik_iterations):
    """Also with the intermediate IKs capped at one iteration: the last step is solved in full."""
    q, nodes = trajectory
    process = KinematicDiffusion(panda, WORKSPACE, constrained=True, num_inference_steps=10,
                                 intermediate_ik_iterations=intermediate_ik_iterations)
    result = process.sample(_oracle(nodes), current_joints=q[:, 0].double().numpy(), horizon=8,
                            generator=torch.Generator().manual_seed(2))
    assert result.nodes.shape == nodes.shape and result.joints.shape == q.shape
    assert float(result.ik_error.max()) < 1e-4  # near 0: the output is FK of joints
    metric = WORKSPACE.denormalize(result.nodes).double().numpy()
    np.testing.assert_allclose(panda.fk(result.joints.double()).numpy(), metric, atol=2e-4)
    assert np.max(np.abs(result.joints.numpy() - q.numpy())) < 2e-3
    assert np.all((result.joints.numpy() >= panda.lower - 1e-6) & (result.joints.numpy() <= panda.upper + 1e-6))


def test_sampling_without_constraints_reports_the_ik_error(panda, trajectory):
    q, nodes = trajectory
    process = KinematicDiffusion(panda, WORKSPACE, constrained=False, num_inference_steps=10)
    # An infeasible prediction (every node shifted differently) must show up as IK error.
    infeasible = nodes + 0.02 * torch.randn(nodes.shape, generator=torch.Generator().manual_seed(3))
    result = process.sample(_oracle(infeasible), current_joints=q[:, 0].double().numpy(), horizon=8)
    assert float(result.ik_error.min()) > 1e-4
    assert np.all(np.isfinite(result.joints.numpy()))


def test_sampling_is_reproducible_for_the_same_noise(panda, trajectory):
    q, nodes = trajectory
    process = KinematicDiffusion(panda, WORKSPACE, constrained=True, num_inference_steps=5)
    noise = torch.randn(process.noise_shape(2, 8), generator=torch.Generator().manual_seed(4))
    first = process.sample(_oracle(nodes), q[:, 0].double().numpy(), 8, noise=noise.clone())
    second = process.sample(_oracle(nodes), q[:, 0].double().numpy(), 8, noise=noise.clone())
    torch.testing.assert_close(first.joints, second.joints, rtol=0, atol=0)
