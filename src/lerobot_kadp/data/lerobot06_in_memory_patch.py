"""Serve small LeRobot datasets from memory inside lerobot-train (LeRobot 0.6).

Why this exists: LeRobot 0.6's ``DatasetReader`` sets a custom transform on its Hugging Face
table, and with ``datasets`` >= 4.4 every delta-timestamp query ``hf_dataset[key][rows]`` then
formats *every* column of those rows. On a point-cloud recording a KADP sample (2 observation
frames, 8 actions) converts 13 clouds to read 2, and reading a batch of 16 cost more CPU than
the update that used it (29 ms per sample, 1.15x the update on 2 cores;
``docs/results/training_throughput.md``). LeRobot fixed the query upstream after 0.6
(huggingface/lerobot pull request 4314), and the project targets 0.6. A camera recording pays
the same table cost and, with PyAV, a seek and a decode of each camera's video per sample.

When to remove it: the table part once the project requires a LeRobot release that contains
that fix (0.7 or later); :func:`install` already leaves any LeRobot other than 0.6 untouched.

What it does: :func:`install` (called when LeRobot's plugin discovery imports
``lerobot_policy_kadp``) wraps ``DatasetReader.get_item``. For a reader that is small (its Arrow
table plus its videos' decoded RGB frames under ``KADP_IN_MEMORY_DATASET_MAX_MB``, default 1024;
0 turns this off) and has no image-file, depth or image-transform features, the first read loads
every column once as a torch tensor, each video file is decoded once, whole, when a sample
first needs it (as uint8 frames, with PyAV, the decoder LeRobot falls back to), and later
samples are gathered from them. The sample is LeRobot's own: the same keys, the same padding
masks (from the reader's own ``_get_query_indices``), the same frames picked by the same
nearest-timestamp rule and tolerance, the same values. Before it is used, a reader's memory copy
is checked against LeRobot's reading on the first, middle and last frame; on any difference it
logs a warning and that reader keeps LeRobot's path, and a frame outside the tolerance sends its
sample through LeRobot's reader (which raises LeRobot's own error). Large datasets and other
LeRobot versions always keep LeRobot's path. Samples being identical, other policies that train
on such a dataset in the same process only read faster.
"""

from __future__ import annotations

import functools
import logging
import operator
import os
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import torch

MAX_MB_ENV = "KADP_IN_MEMORY_DATASET_MAX_MB"
"""Environment variable: the largest Arrow table (MB) held in memory per reader; 0 turns it off."""

DEFAULT_MAX_MB = 1024

_SUPPORTED_LEROBOT = "0.6."
"""The LeRobot release line whose reader this wraps (0.7 reads per-key column views itself)."""

_CACHE_ATTRIBUTE = "_kadp_in_memory"

logger = logging.getLogger(__name__)


class SampleSource(Protocol):
    """Where a sample's columns come from: one frame's row, and one column at several rows."""

    def row(self, idx: int) -> dict[str, Any]: ...

    def window(self, key: str, rows: list[int]) -> torch.Tensor: ...


class InMemoryColumns:
    """Every column of a Hugging Face table (except the task string) as one torch tensor each."""

    def __init__(self, hf_dataset) -> None:
        names = [name for name in hf_dataset.column_names if name != "task"]
        table = hf_dataset.with_format("torch", columns=names)[:]
        self.columns: dict[str, torch.Tensor] = {name: table[name] for name in names}

    def row(self, idx: int) -> dict[str, Any]:
        # Clones: a caller that edits its sample in place must not edit the table.
        return {name: column[idx].clone() for name, column in self.columns.items()}

    def window(self, key: str, rows: list[int]) -> torch.Tensor:
        return self.columns[key][rows]


class FrameOutsideTolerance(LookupError):
    """A queried timestamp has no decoded frame within the reader's tolerance."""


def closest_frames(
    frame_times: torch.Tensor, frames: torch.Tensor, query_times: list[float], tolerance_s: float
) -> torch.Tensor:
    """The frames nearest ``query_times`` (s), by LeRobot 0.6's rule: float32 distances, first minimum.

    Raises:
        FrameOutsideTolerance: a query's nearest frame is ``tolerance_s`` or more away.
    """
    distance = torch.cdist(torch.tensor(query_times)[:, None], frame_times[:, None], p=1)
    nearest, index = distance.min(1)
    if not bool((nearest < tolerance_s).all()):
        raise FrameOutsideTolerance(f"nearest frames {nearest.tolist()} s away, tolerance {tolerance_s} s")
    return frames[index]


def decode_whole_video(path) -> tuple[torch.Tensor, torch.Tensor]:
    """Every frame of ``path``'s first video stream: (times (N,) float32 s, frames (N, 3, H, W) uint8).

    Decoded with PyAV as LeRobot 0.6's PyAV reader decodes (RGB24, channels first); frames
    without a presentation time are skipped, as there.
    """
    import av

    times, frames = [], []
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        for frame in container.decode(stream):
            if frame.pts is None:
                continue
            times.append(float(frame.pts * stream.time_base))
            frames.append(torch.from_numpy(frame.to_ndarray(format="rgb24")).permute(2, 0, 1))
    if not frames:
        raise ValueError(f"{path} has no decodable video frame")
    return torch.tensor(times), torch.stack(frames)


class InMemoryVideos:
    """A reader's RGB videos, each file decoded once when first needed; frames served by timestamp."""

    def __init__(self, reader) -> None:
        self._reader = reader
        self._files: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}

    def frames(self, key: str, episode: int, times: list[float]) -> torch.Tensor:
        """Video ``key``'s frames at ``times`` (s from the episode's start) of ``episode``, as
        LeRobot's reader returns them: float32 in [0, 1], or uint8 when the reader returns uint8;
        (T, 3, H, W), or (3, H, W) for a single time, as LeRobot squeezes it.

        Raises:
            FrameOutsideTolerance: a time has no frame within the reader's tolerance.
        """
        reader, meta = self._reader, self._reader._meta
        path = reader.root / meta.get_video_file_path(episode, key)
        decoded = self._files.get(str(path))
        if decoded is None:
            decoded = self._files[str(path)] = decode_whole_video(path)
        start = meta.episodes[episode][f"videos/{key}/from_timestamp"]
        picked = closest_frames(*decoded, [start + t for t in times], reader._tolerance_s).squeeze(0)
        if reader._return_uint8:
            return picked
        return picked.type(torch.float32) / 255


def decoded_video_bytes(meta) -> int:
    """The RGB frames of every video of ``meta``'s dataset, decoded to uint8, in bytes."""
    total = 0
    for key in meta.video_keys:
        height, width, channels = meta.features[key]["shape"]
        total += int(meta.total_frames) * int(height) * int(width) * int(channels)
    return total


def read_sample(reader, source: SampleSource, idx: int, videos: InMemoryVideos | None = None) -> dict[str, Any]:
    """The sample LeRobot 0.6's ``DatasetReader.get_item`` returns for a dataset without image
    files, depth or image transforms: its columns from ``source``, its video frames from ``videos``.

    ``idx`` is relative to the (possibly episode-filtered) table, as in LeRobot; the delta
    windows and their ``*_is_pad`` masks come from the reader's own ``_get_query_indices``, and a
    video key's frames are those at its window's timestamps (without a window: the frame's own).

    Raises:
        FrameOutsideTolerance: a video has no frame within the reader's tolerance of a timestamp.
        ValueError: the dataset has videos and ``videos`` is None.
    """
    item = source.row(idx)
    episode = item["episode_index"].item()
    windows: dict[str, list[int]] = {}
    if reader.delta_indices is not None:
        query, padding = reader._get_query_indices(item["index"].item(), episode)
        to_relative = reader._absolute_to_relative_idx
        item.update(padding)
        for key, absolute in query.items():
            windows[key] = absolute if to_relative is None else [to_relative[i] for i in absolute]
            if key not in reader._meta.video_keys:
                item[key] = source.window(key, windows[key])
    if reader._meta.video_keys:
        if videos is None:
            raise ValueError(f"{reader._meta.repo_id} has videos {reader._meta.video_keys}; pass their frames' source")
        now = [item["timestamp"].item()]
        frames = {
            key: videos.frames(key, episode, source.window("timestamp", windows[key]).tolist() if key in windows else now)
            for key in reader._meta.video_keys
        }
        item = {**frames, **item}  # LeRobot's key order: the frames first
    item["task"] = reader._meta.tasks.iloc[item["task_index"].item()].name
    return item


def same_sample(first: dict[str, Any], second: dict[str, Any]) -> bool:
    """Whether two samples hold the same keys and equal values (tensors exactly, dtype included)."""
    if first.keys() != second.keys():
        return False
    for key, value in first.items():
        other = second[key]
        if isinstance(value, torch.Tensor):
            if not (
                isinstance(other, torch.Tensor)
                and value.dtype == other.dtype
                and value.shape == other.shape
                and torch.equal(value, other)
            ):
                return False
        elif value != other:
            return False
    return True


def max_table_bytes() -> int:
    """The cap from ``KADP_IN_MEMORY_DATASET_MAX_MB``; ValueError names the variable if it is not a number."""
    raw = os.environ.get(MAX_MB_ENV, str(DEFAULT_MAX_MB))
    try:
        megabytes = float(raw)
    except ValueError:
        raise ValueError(
            f"{MAX_MB_ENV} must be a number of megabytes (0 turns in-memory reading off), got {raw!r}"
        ) from None
    return int(max(megabytes, 0.0) * 1024 * 1024)


def ineligibility(reader) -> str | None:
    """Why ``reader`` must keep LeRobot's own path, or None if it can be read from memory."""
    meta = reader._meta
    if reader.hf_dataset is None:
        return "its table is not loaded"
    if meta.depth_keys:
        return "it has depth features"
    if set(meta.camera_keys) - set(meta.video_keys):
        return "it has cameras stored as image files"
    if getattr(reader, "_image_transforms", None) is not None:
        return "it has image transforms"
    cap = max_table_bytes()
    size = reader.hf_dataset.data.nbytes + decoded_video_bytes(meta)
    if size > cap:
        return f"its table and decoded videos ({size / 2**20:.0f} MB) are over {MAX_MB_ENV}={cap / 2**20:.0f}"
    return None


@dataclass
class MemoryCopy:
    """What a reader's samples are gathered from: its columns and its decoded videos."""

    columns: InMemoryColumns
    videos: InMemoryVideos

    def sample(self, reader, idx: int) -> dict[str, Any]:
        return read_sample(reader, self.columns, idx, self.videos)


def _memory_for(reader, shipped_get_item: Callable) -> MemoryCopy | None:
    """The reader's memory copy, built and checked on first use; None to keep LeRobot's path.

    Cached per loaded table: a reader whose table is reloaded (a dataset recorded further)
    builds a new copy.
    """
    cached = getattr(reader, _CACHE_ATTRIBUTE, None)
    if cached is not None and cached[0] is reader.hf_dataset:
        return cached[1]
    memory = None
    reason = ineligibility(reader)
    if reason is None:
        try:
            memory = MemoryCopy(InMemoryColumns(reader.hf_dataset), InMemoryVideos(reader))
            last = len(reader.hf_dataset) - 1
            for idx in sorted({0, last // 2, last}):
                if not same_sample(shipped_get_item(reader, idx), memory.sample(reader, idx)):
                    raise RuntimeError(f"frame {idx} differs from LeRobot's reading")
        except Exception as error:  # any surprise keeps LeRobot's own, slower, path
            logger.warning("lerobot_kadp: reading %s through LeRobot's reader: in-memory reading failed (%s)",
                           reader._meta.repo_id, error)
            memory = None
        else:
            videos = f", {len(reader._meta.video_keys)} videos decoded once" if reader._meta.video_keys else ""
            logger.info("lerobot_kadp: reading %s (%d frames, %.1f MB%s) from memory",
                        reader._meta.repo_id, last + 1, reader.hf_dataset.data.nbytes / 2**20, videos)
    setattr(reader, _CACHE_ATTRIBUTE, (reader.hf_dataset, memory))
    return memory


def reads_from_memory(reader) -> bool:
    """Whether ``reader``'s samples have been served from memory (after its first read)."""
    cached = getattr(reader, _CACHE_ATTRIBUTE, None)
    return cached is not None and cached[0] is reader.hf_dataset and cached[1] is not None


def shipped_get_item(reader, idx: int) -> dict[str, Any]:
    """LeRobot's own ``DatasetReader.get_item``, whether or not :func:`install` wrapped it."""
    from lerobot.datasets.dataset_reader import DatasetReader

    get_item = DatasetReader.get_item
    return getattr(get_item, "__wrapped__", get_item)(reader, idx)


def _install_then_rebuild(rebuild: Callable, args: tuple):
    """Unpickling hook: install the wrapper in this process, then rebuild the object as pickle would."""
    install()
    return rebuild(*args)


def _carry_install_through_pickling(dataset_class) -> None:
    """Make every unpickled ``dataset_class`` install the wrapper in its new process first.

    lerobot-train's DataLoader workers start by ``spawn`` (LeRobot's default
    ``dataloader_multiprocessing_context``): they import LeRobot but not this plugin, and get the
    dataset by unpickling it. The object's own pickled form is kept; only its rebuild step is
    routed through :func:`_install_then_rebuild`.
    """
    default_reduce = dataset_class.__reduce_ex__

    def __reduce_ex__(self, protocol):
        rebuilt = default_reduce(self, protocol)
        if isinstance(rebuilt, str):  # a global: nothing to rebuild
            return rebuilt
        return (_install_then_rebuild, (rebuilt[0], rebuilt[1]), *rebuilt[2:])

    __reduce_ex__._kadp_carries_install = True
    dataset_class.__reduce_ex__ = __reduce_ex__


def install() -> bool:
    """Wrap LeRobot 0.6's ``DatasetReader.get_item``; returns whether the wrapper is in place.

    Also makes pickled ``LeRobotDataset`` objects install it in the process that unpickles them
    (DataLoader workers). Idempotent. A no-op (False) on other LeRobot versions or if the
    reader's methods moved.
    """
    try:
        import lerobot
        from lerobot.datasets.dataset_reader import DatasetReader
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError:
        return False
    original = DatasetReader.get_item
    if getattr(original, "__wrapped__", None) is not None:
        return True
    if not lerobot.__version__.startswith(_SUPPORTED_LEROBOT) or not hasattr(DatasetReader, "_get_query_indices"):
        return False
    if not getattr(LeRobotDataset.__reduce_ex__, "_kadp_carries_install", False):
        _carry_install_through_pickling(LeRobotDataset)

    @functools.wraps(original)
    def get_item(self, idx):
        try:
            position = operator.index(idx)  # an int, a NumPy integer or a 0-d integer tensor
        except TypeError:
            return original(self, idx)
        memory = _memory_for(self, original)
        if memory is None:
            return original(self, idx)
        try:
            return memory.sample(self, position)
        except FrameOutsideTolerance:
            return original(self, idx)  # LeRobot's reader says what is wrong with this sample

    DatasetReader.get_item = get_item
    return True
