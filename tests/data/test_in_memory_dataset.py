"""Small datasets read from memory in LeRobot's own DatasetReader: LeRobot's exact samples.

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
    FrameOutsideTolerance,
    closest_frames,
    decode_whole_video,
    decoded_video_bytes,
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


def test_a_dataset_with_cameras_as_image_files_keeps_lerobots_path(tmp_path):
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
    assert ineligibility(reader) == "it has cameras stored as image files"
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


# ---------------------------------------------------------------------------------------------- videos
def test_every_frame_of_a_camera_recording_is_lerobots_own_sample(camera_recording):
    assert install()
    dataset = open_training_dataset("local/test_cams", str(camera_recording), KADPConfig(device="cpu"))
    reader = dataset._ensure_reader()
    assert dataset.meta.video_keys and ineligibility(reader) is None
    for index in range(len(dataset)):
        assert same_sample(dataset[index], shipped_get_item(reader, index)), index
    assert reads_from_memory(reader)
    front = dataset[len(dataset) - 1]["observation.images.front"]
    assert front.dtype == torch.float32 and front.shape == (2, 3, 48, 48) and 0.0 <= float(front.min()) <= float(front.max()) <= 1.0


def test_a_policy_without_observation_windows_gets_lerobots_single_frames(camera_recording):
    """ACT-like delta timestamps (actions only): each camera's frame comes as (3, H, W), as LeRobot's."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/test_cams", root=camera_recording, delta_timestamps={"action": [0.0, 0.1, 0.2]})
    reader = dataset._ensure_reader()
    for index in (0, len(dataset) // 2, len(dataset) - 1):
        assert same_sample(dataset[index], shipped_get_item(reader, index)), index
    assert reads_from_memory(reader)
    assert dataset[1]["observation.images.wrist"].shape == (3, 48, 48)


def test_whole_video_decoding_picks_lerobots_frames(camera_recording):
    from lerobot.datasets.video_utils import decode_video_frames_pyav

    video = sorted((camera_recording / "videos").rglob("*.mp4"))[0]
    times, frames = decode_whole_video(video)
    assert frames.dtype == torch.uint8 and frames.shape[1:] == (3, 48, 48) and len(times) == len(frames) > 3
    queries = [float(times[0]), float(times[2]) + 0.01, float(times[-1])]
    expected = decode_video_frames_pyav(video, queries, tolerance_s=0.05, return_uint8=True)
    assert torch.equal(closest_frames(times, frames, queries, 0.05), expected)
    with pytest.raises(FrameOutsideTolerance, match="tolerance"):
        closest_frames(times, frames, [float(times[-1]) + 1.0], 0.05)


def test_the_cap_counts_the_decoded_videos(camera_recording, monkeypatch):
    dataset = open_training_dataset("local/test_cams", str(camera_recording), KADPConfig(device="cpu"))
    reader = dataset._ensure_reader()
    frames_bytes = decoded_video_bytes(dataset.meta)
    assert frames_bytes == dataset.meta.total_frames * 2 * 48 * 48 * 3
    monkeypatch.setenv(MAX_MB_ENV, str((reader.hf_dataset.data.nbytes + frames_bytes // 2) / 2**20))
    assert "decoded videos" in ineligibility(reader)
    assert same_sample(dataset[3], shipped_get_item(reader, 3)) and not reads_from_memory(reader)
