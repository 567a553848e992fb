"""The console scripts, run for real in subprocesses on small settings."""

from __future__ import annotations

import pytest

import json
from pathlib import Path

from helpers.cli import run, run_entry_point, script


def test_bench_kinematics_prints_json_figures(tmp_path):
    out = tmp_path / "figures.json"
    done = run(
        script("kadp-bench"), "--json", "--output", str(out), "kinematics",
        "--samples", "20", "--chunks", "3", "--safety-targets", "90", "--fk-batch", "64", "--ik-mlp-steps", "5",
    )
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert json.loads(out.read_text()) == figures
    assert figures["safety"]["targets"] >= 90
    assert figures["safety"]["limit_violations"] == 0 and figures["safety"]["non_finite"] == 0
    assert figures["ik"]["cold_single"]["recovery_rate"] >= 0.9
    assert figures["ik"]["warm_single"]["median_ms"] > 0
    assert figures["ik"]["reference_mink_loop"]["median_ms"] > 0
    batch = figures["ik"]["batch"]
    assert batch["targets"] == 128 and batch["batched"]["median_ms"] > 0 and batch["mink_one_by_one"]["median_ms"] > 0


def test_bench_kinematics_table_names_the_reference():
    done = run(
        script("kadp-bench"), "kinematics",
        "--samples", "10", "--chunks", "2", "--safety-targets", "30", "--fk-batch", "32", "--ik-mlp-steps", "2",
    )
    assert done.returncode == 0, done.stderr
    assert "reference mink loop" in done.stdout
    assert "mink one target at a time" in done.stdout
    assert "IK-MLP" in done.stdout


def test_bench_rejects_unknown_node_set():
    done = run_entry_point("kadp-bench", "kinematics", "--nodes", "node9")
    assert done.returncode == 2
    assert "node8" in done.stderr


def test_train_ik_mlp_writes_a_loadable_file_and_never_overwrites(tmp_path):
    from lerobot_kadp.kinematics.ik_mlp import IKMLP

    out = tmp_path / "mlp" / "panda_node8.safetensors"
    args = [script("kadp-train-ik-mlp"), "--output", str(out), "--steps", "20", "--batch-size", "64",
            "--hidden-dim", "32", "--no-progress"]
    done = run(*args)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["output"] == str(out) and report["joint_mae_rad"] > 0
    before = out.read_bytes()
    assert IKMLP.load(out).settings.hidden_dim == 32

    again = run_entry_point("kadp-train-ik-mlp", *args[1:])
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert out.read_bytes() == before


def make_joint_dataset(root: Path, state_key: str = "observation.state") -> None:
    """A two-episode LeRobot dataset of Panda joints around home (7 joints + gripper)."""
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_kadp.kinematics import load_robot

    home = load_robot().home
    names = [f"joint{i}" for i in range(1, 8)] + ["gripper"]
    features = {
        state_key: {"dtype": "float32", "shape": (8,), "names": names},
        "action": {"dtype": "float32", "shape": (8,), "names": names},
    }
    dataset = LeRobotDataset.create("local/joints", fps=10, features=features, root=root, use_videos=False)
    for episode in range(2):
        for t in range(6):
            state = np.append(home + 0.02 * (t + episode), 0.04).astype(np.float32)
            dataset.add_frame({state_key: state, "action": state, "task": "wave"})
        dataset.save_episode()
    dataset.finalize()


@pytest.mark.e2e
def test_train_ik_mlp_mixes_in_a_datasets_joints(tmp_path):
    root = tmp_path / "dataset"
    make_joint_dataset(root)
    out = tmp_path / "mlp.safetensors"
    done = run(
        script("kadp-train-ik-mlp"), "--output", str(out), "--steps", "10", "--batch-size", "32",
        "--hidden-dim", "16", "--no-progress", "--dataset-repo-id", "local/joints", "--dataset-root", str(root),
    )
    assert done.returncode == 0, done.stderr
    assert out.is_file()


def test_train_ik_mlp_names_the_missing_dataset_feature(tmp_path):
    root = tmp_path / "dataset"
    make_joint_dataset(root, state_key="observation.joints")
    out = tmp_path / "mlp.safetensors"
    done = run_entry_point(
        "kadp-train-ik-mlp", "--output", str(out), "--steps", "10", "--no-progress",
        "--dataset-repo-id", "local/joints", "--dataset-root", str(root),
    )
    assert done.returncode == 2
    assert "error: Dataset 'local/joints' has no 'observation.state' feature" in done.stderr
    assert not out.exists()
