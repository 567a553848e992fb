"""A LeRobotDataset (v3) folder that gains whole episodes and stays readable whatever kills its writer.

LeRobot's writer keeps the footer of the open data file and the last episodes' metadata
in memory until ``finalize()``: a writer killed before that leaves a folder that
``LeRobotDataset`` cannot read. :class:`DurableDataset` therefore never writes into the
dataset folder itself. Each episode is written by LeRobot's own writer into a staging copy
beside it (``LeRobotDataset.resume`` on the copy, the frames, ``save_episode``,
``finalize``), and the finished copy then takes the dataset's place in one atomic
directory exchange (Linux ``renameat2(RENAME_EXCHANGE)``). At every instant the dataset
folder is the complete dataset before the episode or the complete dataset after it, with
its sidecar files (e.g. kadp-collect's progress file) committed in the same exchange.

The copy is cheap: LeRobot never rewrites a data, video or episodes-metadata file when it
resumes (it starts new ones), so those are hard links; only ``meta/info.json``,
``meta/stats.json``, ``meta/tasks.parquet`` and the sidecars, which it rewrites, are copied.
Starting new files on every resume leaves one data file and one video file per camera
for each episode (LeRobot reads such a folder as it reads one of few files); the
episodes metadata, which every resume reads, is merged back into one file each time, so
that the cost of an episode's write does not grow with the episodes before it.

Callers hold a :class:`~lerobot_kadp.data.safe_files.WriterLock` on the folder: two
writers of one dataset would exchange each other's work away.
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from lerobot_kadp.data.safe_files import (
    PARTIAL_SUFFIX,
    fsync_path,
    write_text_atomically,
)

STAGING_SUFFIX = ".kadp-staging"
"""The staging copy is ``.<name>.kadp-staging`` beside the dataset folder ``<name>``."""
PREVIOUS_SUFFIX = ".kadp-previous"
"""Where the fallback commit (no atomic exchange) parks the previous version for a moment."""
APPEND_ONLY_FOLDERS = (("data",), ("videos",), ("meta", "episodes"))
"""Folders whose files LeRobot writes once and never rewrites on resume: hard-linked, not copied."""

SVT_ENCODER_LOG_LEVEL = "1"
"""SVT-AV1 (LeRobot's default video encoder) reads its log level from ``SVT_LOG`` (0 fatal,
1 errors, 2 warnings, 3 information, its default): errors are kept; the configuration
banner and the warnings it prints on stderr for every encoded video (its preset mapping,
thread priorities it may not set) are not, since no setting here changes them. A level the
user set is left as it is."""

_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100


class DamagedDatasetError(RuntimeError):
    """The folder is not a dataset LeRobot can read; the message names the file and what is wrong."""


@dataclass(frozen=True)
class StoredDataset:
    """What a dataset folder really holds: ``episodes`` and ``frames`` (counts)."""

    episodes: int
    frames: int


def inspect_dataset(root: Path) -> StoredDataset:
    """Check, without reading the data, that LeRobot can open ``root``; return its counts.

    Every parquet file of ``data/`` and ``meta/episodes/`` must have its footer (the part a
    killed LeRobot writer never writes), their rows must add up to ``meta/info.json``'s
    totals, and every video file the episodes name must exist.

    Raises:
        DamagedDatasetError: a missing or unreadable file, or counts that disagree.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    from lerobot.datasets.utils import DATA_DIR, EPISODES_DIR, INFO_PATH

    try:
        info = json.loads((root / INFO_PATH).read_text())
    except (OSError, ValueError) as error:
        raise DamagedDatasetError(f"{root / INFO_PATH} cannot be read ({error})") from None

    def rows(folder: str, columns: list[str] | None = None) -> tuple[int, list]:
        total, tables = 0, []
        for path in sorted((root / folder).glob("*/*.parquet")):
            try:
                total += pq.read_metadata(path).num_rows
                if columns:
                    tables.append(pq.read_table(path, columns=columns))
            except (OSError, pa.ArrowException) as error:
                raise DamagedDatasetError(
                    f"{path} is not a complete parquet file ({error}); it was probably being written when "
                    "its writer was killed"
                ) from None
        return total, tables

    episodes, frames = int(info["total_episodes"]), int(info["total_frames"])
    if episodes == 0:
        return StoredDataset(0, 0)
    video_keys = [key for key, feature in info["features"].items() if feature["dtype"] == "video"]
    video_columns = [f"videos/{key}/{index}" for key in video_keys for index in ("chunk_index", "file_index")]
    listed, tables = rows(EPISODES_DIR, video_columns)
    stored_frames, _ = rows(DATA_DIR)
    if (listed, stored_frames) != (episodes, frames):
        raise DamagedDatasetError(
            f"{root} says it holds {episodes} episodes of {frames} frames ({INFO_PATH}), but its files hold "
            f"{listed} episodes and {stored_frames} frames"
        )
    for table in tables:
        for key in video_keys:
            for chunk, file in zip(table[f"videos/{key}/chunk_index"].to_pylist(),
                                   table[f"videos/{key}/file_index"].to_pylist()):
                path = root / info["video_path"].format(video_key=key, chunk_index=chunk, file_index=file)
                if not path.is_file():
                    raise DamagedDatasetError(f"{path}, a video the episodes metadata names, is missing")
    return StoredDataset(episodes, frames)


def _exchange(first: Path, second: Path) -> bool:
    """Swap two directories atomically (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(first), _AT_FDCWD, os.fsencode(second), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False  # e.g. a filesystem without the exchange (NFS)
    raise OSError(code, f"cannot exchange {first} and {second}: {os.strerror(code)}")


class DurableDataset:
    """A dataset folder written one whole episode at a time (see the module's docstring).

    ``repo_id`` is the dataset's LeRobot id, ``root`` its folder. The caller holds the
    folder's writer lock for as long as it uses this object.
    """

    def __init__(self, repo_id: str, root: Path) -> None:
        self.repo_id = repo_id
        self.root = Path(root).absolute()
        self.staging = self.root.with_name(f".{self.root.name}{STAGING_SUFFIX}")
        self.previous = self.root.with_name(f".{self.root.name}{PREVIOUS_SUFFIX}")

    def recover(self) -> None:
        """Undo what a killed writer left beside the dataset (its folder itself is always whole).

        A staging copy is never the dataset (an unfinished episode, or the version an
        exchange replaced): it is removed. The fallback commit's previous version is put
        back if the kill came between its two renames.
        """
        if self.previous.exists():
            if not self.root.exists():
                os.rename(self.previous, self.root)
            else:
                shutil.rmtree(self.previous)
        if self.staging.exists():
            shutil.rmtree(self.staging)

    def create(self, features: dict, fps: int, robot_type: str | None, use_videos: bool,
               sidecars: dict[str, str]) -> None:
        """Make the empty dataset with ``sidecars`` (file name -> text) in its folder, in one step.

        Raises:
            FileExistsError: the folder exists and is not empty.
        """
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        self.recover()
        if self.root.exists() and any(self.root.iterdir()):
            raise FileExistsError(f"{self.root} exists and is not empty")
        try:
            LeRobotDataset.create(
                self.repo_id, fps=fps, features=features, root=self.staging, robot_type=robot_type,
                use_videos=use_videos,
            ).finalize()
            self._write_sidecars(sidecars)
            _fsync_new_files(self.staging)
            os.replace(self.staging, self.root)  # onto nothing or an empty folder: atomic
            fsync_path(self.root.parent)
        except BaseException:
            shutil.rmtree(self.staging, ignore_errors=True)
            raise

    def append_episode(self, frames: Iterable[dict], sidecars: dict[str, str]) -> None:
        """Add one episode (``frames``: LeRobot ``add_frame`` dicts, task included) and ``sidecars``.

        Both land in the dataset folder together, or (if anything stops this call, a kill
        included) neither does. Videos are encoded in this process (no encoder processes
        that would outlive a killed writer), quietly: neither the datasets library's progress
        bar over the episode's rows nor the video encoder's per-video banner is printed.

        Raises:
            Whatever LeRobot raises for a frame that does not fit the features; the dataset
            folder is then unchanged.
        """
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
        from lerobot.utils.utils import SuppressProgressBars

        self.recover()
        os.environ.setdefault("SVT_LOG", SVT_ENCODER_LOG_LEVEL)
        try:
            _clone(self.root, self.staging)
            dataset = LeRobotDataset.resume(self.repo_id, root=self.staging)
            for frame in frames:
                dataset.add_frame(frame)
            with SuppressProgressBars():  # the datasets library's bar over each saved episode's rows
                dataset.save_episode(parallel_encoding=False)
                dataset.finalize()
            _forget_cached_metadata(dataset.meta.episodes)
            _merge_episodes_metadata(self.staging, dataset.meta.data_files_size_in_mb)
            self._write_sidecars(sidecars)
            _fsync_new_files(self.staging)
            self._commit()
        except BaseException:
            shutil.rmtree(self.staging, ignore_errors=True)
            raise
        shutil.rmtree(self.staging)  # the version the exchange replaced

    def write_sidecar(self, name: str, text: str) -> None:
        """Replace one sidecar file of the dataset folder atomically (no new episode)."""
        write_text_atomically(self.root / name, text)

    def _write_sidecars(self, sidecars: dict[str, str]) -> None:
        for name, text in sidecars.items():
            (self.staging / name).write_text(text, encoding="utf-8")

    def _commit(self) -> None:
        """Put the finished staging copy in the dataset's place; the old version ends at the staging path."""
        if not _exchange(self.staging, self.root):
            os.rename(self.root, self.previous)  # not atomic: recover() puts it back after a kill here
            os.rename(self.staging, self.root)
            os.rename(self.previous, self.staging)
        fsync_path(self.root.parent)


def _append_only(relative: Path) -> bool:
    return any(relative.parts[: len(folder)] == folder for folder in APPEND_ONLY_FOLDERS)


def _clone(source: Path, target: Path) -> None:
    """``target`` as a copy of ``source``: append-only files hard-linked, the rest copied, no temporaries."""
    for folder, _, names in os.walk(source):
        relative = Path(folder).relative_to(source)
        (target / relative).mkdir(parents=True)
        for name in names:
            if name.endswith(PARTIAL_SUFFIX):
                continue  # a replacement a killed writer never finished
            if _append_only(relative):
                os.link(Path(folder) / name, target / relative / name)
            else:
                shutil.copy2(Path(folder) / name, target / relative / name)


def _merge_episodes_metadata(root: Path, size_limit_mb: float) -> None:
    """Make ``root``'s episodes metadata one file again, as a LeRobot recording in one session has.

    A resumed LeRobot writer starts a new ``meta/episodes`` file, and ``LeRobotDataset.resume``
    reads every one of them, at some 50 ms a file: left alone, the write of episode N would
    take N times that. The files' rows (one per episode, in order) are written as one
    file, ``chunk-000/file-000``, whose ``meta/episodes/chunk_index`` and ``file_index``
    columns then say so; the old names are unlinked first (they are hard links shared with
    the dataset, which must not change). Nothing is merged when the files' columns differ
    or the merged file would pass LeRobot's file size limit (``size_limit_mb``).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from lerobot.datasets.utils import DEFAULT_EPISODES_PATH, EPISODES_DIR

    paths = sorted((root / EPISODES_DIR).glob("*/*.parquet"))
    if len(paths) < 2 or sum(path.stat().st_size for path in paths) >= size_limit_mb * 1024**2:
        return
    try:
        table = pa.concat_tables([pq.read_table(path) for path in paths])
    except pa.ArrowInvalid:
        return  # schemas that differ: leave LeRobot's files as they are
    episodes = table["episode_index"].to_pylist()
    if episodes != list(range(episodes[0], episodes[0] + len(episodes))):
        return
    for name in ("meta/episodes/chunk_index", "meta/episodes/file_index"):
        column = table.schema.get_field_index(name)
        table = table.set_column(column, name, pa.array([0] * len(table), type=table.schema.field(name).type))
    merged = root / DEFAULT_EPISODES_PATH.format(chunk_index=0, file_index=0)
    temporary = merged.with_name(merged.name + PARTIAL_SUFFIX)
    pq.write_table(table, temporary, compression="snappy")
    for path in paths:
        path.unlink()
    temporary.rename(merged)
    for folder in {path.parent for path in paths} - {merged.parent}:
        folder.rmdir()


def _forget_cached_metadata(episodes) -> None:
    """Remove the Hugging Face ``datasets`` cache of the staging copy's episodes metadata.

    ``LeRobotDataset.resume`` loads ``meta/episodes`` through ``datasets``, which caches an
    Arrow copy per list of file paths; the staging copy's list changes with every episode,
    so without this the cache would grow by a copy of all episodes' metadata per episode.
    Only the copies named by ``episodes.cache_files`` go: each one's folder, the builder's
    lock files of that fingerprint beside it, and the folders above them once empty.
    """
    for entry in getattr(episodes, "cache_files", None) or []:
        folder = Path(entry["filename"]).parent  # <cache>/parquet/<config>/<version>/<fingerprint>
        shutil.rmtree(folder, ignore_errors=True)
        for lock in folder.parent.glob(f"{folder.name}*.lock"):
            lock.unlink(missing_ok=True)
        for parent in (folder.parent, folder.parent.parent):  # <version>, then <config>, once empty
            try:
                parent.rmdir()
            except OSError:
                break


def _fsync_new_files(root: Path) -> None:
    """Flush every file written (not hard-linked) under ``root``, then every folder, to disk."""
    folders = []
    for folder, _, names in os.walk(root):
        folders.append(Path(folder))
        for name in names:
            path = Path(folder) / name
            if os.stat(path).st_nlink == 1:
                fsync_path(path)
    for folder in reversed(folders):
        fsync_path(folder)
