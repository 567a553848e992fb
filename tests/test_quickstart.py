"""kadp-quickstart end to end on a tiny budget: demos -> lerobot-train -> lerobot-eval."""

from __future__ import annotations

import json

from test_cli import run, script


def test_quickstart_records_trains_evaluates_and_reports(tmp_path):
    out = tmp_path / "qs"
    done = run(
        script("kadp-quickstart"), "--episodes", "1", "--num-points", "64", "--steps", "2",
        "--batch-size", "2", "--eval-episodes", "1", "--output", str(out), timeout=900,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["task"] == "PickCube-v0" and result["eval_episodes"] == 1
    assert 0.0 <= result["success_rate_percent"] <= 100.0
    assert result["video"].endswith(".mp4")
    assert (out / "train" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()

    again = run(script("kadp-quickstart"), "--output", str(out), "--steps", "2")
    assert again.returncode == 2 and "--overwrite-training" in again.stderr
