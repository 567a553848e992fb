"""Running the project's console scripts for real, in subprocesses, as a user would."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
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


def collect(root, *extra: str) -> subprocess.CompletedProcess:
    """``kadp-collect`` of PickCube-v0 with 128-point clouds into ``root``."""
    return run(
        script("kadp-collect"), "--task", "PickCube-v0", "--root", str(root), "--repo-id", "local/test_pick",
        "--num-points", "128", "--no-progress", *extra,
    )
