"""lerobot-train in several processes (LeRobot's multi-GPU path, here on CPU with gloo)."""

from __future__ import annotations

import pytest

import json

import torch

from lerobot_kadp.policy.modeling_kadp import KADPPolicy
from helpers.cli import run, script


@pytest.mark.e2e
def test_two_process_training_saves_a_checkpoint_that_loads_and_acts(tmp_path):
    """torchrun (what ``accelerate launch --multi_gpu`` runs) with 2 CPU processes: DDP, EMA, IK-MLP."""
    data = tmp_path / "data"
    done = run(script("kadp-collect"), "--task", "PickCube-v0", "--episodes", "1", "--root", str(data),
               "--repo-id", "local/kadp_ddp", "--num-points", "64", "--no-progress")
    assert done.returncode == 0, done.stderr[-3000:]
    out = tmp_path / "train"
    done = run(
        script("torchrun"), "--nproc_per_node", "2", script("lerobot-train"), "--policy.type=kadp",
        "--policy.forward_map=mlp", "--policy.ik_mlp_steps=20", "--policy.ik_mlp_hidden_dim=32",
        "--policy.ema_update_every=2", "--dataset.repo_id=local/kadp_ddp", f"--dataset.root={data}",
        "--env.type=kadp", "--env.task=PickCube-v0", "--env.num_points=64", "--policy.device=cpu",
        "--policy.push_to_hub=false", "--steps=4", "--batch_size=2", "--env_eval_freq=0", "--save_freq=4",
        "--log_freq=1", "--num_workers=0", f"--output_dir={out}",
        extra_env={"ACCELERATE_USE_CPU": "true"}, timeout=600,
    )
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-5000:]
    assert "effective batch size: 4" in log  # 2 processes x batch 2
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    policy = KADPPolicy.from_pretrained(checkpoint)
    assert bool(policy.model.ik_mlp_fitted) and int(policy.model.ema_updates) == 4
    assert json.loads((checkpoint / "train_config.json").read_text())["batch_size"] == 2  # per process
    state = torch.cat([torch.as_tensor(policy.robot.home, dtype=torch.float32), torch.tensor([0.08])])[None]
    chunk = policy.predict_action_chunk({"observation.state": state, "observation.pointcloud": torch.rand(1, 64, 3)})
    assert chunk.shape == (1, policy.config.n_action_steps, 8) and torch.isfinite(chunk).all()
