"""The end-effector frame of the DP3-EE / DP3-ERJ baselines: poses, pose IK, pinned joints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_kadp.policy.action_spaces import DiffusionSettings, PoseSpace
from lerobot_kadp.kinematics import load_robot
from lerobot_kadp.kinematics.end_effector import frame_points_to_pose, pose_to_frame_points
from lerobot_kadp.policy.normalization import WorkspaceNormalizer

WORKSPACE = WorkspaceNormalizer((-0.4, -0.8, -0.1), (1.1, 0.8, 1.3))


@pytest.fixture(scope="module")
def frame():
    return load_robot("panda", "end_effector")


def smooth_chunks(panda, count: int = 3, horizon: int = 8) -> torch.Tensor:
    """(count, horizon, 7) short straight joint-space paths inside the limits."""
    start = torch.as_tensor(panda.random_configurations(count, margin=0.15, seed=7))
    direction = torch.as_tensor(np.random.default_rng(7).normal(size=(count, 1, 7)))
    steps = torch.linspace(0, 0.2, horizon)[None, :, None]
    return (start[:, None] + steps * direction / direction.norm(dim=-1, keepdim=True)).float()


def test_tool_centre_sits_between_the_finger_pads_and_y_is_the_closing_direction(panda, frame):
    q = torch.as_tensor(panda.random_configurations(5, seed=1))
    nodes, points = panda.fk(q), frame.fk(q)
    torch.testing.assert_close(points[:, 0], (nodes[:, 6] + nodes[:, 7]) / 2, atol=1e-6, rtol=0)
    _, rotation = frame_points_to_pose(points, 0.1)
    closing = torch.nn.functional.normalize(nodes[:, 6] - nodes[:, 7], dim=-1)
    torch.testing.assert_close(rotation[:, 3:], closing, atol=1e-5, rtol=0)  # MJCF quats carry 6 digits


def test_pose_round_trip_and_gram_schmidt_of_noisy_rotations(panda, frame):
    q = torch.as_tensor(panda.random_configurations(10, seed=2))
    points = frame.fk(q)
    position, rotation = frame_points_to_pose(points, 0.1)
    torch.testing.assert_close(pose_to_frame_points(position, rotation, 0.1), points, atol=1e-6, rtol=0)
    noisy = rotation + 0.3 * torch.randn(rotation.shape, generator=torch.Generator().manual_seed(0), dtype=rotation.dtype)
    rebuilt = pose_to_frame_points(position, noisy, 0.1)
    x_axis, y_axis = (rebuilt[:, 1] - rebuilt[:, 0]) / 0.1, (rebuilt[:, 2] - rebuilt[:, 0]) / 0.1
    torch.testing.assert_close(x_axis.norm(dim=-1), torch.ones(10, dtype=x_axis.dtype))
    torch.testing.assert_close(y_axis.norm(dim=-1), torch.ones(10, dtype=x_axis.dtype))
    assert (x_axis * y_axis).sum(-1).abs().max() < 1e-9
    degenerate = pose_to_frame_points(position[:2], torch.zeros(2, 6, dtype=position.dtype), 0.1)
    assert torch.isfinite(degenerate).all()


def test_pinned_joint_is_held_and_the_pose_still_reached(panda, frame):
    q = torch.as_tensor(panda.random_configurations(20, margin=0.15, seed=3))
    targets = frame.fk(q).numpy()
    start = np.clip(q.numpy() + 0.05, panda.lower, panda.upper)
    result = frame.ik(targets, q_init=start, pinned_joint=0, pinned_values=q[:, 0].numpy())
    np.testing.assert_allclose(result.q[:, 0], q[:, 0].numpy(), atol=1e-12)
    assert np.median(result.residual) < 1e-4


def test_pinned_values_are_validated(frame):
    targets = np.zeros((2, 3, 3)) + [0.5, 0.0, 0.5]
    with pytest.raises(ValueError, match="pinned_values"):
        frame.ik(targets, pinned_joint=0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        frame.ik(targets, pinned_joint=0, pinned_values=np.zeros(3))
    with pytest.raises(ValueError, match="pinned_joint"):
        frame.ik(targets, pinned_joint=7, pinned_values=np.zeros(2))


@pytest.mark.parametrize("redundant_joint", [None, 0])
def test_the_pose_space_decodes_its_own_encoding(panda, redundant_joint):
    space = PoseSpace("panda", WORKSPACE, DiffusionSettings(), redundant_joint)
    joints = smooth_chunks(panda)
    features = space.encode(joints)
    assert features.shape == (3, 8, 9 if redundant_joint is None else 10)
    decoded, ik_error = space.decode(features, joints[:, 0].numpy() + 0.03)
    assert ik_error.shape == (3,) and float(ik_error.max()) < 1e-4
    torch.testing.assert_close(space.encode(decoded), features, atol=1e-3, rtol=0)
    assert np.all(decoded.numpy() >= panda.lower - 1e-6) and np.all(decoded.numpy() <= panda.upper + 1e-6)


def test_end_effector_frame_is_not_a_policy_node_set():
    from lerobot_kadp.kinematics.registry import known_node_sets

    assert "end_effector" not in known_node_sets("panda")  # not a policy node set
