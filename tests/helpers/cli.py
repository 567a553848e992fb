"""Running the project's console scripts for real: in subprocesses, as a user would, or (for
the refusals that come before any work) their installed entry points in this process."""

from __future__ import annotations

import io
import os
import shutil
import signal
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from importlib.metadata import entry_points
from pathlib import Path


def script(name: str) -> str:
    """The path of console script ``name`` installed beside this interpreter."""
    found = shutil.which(name, path=str(Path(sys.executable).parent))
    assert found, f"console script {name} is not installed next to {sys.executable}"
    return found


def run(*args: str, timeout: int = 600, extra_env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run a command to its end (one thread per process, headless rendering), capturing its output."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **(extra_env or {})}
    return subprocess.run(list(args), capture_output=True, text=True, timeout=timeout, env=env)


def run_entry_point(name: str, *args: str) -> subprocess.CompletedProcess:
    """Call console script ``name``'s installed entry point with ``args`` in this process.

    For a command's refusals, which must come before any work: the same ``main`` the script
    runs, without the seconds an interpreter takes to import torch and LeRobot. Its exit
    status, stdout and stderr come back as ``run``'s do; the environment, the SIGINT / SIGTERM
    handlers and the working folder are restored afterwards.
    """
    (entry,) = entry_points(group="console_scripts", name=name)
    main = entry.load()
    environ, cwd = dict(os.environ), os.getcwd()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    stdout, stderr = io.StringIO(), io.StringIO()
    try:
        with redirect_stdout(stdout), redirect_stderr(stderr):
            try:
                status = main(list(args))
            except SystemExit as exit:
                status = exit.code
                if isinstance(status, str):  # sys.exit("message"): printed to stderr, status 1
                    print(status, file=sys.stderr)
                    status = 1
    finally:
        os.environ.clear()
        os.environ.update(environ)
        os.chdir(cwd)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    return subprocess.CompletedProcess([name, *args], int(status or 0), stdout.getvalue(), stderr.getvalue())


def collect(root, *extra: str) -> subprocess.CompletedProcess:
    """``kadp-collect`` of PickCube-v0 with 128-point clouds into ``root``."""
    return run(
        script("kadp-collect"), "--task", "PickCube-v0", "--root", str(root), "--repo-id", "local/test_pick",
        "--num-points", "128", "--no-progress", *extra,
    )
