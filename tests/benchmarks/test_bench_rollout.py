"""``kadp-bench rollout``: a checkpoint in lerobot-eval's loop, its control step in parts."""

from __future__ import annotations

import json
import math

import pytest
from helpers.cli import run, script

from lerobot_kadp.benchmarks.rollout import CHUNK_COLUMNS, env_config_of
from lerobot_kadp.cli.bench import main
from lerobot_kadp.stage_timing import DENOISER, ENCODER, IK, recording, stage


def test_stages_are_recorded_inside_a_recording_only():
    with stage(IK):
        pass  # no recording: nothing to add to
    with recording() as outer:
        with stage(IK):
            pass
        with stage(IK):
            pass
        with recording() as inner, stage(DENOISER):
            pass
        with stage(ENCODER):
            pass
    assert set(outer) == {IK, ENCODER} and outer[IK] >= 0 and outer[ENCODER] >= 0
    assert set(inner) == {DENOISER}


def test_the_env_follows_the_checkpoint_and_a_task_is_needed_without_one(tiny_checkpoint):
    from helpers.checkpoints import TINY_CHECKPOINT_POINTS

    config = env_config_of(tiny_checkpoint, "PushButtonElbow-v0")
    assert config.task == "PushButtonElbow-v0" and config.num_points == TINY_CHECKPOINT_POINTS
    with pytest.raises(SystemExit):
        main(["rollout", "--checkpoint", str(tiny_checkpoint)])  # no train_config.json, no --task


@pytest.mark.e2e
def test_every_chunk_is_split_into_encoder_denoiser_ik_and_the_rest(tiny_checkpoint, tmp_path):
    output = tmp_path / "rollout.json"
    result = run(
        script("kadp-bench"), "--output", str(output), "rollout", "--checkpoint", str(tiny_checkpoint),
        "--task", "PickCube-v0", "--batch-sizes", "1", "2", "--inference-steps", "3", "--chunks", "2", "--warmup", "1",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    figures = json.loads(output.read_text())
    assert [(r["num_inference_steps"], r["batch_size"]) for r in figures["runs"]] == [(3, 1), (3, 2)]
    for row in figures["runs"]:
        assert row["chunks"] == 2 and list(row["per_chunk_ms"]) == list(CHUNK_COLUMNS)
        medians = {name: row["per_chunk_ms"][name]["median_ms"] for name in CHUNK_COLUMNS}
        assert all(math.isfinite(value) for value in medians.values())
        # Node space under constraints: every chunk encodes, denoises and solves the IK.
        assert medians[ENCODER] > 0 and medians[DENOISER] > 0 and medians[IK] > 0
        assert medians["whole_step"] >= medians[DENOISER]
    assert "denoiser" in result.stdout and "step w/o chunk" in result.stdout
