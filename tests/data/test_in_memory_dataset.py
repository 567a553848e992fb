"""Small tabular datasets read from memory in LeRobot's own DatasetReader: LeRobot's exact samples.

The wrapper is installed by importing the discovery module, as LeRobot's CLIs do; every
comparison is against LeRobot's unwrapped ``DatasetReader.get_item`` on the same dataset.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import lerobot_policy_kadp  # noqa: F401  (installs the in-memory reading, as lerobot-train's discovery does)
from lerobot_kadp.benchmarks.data_loading import open_training_dataset
from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.data.lerobot06_in_memory_patch import (
    MAX_MB_ENV,
    ineligibility,
    install,
    max_table_bytes,
    reads_from_memory,
    same_sample,
    shipped_get_item,
)


@pytest.fixture
def recording(pick_recording):
    return pick_recording


def test_every_frame_is_lerobots_own_sample_with_the_policys_windows(recording):
    assert install()
    config = KADPConfig(device="cpu")
    dataset = open_training_dataset("local/test_pick", str(recording), config)
    reader = dataset._ensure_reader()
    for index in range(len(dataset)):
        assert same_sample(dataset[index], shipped_get_item(reader, index)), index
    assert reads_from_memory(reader)
    assert dataset[0]["action"].shape[0] == len(config.action_delta_indices)
    assert any(dataset[i]["action_is_pad"].any() for i in range(len(dataset))), "episode ends pad the windows"
    # NumPy integers (what some samplers yield) take the same path.
    assert same_sample(dataset[np.int64(3)], shipped_get_item(reader, 3))


def test_an_episode_filtered_dataset_reads_its_own_rows(recording):
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata("local/test_pick", root=recording)
    delta = resolve_delta_timestamps(KADPConfig(device="cpu"), meta)
    second = LeRobotDataset("local/test_pick", root=recording, episodes=[1], delta_timestamps=delta)
    reader = second._ensure_reader()
    samples = [second[i] for i in range(len(second))]
    assert reads_from_memory(reader)
    assert {int(s["episode_index"]) for s in samples} == {1}
    assert all(same_sample(s, shipped_get_item(reader, i)) for i, s in enumerate(samples))


def test_editing_a_sample_in_place_leaves_the_next_read_alone(recording):
    dataset = open_training_dataset("local/test_pick", str(recording), KADPConfig(device="cpu"))
    first = dataset[5]
    expected = first["observation.pointcloud"].clone()
    first["observation.pointcloud"].add_(1.0)
    first["action"].add_(1.0)
    again = dataset[5]
    assert (again["observation.pointcloud"] == expected).all()
    assert same_sample(again, shipped_get_item(dataset._ensure_reader(), 5))


def test_a_zero_cap_keeps_lerobots_path(recording, monkeypatch):
    monkeypatch.setenv(MAX_MB_ENV, "0")
    dataset = open_training_dataset("local/test_pick", str(recording), KADPConfig(device="cpu"))
    reader = dataset._ensure_reader()
    assert "over KADP_IN_MEMORY_DATASET_MAX_MB" in ineligibility(reader)
    assert same_sample(dataset[2], shipped_get_item(reader, 2))
    assert not reads_from_memory(reader)


def test_a_bad_cap_names_the_variable(monkeypatch):
    monkeypatch.setenv(MAX_MB_ENV, "lots")
    with pytest.raises(ValueError, match="KADP_IN_MEMORY_DATASET_MAX_MB must be a number of megabytes"):
        max_table_bytes()


def test_a_dataset_with_a_camera_keeps_lerobots_path(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.image": {"dtype": "image", "shape": (8, 8, 3), "names": ["height", "width", "channel"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["a", "b"]},
    }
    created = LeRobotDataset.create("local/camera", fps=10, features=features, root=tmp_path / "cam", use_videos=False)
    for t in range(4):
        created.add_frame({"observation.image": np.full((8, 8, 3), 40 * t, dtype=np.uint8),
                           "action": np.array([t, -t], dtype=np.float32), "task": "look"})
    created.save_episode()
    created.finalize()
    dataset = LeRobotDataset("local/camera", root=tmp_path / "cam", delta_timestamps={"action": [0.0, 0.1]})
    reader = dataset._ensure_reader()
    assert ineligibility(reader) == "it has camera features"
    sample = dataset[1]
    assert not reads_from_memory(reader)
    assert sample["observation.image"].shape == (3, 8, 8)
    assert sample["action"].tolist() == [[1.0, -1.0], [2.0, -2.0]]


def test_lerobots_default_spawned_workers_read_from_memory_too(recording):
    """lerobot-train's workers start by ``spawn`` and never import the plugin themselves."""
    from torch.utils.data import DataLoader
    from helpers.worker_probe import collate_reporting_the_worker

    dataset = open_training_dataset("local/test_pick", str(recording), KADPConfig(device="cpu"))
    loader = DataLoader(dataset, batch_size=4, num_workers=1, multiprocessing_context="spawn",
                        collate_fn=collate_reporting_the_worker)
    first = next(iter(loader))
    assert not bool(first["plugin_imported"]), "the probe must not import the plugin itself"
    assert bool(first["reads_from_memory"])
    shipped = [shipped_get_item(dataset._ensure_reader(), i) for i in range(4)]
    for key in ("action", "observation.pointcloud", "action_is_pad", "index"):
        assert torch.equal(first["batch"][key], torch.stack([s[key] for s in shipped])), key
