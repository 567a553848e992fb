"""kadp-bench data-loading through its real CLI on a tiny recording; its references read what LeRobot reads.

No timing is compared with a threshold (shared, noisy machines): only that every figure
exists and is consistent, and that both references return LeRobot's own samples.
"""

from __future__ import annotations

import json
import math

import pytest
from helpers.cli import run, run_entry_point, script

from lerobot_kadp.benchmarks.data_loading import ColumnViewReader, ShippedReader, open_training_dataset
from lerobot_kadp.data.lerobot06_in_memory_patch import same_sample

TINY = ("--samples", "6", "--steps", "2", "--warmup", "1", "--batch-size", "2")


@pytest.fixture
def recording(pick_recording):
    return pick_recording


def test_the_column_view_reference_returns_lerobots_samples_with_the_policys_windows(recording):
    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    config = KADPConfig(device="cpu")
    dataset = open_training_dataset("local/test_pick", str(recording), config)
    views, shipped = ColumnViewReader(dataset), ShippedReader(dataset)
    assert views.delta_indices["action"] == config.action_delta_indices
    # Every frame, the episode edges (padded windows) included.
    for index in range(len(dataset)):
        expected = shipped[index]
        assert expected["action"].shape[0] == len(config.action_delta_indices)
        assert same_sample(expected, views[index]), index
    padded = [i for i in range(len(dataset)) if shipped[i]["action_is_pad"].any()]
    assert padded, "the recording's episode ends should pad some action windows"


def test_same_sample_tells_values_shapes_and_keys_apart(recording):
    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    dataset = open_training_dataset("local/test_pick", str(recording), KADPConfig(device="cpu"))
    first, second = dataset[0], dataset[len(dataset) - 1]
    assert same_sample(first, dict(first))
    assert not same_sample(first, second)
    assert not same_sample(first, {k: v for k, v in first.items() if k != "task"})
    shifted = dict(first, action=first["action"][:-1])
    assert not same_sample(first, shifted)


@pytest.mark.e2e
def test_the_cli_prints_each_reader_and_its_share_of_the_update(recording, tmp_path):
    out = tmp_path / "figures.json"
    done = run(script("kadp-bench"), "--json", "--output", str(out), "data-loading", *TINY,
               "--dataset-root", str(recording))
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert json.loads(out.read_text()) == figures
    assert list(figures["per_sample"]) == ["lerobot_reader", "in_memory", "column_views"]
    assert figures["settings"]["in_memory_reading_active"] is True
    update = figures["update_per_batch"]["median_ms"]
    preprocess = figures["preprocess_per_batch"]["median_ms"]
    assert update > 0 and preprocess > 0
    for name, row in figures["per_sample"].items():
        assert row["median_ms"] > 0 and row["p95_ms"] >= row["median_ms"]
        assert math.isclose(figures["loading_share_of_update"][name], (2 * row["median_ms"] + preprocess) / update)
    assert figures["settings"]["dataset_repo_id"] == "local/pick"
    assert figures["settings"]["delta_keys"] == ["action", "observation.pointcloud", "observation.state"]
    assert figures["target_loading_share"] == 0.10

    table = run(script("kadp-bench"), "data-loading", *TINY, "--dataset-root", str(recording))
    assert table.returncode == 0, table.stderr
    for name in ("lerobot_reader", "column_views", "in_memory", "share of update", "<= 0.10"):
        assert name in table.stdout


@pytest.mark.e2e
def test_on_a_camera_recording_the_cli_times_lerobots_video_reading_against_memory(camera_recording, tmp_path):
    out = tmp_path / "figures.json"
    done = run(script("kadp-bench"), "--json", "--output", str(out), "data-loading", *TINY,
               "--dataset-root", str(camera_recording), "--dataset-repo-id", "local/test_cams")
    assert done.returncode == 0, done.stderr
    figures = json.loads(out.read_text())
    assert list(figures["per_sample"]) == ["lerobot_reader", "in_memory"]  # no column views of videos
    assert figures["reader_vs_views"] is None and figures["settings"]["in_memory_reading_active"] is True
    assert figures["settings"]["video_keys"] == ["observation.images.front", "observation.images.wrist"]
    assert figures["settings"]["num_points"] == 0
    # Two cameras: the default camera dropout's update is timed beside the same policy's without it.
    assert figures["camera_dropout"] == 0.5
    assert figures["update_per_batch_without_camera_dropout"]["median_ms"] > 0
    assert math.isclose(figures["reader_vs_in_memory"],
                        figures["per_sample"]["lerobot_reader"]["median_ms"] / figures["per_sample"]["in_memory"]["median_ms"])


def test_a_folder_that_is_not_a_dataset_is_rejected_before_any_work(tmp_path):
    done = run_entry_point("kadp-bench", "data-loading", "--dataset-root", str(tmp_path))
    assert done.returncode == 2
    assert "meta/info.json" in done.stderr and str(tmp_path) in done.stderr
