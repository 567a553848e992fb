"""IK-MLP: training reduces the error, save/load round trip, corrupt files rejected."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_kadp.kinematics.ik_mlp import IKMLP, evaluate_ik_mlp, train_ik_mlp


@pytest.fixture(scope="module")
def small_mlp(panda):
    module, accuracy, _ = train_ik_mlp(panda, steps=150, batch_size=256, hidden_dim=64, progress=False)
    return module, accuracy


def test_training_beats_the_untrained_network(panda, small_mlp):
    module, accuracy = small_mlp
    torch.manual_seed(0)
    untrained = evaluate_ik_mlp(IKMLP.for_robot(panda, hidden_dim=64), panda)
    assert accuracy.joint_mae_rad < 0.8 * untrained.joint_mae_rad
    assert np.isfinite(accuracy.node_error_mm)


def test_save_load_round_trip(panda, small_mlp, tmp_path):
    module, _ = small_mlp
    path = tmp_path / "ik_mlp.safetensors"
    module.save(path)
    loaded = IKMLP.load(path)
    nodes = panda.fk(torch.as_tensor(panda.random_configurations(32, seed=1), dtype=torch.float32))
    with torch.no_grad():
        torch.testing.assert_close(loaded(nodes), module(nodes), rtol=0, atol=0)
    assert loaded.settings == module.settings


def test_output_keeps_leading_dims_and_is_differentiable(panda, small_mlp):
    module, _ = small_mlp
    nodes = panda.fk(torch.as_tensor(panda.random_configurations(6, seed=2), dtype=torch.float32))
    nodes = nodes.reshape(2, 3, 8, 3).requires_grad_(True)
    q = module(nodes)
    assert q.shape == (2, 3, 7)
    q.sum().backward()
    assert nodes.grad is not None and torch.all(torch.isfinite(nodes.grad))


def test_corrupt_file_is_rejected(tmp_path):
    path = tmp_path / "broken.safetensors"
    path.write_bytes(b"not a safetensors file at all")
    with pytest.raises(ValueError, match="not a readable safetensors"):
        IKMLP.load(path)


def test_dataset_joints_of_wrong_shape_are_rejected(panda):
    with pytest.raises(ValueError, match=r"\(M, 7\)"):
        train_ik_mlp(panda, steps=1, dataset_joints=np.zeros((10, 6)), progress=False)
