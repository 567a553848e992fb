"""kadp-quickstart end to end on a tiny budget: demos -> lerobot-train -> lerobot-eval."""

from __future__ import annotations

import json

from test_cli import run, script


def test_quickstart_records_trains_evaluates_and_reports(tmp_path):
    out = tmp_path / "qs"
    done = run(
        script("kadp-quickstart"), "--episodes", "1", "--num-points", "64", "--steps", "2", "--seed", "3",
        "--batch-size", "2", "--eval-episodes", "1", "--output", str(out), timeout=900,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["task"] == "PickCube-v0" and result["eval_episodes"] == 1
    assert 0.0 <= result["success_rate_percent"] <= 100.0
    assert result["video"].endswith(".mp4")
    assert result["chunk_metrics"]["chunks"] >= 1 and result["chunk_metrics"]["command_ik_error_mm_mean"] < 1.0
    assert json.loads((out / "result.json").read_text()) == result
    model = out / "train" / "checkpoints" / "last" / "pretrained_model"
    assert (model / "model.safetensors").is_file()
    train_config = json.loads((model / "train_config.json").read_text())
    assert train_config["seed"] == 3
    assert train_config["optimizer"]["type"] == "kadp_adamw" and train_config["optimizer"]["lr"] == 1e-3
    assert result["learning_rate"] == 1e-3

    # A baseline on the same demonstrations: --data reuses them, --policy-arg reaches lerobot-train.
    baseline = tmp_path / "baseline"
    done = run(
        script("kadp-quickstart"), "--episodes", "1", "--num-points", "64", "--steps", "2", "--batch-size", "2",
        "--eval-episodes", "1", "--output", str(baseline), "--data", str(out / "data"),
        "--policy-arg=--policy.action_space=joint", "--lr", "5e-4", timeout=900,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert json.loads((out / "data" / "meta" / "info.json").read_text())["total_episodes"] == 1  # reused
    saved = json.loads((baseline / "train" / "checkpoints" / "last" / "pretrained_model" / "config.json").read_text())
    assert saved["action_space"] == "joint" and saved["optimizer_lr"] == 5e-4
    assert not (baseline / "data").exists()
    bad = run(script("kadp-quickstart"), "--output", str(tmp_path / "bad"), "--policy-arg=--steps=3")
    assert bad.returncode == 2 and "--policy.NAME=VALUE" in bad.stderr
    bad = run(script("kadp-quickstart"), "--output", str(tmp_path / "bad"), "--policy-arg=--policy.optimizer_lr=1")
    assert bad.returncode == 2 and "--lr" in bad.stderr
    assert not (tmp_path / "bad").exists()

    again = run(script("kadp-quickstart"), "--output", str(out), "--steps", "2")
    assert again.returncode == 2 and "--overwrite-training" in again.stderr


def test_compare_example_tabulates_each_variant_and_skips_finished_ones(tmp_path):
    import sys
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "compare_action_spaces.py"
    out = tmp_path / "compare"
    args = (sys.executable, str(example), "--variants", "DP3-Joint", "--episodes", "1", "--steps", "2",
            "--eval-episodes", "1", "--seed", "4", "--output", str(out))
    done = run(*args, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    assert list(results) == ["DP3-Joint"]
    assert results["DP3-Joint"]["policy_args"] == ["--policy.action_space=joint"]
    assert "| DP3-Joint |" in (out / "results.md").read_text()
    saved = json.loads((out / "dp3_joint" / "train" / "checkpoints" / "last" / "pretrained_model"
                        / "train_config.json").read_text())
    assert saved["seed"] == 4 and saved["steps"] == 2
    again = run(*args, timeout=300)
    assert again.returncode == 0 and "already done, skipping" in again.stdout
