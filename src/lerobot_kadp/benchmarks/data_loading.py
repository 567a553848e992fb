"""``kadp-bench data-loading``: what lerobot-train's data path costs per batch against one KADP update.

Why this exists: on a 2-core machine the DataLoader worker and the update share the CPU, so
every millisecond spent reading a sample is a millisecond the training does not get. The
logged ``data_s`` of lerobot-train only shows how long the update *waited* for its batch,
which depends on how many workers prefetch; the CPU the reading costs is hidden. This
benchmark measures that cost directly, on a recorded dataset, with the policy's own delta
timestamps, as lerobot-train builds them:

* ``lerobot_reader``: LeRobot's own ``DatasetReader.get_item`` (the installed LeRobot), the
  call every lerobot-train worker makes per sample without this plugin;
* ``in_memory`` (same run, same indices, calls interleaved with the first):
  ``LeRobotDataset.__getitem__`` as lerobot-train calls it with the plugin installed, which
  serves small datasets, their videos' frames included, from memory
  (:mod:`lerobot_kadp.data.lerobot06_in_memory_patch`);
* ``column_views`` (datasets without video): the same sample read through one
  ``select_columns`` view per delta-timestamp key, what LeRobot 0.7's reader does. LeRobot
  0.6's reader asks ``hf_dataset[key][indices]``; with a custom transform (LeRobot always sets
  one) ``datasets`` >= 4.4 then formats every column of those rows, so the 8-row action window
  converts 8 point clouds it throws away. On a camera dataset ``lerobot_reader`` includes
  LeRobot's video decoding (a seek and a decode per camera and sample).

Both other readers are checked to return exactly LeRobot's own samples before they are timed.

* ``preprocess``: KADP's saved preprocessor pipeline on a collated batch (lerobot-train counts
  it in ``data_s`` too);
* ``update``: one KADP training step on that batch (forward, backward, clipping, the preset's
  optimizer, the EMA), as lerobot-train runs it.

``loading_share_of_update`` is (batch_size x per-sample read + preprocess) / update: the
loading's CPU against the update's, whatever the worker count.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from lerobot_kadp.benchmarks.timing import summarize_ms, time_each, time_interleaved
from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.data.lerobot06_in_memory_patch import install, read_sample, reads_from_memory, same_sample, shipped_get_item

TARGET_LOADING_SHARE = 0.10
"""Data loading at most 10% of the update time (the training-throughput target)."""


class ColumnViewReader:
    """Reads a dataset's samples with one ``select_columns`` view per delta key.

    Only tabular (non-video) datasets, such as ``kadp-collect``'s point-cloud recordings:
    the reference has no video decoding to compare.
    """

    def __init__(self, dataset) -> None:
        reader = dataset._ensure_reader()
        if dataset.meta.video_keys:
            raise ValueError(
                f"the column-view reference reads tabular datasets only; {dataset.repo_id} has video keys "
                f"{dataset.meta.video_keys}"
            )
        self._reader = reader
        self._hf = reader.hf_dataset
        self._views = {key: self._hf.select_columns(key) for key in (reader.delta_indices or {})}

    @property
    def delta_indices(self) -> dict[str, list[int]]:
        """Delta key -> frame offsets the sample's windows read (empty without delta timestamps)."""
        return dict(self._reader.delta_indices or {})

    def __getitem__(self, idx: int) -> dict[str, Any]:
        return read_sample(self._reader, self, idx)

    def row(self, idx: int) -> dict[str, Any]:
        """Every column of frame ``idx`` (relative index), as tensors."""
        return dict(self._hf[idx])

    def window(self, key: str, rows: list[int]) -> torch.Tensor:
        """Column ``key`` at ``rows``, stacked: the sample's delta window."""
        return torch.stack(self._views[key][rows][key])


class ShippedReader:
    """LeRobot's own ``DatasetReader.get_item``, as lerobot-train reads without this plugin."""

    def __init__(self, dataset) -> None:
        self._reader = dataset._ensure_reader()

    def __getitem__(self, idx: int) -> dict[str, Any]:
        return shipped_get_item(self._reader, idx)


def open_training_dataset(repo_id: str, root: str | None, config):
    """The dataset as lerobot-train opens it for ``config``: its delta timestamps from the policy."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    return LeRobotDataset(repo_id, root=root, delta_timestamps=resolve_delta_timestamps(config, meta))


def run_data_loading_benchmark(
    repo_id: str,
    root: str | None,
    samples: int = 200,
    batch_size: int = 16,
    steps: int = 10,
    warmup: int = 2,
    seed: int = 0,
    robot: str | None = None,
) -> dict:
    """Time the reader, its references, KADP's preprocessing and its update; return the figures.

    ``robot`` None: the arm the dataset names, as lerobot-train picks it.

    One function on purpose: it is the measurement protocol, read top to bottom; the order of
    the timed calls is part of what it measures.
    """
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    from lerobot_kadp.benchmarks.policy_variants import BenchedPolicy, preset_optimizer
    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    started = time.perf_counter()
    config = KADPConfig(device="cpu", robot=robot)
    dataset = open_training_dataset(repo_id, root, config)
    shipped = ShippedReader(dataset)
    views = None if dataset.meta.video_keys else ColumnViewReader(dataset)
    delta_indices = dataset._ensure_reader().delta_indices or {}
    install()
    rng = np.random.default_rng(seed)
    indices = [int(i) for i in rng.integers(0, len(dataset), size=max(samples, warmup + 1))]
    references = {"in-memory": dataset, **({"column-view": views} if views is not None else {})}
    for index in indices[:warmup]:
        shipped[index]  # noqa: B018  (warm every reader's caches)
        for reference in references.values():
            reference[index]  # noqa: B018
    in_memory = reads_from_memory(dataset._ensure_reader())
    for name, reference in references.items():
        mismatched = [i for i in indices[:20] if not same_sample(shipped[i], reference[i])]
        if mismatched:
            raise RuntimeError(f"the {name} reader differs from LeRobot's own at indices {mismatched}")
    calls = [(i,) for i in indices[:samples]]
    reader_s, memory_s = time_interleaved(shipped.__getitem__, dataset.__getitem__, calls)
    views_s = None if views is None else time_each(views.__getitem__, calls)

    torch.manual_seed(seed)
    policy = make_policy(config, ds_meta=dataset.meta)
    preprocessor, _ = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=batch_size, shuffle=True, num_workers=0, drop_last=True,
        generator=torch.Generator().manual_seed(seed),
    )
    raw = []
    for batch in loader:
        raw.append(batch)
        if len(raw) == warmup + steps:
            break
    preprocess_s = time_each(preprocessor, [(batch,) for batch in raw])
    bench = BenchedPolicy("kadp", policy, *preset_optimizer(policy, config), raw, [], preprocessor)
    policy.train()
    timed = [(warmup + i,) for i in range(steps)]
    without_dropout = None
    if policy.config.camera_dropout > 0:
        # The same policy without camera dropout, stepped call by call beside it: what the
        # dropped cameras' frames cost when they are encoded anyway.
        torch.manual_seed(seed)
        reference_config = KADPConfig(device="cpu", robot=robot, image_camera_dropout=0.0)
        reference = make_policy(reference_config, ds_meta=dataset.meta)
        without_dropout = BenchedPolicy("kadp_no_camera_dropout", reference,
                                        *preset_optimizer(reference, reference_config), raw, [], preprocessor)
        reference.train()
    for index in range(warmup):
        bench.train_step(index)
        if without_dropout is not None:
            without_dropout.train_step(index)
    if without_dropout is None:
        update_s, reference_s = time_each(bench.train_step, timed), None
    else:
        update_s, reference_s = time_interleaved(bench.train_step, without_dropout.train_step, timed)

    per_sample = {"lerobot_reader": summarize_ms(reader_s), "in_memory": summarize_ms(memory_s)}
    if views_s is not None:
        per_sample["column_views"] = summarize_ms(views_s)
    preprocess = summarize_ms(preprocess_s)
    update = summarize_ms(update_s)
    shares = {
        name: (batch_size * row["median_ms"] + preprocess["median_ms"]) / update["median_ms"]
        for name, row in per_sample.items()
    }
    cloud = dataset.meta.features.get(POINTCLOUD_KEY)
    return {
        "settings": {
            "dataset_repo_id": repo_id, "dataset_root": root, "frames": len(dataset),
            "num_points": int(cloud["shape"][0]) if cloud is not None else 0,
            "video_keys": list(dataset.meta.video_keys), "batch_size": batch_size,
            "samples": samples, "steps": steps, "warmup": warmup, "seed": seed, "threads": torch.get_num_threads(),
            "delta_keys": sorted(delta_indices),
            "delta_rows_per_sample": sum(len(v) for v in delta_indices.values()),
            "in_memory_reading_active": in_memory,
        },
        "per_sample": per_sample,
        "reader_vs_in_memory": per_sample["lerobot_reader"]["median_ms"] / per_sample["in_memory"]["median_ms"],
        "reader_vs_views": (per_sample["lerobot_reader"]["median_ms"] / per_sample["column_views"]["median_ms"]
                            if "column_views" in per_sample else None),
        "preprocess_per_batch": preprocess,
        "update_per_batch": update,
        "camera_dropout": policy.config.camera_dropout,
        "update_per_batch_without_camera_dropout": None if reference_s is None else summarize_ms(reference_s),
        "loading_share_of_update": shares,
        "target_loading_share": TARGET_LOADING_SHARE,
        "seconds": round(time.perf_counter() - started, 1),
    }


def format_data_loading_table(figures: dict) -> str:
    """The figures as a short Markdown report: per-sample reads, the batch and the shares."""
    s = figures["settings"]
    batch = s["batch_size"]
    pre = figures["preprocess_per_batch"]["median_ms"]
    update = figures["update_per_batch"]["median_ms"]
    lines = [
        f"data loading vs KADP update: {s['frames']} frames of {s['dataset_repo_id']}, {s['num_points']} points, "
        f"{len(s.get('video_keys', []))} video(s), "
        f"batch {batch}, {s['delta_rows_per_sample']} delta rows per sample ({', '.join(s['delta_keys'])}), "
        f"{s['threads']} torch thread(s); medians",
        "",
        "| reader | ms / sample | ms / batch (+ preprocess) | share of update | target |",
        "|---|---|---|---|---|",
    ]
    for name, row in figures["per_sample"].items():
        per_batch = batch * row["median_ms"] + pre
        share = figures["loading_share_of_update"][name]
        verdict = "met" if share <= figures["target_loading_share"] else "not met"
        lines.append(f"| {name} | {row['median_ms']:.2f} | {per_batch:.1f} | {share:.2f} | "
                     f"<= {figures['target_loading_share']:.2f}: {verdict} |")
    lines += [
        "",
        f"KADP preprocess {pre:.1f} ms / batch; update {update:.1f} ms / batch; "
        f"LeRobot's reader / in memory: {figures['reader_vs_in_memory']:.1f}x"
        + (f", / column views: {figures['reader_vs_views']:.1f}x" if figures["reader_vs_views"] is not None else "")
        + f"; in-memory reading "
        f"{'active' if s['in_memory_reading_active'] else 'NOT active (LeRobot path)'}",
    ]
    reference = figures.get("update_per_batch_without_camera_dropout")
    if reference is not None:
        lines.append(f"camera dropout {figures['camera_dropout']:g}: update {update:.1f} ms / batch against "
                     f"{reference['median_ms']:.1f} without it, interleaved ({update / reference['median_ms']:.2f}x)")
    return "\n".join(lines)
