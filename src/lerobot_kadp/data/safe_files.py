"""Files that a kill at any instant leaves whole, and one writer per folder.

:func:`replace_atomically` makes a file beside its target and renames it over the target,
so a reader (or the next run) sees the old file or the new one, never a part of one.
:class:`WriterLock` lets one process at a time write a folder (a dataset, an experiment
grid); the kernel releases it when its holder dies, however it dies.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Self

PARTIAL_SUFFIX = ".partial"
"""Suffix of the temporary file a replacement is written to, in the target's own folder."""

LOCK_SUFFIX = ".lock"
"""Suffix of a folder's lock file, which lies beside the folder: ``<folder>.lock``."""


def fsync_path(path: Path) -> None:
    """Flush ``path`` to disk: a file's content, or a directory's entries (so that renames and
    new names in it survive a power cut)."""
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def partial_path(path: Path) -> Path:
    """The temporary ``<name>.partial`` beside ``path`` that :func:`replace_atomically` writes first."""
    return path.with_name(path.name + PARTIAL_SUFFIX)


def replace_atomically(path: Path, write: Callable[[Path], object]) -> Path:
    """Make ``path`` by ``write(temporary)`` in the same folder, then rename it over ``path``.

    The rename (``os.replace``) is atomic on one filesystem, so at every instant ``path`` is
    either its previous content or the complete new one; the temporary is flushed to disk
    before the rename and the folder after it, so a power cut leaves one of the two as well.
    ``write`` must create the file at the path it is given (it may pick the format by the
    caller's choice, not by that path's suffix, which is ``.partial``). Returns ``path``.

    Raises:
        Whatever ``write`` raises; then ``path`` is unchanged and the temporary removed.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = partial_path(path)
    try:
        write(temporary)
        fsync_path(temporary)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    fsync_path(path.parent)
    return path


def write_text_atomically(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` with :func:`replace_atomically`."""
    return replace_atomically(path, lambda temporary: temporary.write_text(text, encoding="utf-8"))


def lock_path(folder: Path) -> Path:
    """Where :class:`WriterLock` keeps ``folder``'s lock: ``<folder>.lock``, beside it."""
    return folder.with_name(folder.name + LOCK_SUFFIX)


class WriterBusyError(RuntimeError):
    """Another live process writes the folder; the message names its PID and command.

    Attributes:
        folder: the folder asked for.
        pid: the holder's process id (None when it could not be read).
        command: the holder's command line as it recorded it ("" when unknown).
    """

    def __init__(self, folder: Path, pid: int | None, command: str) -> None:
        self.folder, self.pid, self.command = folder, pid, command
        who = f"PID {pid}" if pid is not None else "a process whose PID could not be read"
        super().__init__(
            f"{folder} is being written by another process ({who}: {command or 'command unknown'}); "
            f"wait for it to end, or stop it{f' (kill {pid})' if pid is not None else ''}, then run again"
        )


_HELD: set[Path] = set()
"""Lock files this process holds: a POSIX record lock does not exclude its own process."""


class WriterLock:
    """One writer per folder: an exclusive POSIX record lock on ``<folder>.lock``.

    ``fcntl.lockf`` (not ``flock``) because a record lock belongs to the process alone: it
    is not inherited by forked children (a process pool's workers outlive a killed parent
    and would otherwise keep the folder locked), and the kernel drops it when the process
    ends, SIGKILL included, so a lock file left by a killed process blocks nobody. The
    holder writes its PID and command line into the file for the refusal message, and
    removes the file when it releases the lock. Use as a context manager.

    ``on_busy``: None refuses a lock another process holds (:class:`WriterBusyError`);
    a callable is told who holds it (the error it would have raised, for its message),
    once, and the lock is then waited for until that holder ends or releases it.
    """

    def __init__(self, folder: Path, on_busy: Callable[[WriterBusyError], object] | None = None) -> None:
        self.folder = Path(folder)
        self.path = lock_path(self.folder).absolute()
        self.on_busy = on_busy
        self.waited = False
        """Whether the last :meth:`acquire` waited for another holder first."""
        self._descriptor: int | None = None

    def acquire(self) -> Self:
        """Take the lock, at once or (with ``on_busy``) once its holder lets go; returns self.

        Raises:
            WriterBusyError: another live process holds it and there is no ``on_busy``, or
                this same process holds it (waiting would never end).
        """
        if self.path in _HELD:
            raise WriterBusyError(self.folder, os.getpid(), "this same process")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.waited = False
        while True:
            descriptor = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.lockf(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as error:
                if error.errno not in (errno.EACCES, errno.EAGAIN):
                    os.close(descriptor)
                    raise
                busy = WriterBusyError(self.folder, *_read_holder(descriptor))
                if self.on_busy is None:
                    os.close(descriptor)
                    raise busy from None
                if not self.waited:
                    self.on_busy(busy)
                    self.waited = True
                try:
                    fcntl.lockf(descriptor, fcntl.LOCK_EX)  # blocks until the holder lets go
                except BaseException:
                    os.close(descriptor)
                    raise
            # The previous holder may have removed the file between our open and our lock.
            try:
                current = os.stat(self.path).st_ino == os.fstat(descriptor).st_ino
            except FileNotFoundError:
                current = False
            if current:
                break
            os.close(descriptor)
        holder = json.dumps({"pid": os.getpid(), "command": shlex.join(sys.orig_argv)})
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, holder.encode(), 0)
        self._descriptor = descriptor
        _HELD.add(self.path)
        return self

    def release(self) -> None:
        """Remove the lock file and drop the lock (a no-op when not held)."""
        if self._descriptor is None:
            return
        self.path.unlink(missing_ok=True)  # while still held: a waiter re-checks the file it locked
        os.close(self._descriptor)
        self._descriptor = None
        _HELD.discard(self.path)

    def __enter__(self) -> Self:
        return self.acquire()

    def __exit__(self, *exc_info: object) -> None:
        self.release()


def _read_holder(descriptor: int, attempts: int = 5) -> tuple[int | None, str]:
    """The holder's (PID, command) from its lock file; it writes them just after locking."""
    for attempt in range(attempts):
        raw = os.pread(descriptor, 65536, 0)
        try:
            holder = json.loads(raw)
            return int(holder["pid"]), str(holder["command"])
        except (ValueError, KeyError, TypeError):
            if attempt < attempts - 1:
                time.sleep(0.05)
    return None, ""
