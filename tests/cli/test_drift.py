"""``kadp-diagnose drift`` on a real kadp-collect recording: a clean recording lies on the expert's
path, a checkpoint's closed-loop episode is measured against it, and bad input is refused before any
policy runs.

In-process (the probe's ``main``), on the session's recording and a tiny checkpoint.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from helpers.checkpoints import save_tiny_checkpoint
from lerobot_kadp.diagnostics.drift import MIN_BAND, main, off_path_distances

RECORDED_POINTS = 128
"""The session recording's cloud size (``helpers.cli.collect``), which a checkpoint must read."""


def test_the_off_path_distance_is_the_largest_joint_gap_to_the_nearest_state_of_the_path():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    states = np.array([[2.0, 0.0], [1.1, 0.3], [0.5, -0.2], [5.0, 0.0]])
    # on the path (order ignored); 0.3 off the second state; halfway between two; 3 past the end
    np.testing.assert_allclose(off_path_distances(states, path), [0.0, 0.3, 0.5, 3.0])


def test_the_nearest_demonstration_is_the_one_an_episode_follows():
    from lerobot_kadp.diagnostics.drift import nearest_demonstration

    demonstrations = {0: np.array([[0.0, 0.0], [1.0, 0.0]]), 7: np.array([[0.0, 2.0], [1.0, 2.0]])}
    follows_seven = np.array([[0.1, 2.0], [0.9, 2.1], [0.5, 1.0]])
    found = nearest_demonstration(follows_seven, demonstrations)
    assert found["nearest_demonstration_seed"] == 7
    assert found["median_off_nearest_demonstration"] == pytest.approx(0.1)
    assert found["median_off_demonstrations"] == pytest.approx(0.1)


def test_a_clean_recording_lies_on_the_path_and_a_checkpoints_episode_is_measured(pick_recording, tmp_path):
    checkpoint = save_tiny_checkpoint(tmp_path / "pretrained_model", num_points=RECORDED_POINTS)
    output = tmp_path / "drift.json"
    seed = json.loads((pick_recording / "kadp_collect.json").read_text())["kept_seeds"][0]
    main([str(pick_recording), str(checkpoint), "--seeds", str(seed), "--output", str(output)])
    record = json.loads(output.read_text())
    assert record["command"].startswith("kadp-diagnose drift") and record["task"] == "PickCube-v0"
    (demonstration,) = record["demonstrations"]
    assert demonstration["seed"] == seed and demonstration["max_off_path"] < 1e-4  # the expert replays exactly
    assert record["band"] == MIN_BAND and record["action_noise"] == 0.0
    (row,) = record["checkpoints"][str(checkpoint)]["episodes"]
    assert row["seed"] == seed and isinstance(row["success"], bool) and row["steps"] > 1
    assert 0.0 <= row["median_off_path"] <= row["max_off_path"] and len(row["median_off_path_by_third"]) == 3
    assert (row["first_step_outside_band"] is None) == (row["steps_outside_band"] == 0)
    # every recorded demonstration counts: the nearest of all is no farther than its own seed's path
    assert row["nearest_demonstration_seed"] in json.loads((pick_recording / "kadp_collect.json").read_text())[
        "kept_seeds"]
    assert row["median_off_demonstrations"] <= row["median_off_nearest_demonstration"] <= row["median_off_path"] + 1e-4
    summary = record["checkpoints"][str(checkpoint)]["summary"]
    assert summary["episodes"] == 1 and summary["successes"] == int(row["success"])


def test_bad_seeds_bands_and_non_policies_are_refused(pick_recording, tmp_path, capsys):
    with pytest.raises(SystemExit) as refused:
        main([str(pick_recording), "--seeds", "3-1"])
    assert refused.value.code == 2 and "seeds are 'first-last'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(pick_recording), "--band", "0"])
    assert "--band must be a distance > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(pick_recording), str(tmp_path), "--seeds", "0"])
    assert "must be a saved policy folder" in capsys.readouterr().err
