"""``kadp-diagnose open-loop`` on a real kadp-collect recording: the replay follows the recorded
states, a cloud checkpoint sees the same observation from both sources, and bad input is refused
before any policy runs.

In-process (the probe's ``main``), on the session's recording and tiny checkpoint.
"""

from __future__ import annotations

import json
import shutil

import pytest

from helpers.checkpoints import save_tiny_checkpoint
from lerobot_kadp.diagnostics.open_loop import main

RECORDED_POINTS = 128
"""The session recording's cloud size (``helpers.cli.collect``), which a replayed checkpoint must read."""


def test_the_replay_follows_the_demonstration_and_both_sources_agree_for_a_cloud(pick_recording, tmp_path):
    tiny_checkpoint = save_tiny_checkpoint(tmp_path / "pretrained_model", num_points=RECORDED_POINTS)
    output = tmp_path / "replay.json"
    main([str(pick_recording), str(tiny_checkpoint), "--episodes", "0-1", "--output", str(output)])
    record = json.loads(output.read_text())
    assert record["command"].startswith("kadp-diagnose open-loop") and record["task"] == "PickCube-v0"
    sources = record["checkpoints"][str(tiny_checkpoint)]
    recorded, rendered = sources["recorded"], sources["rendered"]
    progress = json.loads((pick_recording / "kadp_collect.json").read_text())
    for source in (recorded, rendered):
        assert [row["seed"] for row in source["episodes"]] == progress["kept_seeds"][:2]
        for row in source["episodes"]:
            assert row["state_drift"] < 1e-4, row  # the recorded actions lead through the recorded states
            assert len(row["error_per_action"]) == 8 and len(row["arm_error_by_phase"]) == 3
            assert row["steps"] > 10 and row["arm_error"] > 0
    # kadp-collect stores the cloud the simulator gave: the same inputs, the same noise, the same errors
    assert [row["error_per_action"] for row in recorded["episodes"]] == \
        [row["error_per_action"] for row in rendered["episodes"]]


def test_recordings_without_seeds_episodes_out_of_range_and_non_policies_are_refused(
    pick_recording, tiny_checkpoint, tmp_path, capsys
):
    with pytest.raises(SystemExit) as refused:
        main([str(pick_recording), str(tiny_checkpoint), "--episodes", "0-5"])
    assert refused.value.code == 2 and "--episodes must lie in 0-1" in capsys.readouterr().err
    unseeded = tmp_path / "unseeded"
    shutil.copytree(pick_recording / "meta", unseeded / "meta")
    with pytest.raises(SystemExit):
        main([str(unseeded), str(tiny_checkpoint)])
    assert "must be a kadp-collect recording" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(pick_recording), str(tmp_path), "--episodes", "0"])
    assert "must be a saved policy folder" in capsys.readouterr().err


def test_an_older_recording_gives_its_seeds_only_when_it_kept_every_seed_it_tried(tmp_path):
    """A progress file from before ``kept_seeds`` was written: seeds tried one after another and
    all kept are the seeds from ``seed_start`` on; with one skipped they cannot be known."""
    from lerobot_kadp.data.recording import PROGRESS_FILE
    from lerobot_kadp.diagnostics.open_loop import recording_settings

    def settings_of(**progress) -> dict:
        (tmp_path / PROGRESS_FILE).write_text(json.dumps({"settings": {"seed_start": 5}, **progress}))
        return recording_settings(tmp_path)

    assert settings_of(next_seed=8, attempts=3, kept=3)["kept_seeds"] == [5, 6, 7]
    assert settings_of(next_seed=8, attempts=3, kept=3, kept_seeds=[5, 6, 7])["kept_seeds"] == [5, 6, 7]
    with pytest.raises(ValueError, match="skipped some of the seeds it tried"):
        settings_of(next_seed=8, attempts=3, kept=2)
