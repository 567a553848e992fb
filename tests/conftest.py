"""Shared fixtures: kinematics objects are built once per test session (about 1 s each), a
calibration folder for LeRobot's devices (kadp_sim, kadp_expert), kept out of HOME, one
two-episode PickCube recording that the data-reading tests share (read only) and one tiny
untrained point-cloud checkpoint (read only)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lerobot_kadp.kinematics import RobotKinematics, load_robot


@pytest.fixture(scope="session")
def panda() -> RobotKinematics:
    return load_robot("panda", nodes="node8")


@pytest.fixture(scope="module")
def calibration_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("calibration")  # LeRobot's devices make one on construction


@pytest.fixture(scope="session")
def pick_recording(tmp_path_factory) -> Path:
    """A two-episode PickCube-v0 recording (128 points) made by the real kadp-collect; read only."""
    from helpers.cli import collect

    root = tmp_path_factory.mktemp("pick_recording") / "pick"
    done = collect(root, "--episodes", "2")
    assert done.returncode == 0, done.stderr
    return root


@pytest.fixture(scope="session")
def camera_recording(tmp_path_factory) -> Path:
    """Two PushButtonElbow-v0 episodes (repo id ``local/test_cams``) with a front and a wrist
    camera as video, no cloud, made by the real kadp-collect; read only. 48 x 48 pixels: about
    the smallest frame KADP's camera encoder takes after its crop."""
    from helpers.cli import run, script

    root = tmp_path_factory.mktemp("camera_recording") / "cams"
    done = run(
        script("kadp-collect"), "--task", "PushButtonElbow-v0", "--episodes", "2", "--num-points", "0",
        "--cameras", "front,wrist", "--image-size", "48", "--root", str(root), "--repo-id", "local/test_cams",
        "--no-progress",
    )
    assert done.returncode == 0, done.stderr
    return root


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """:func:`helpers.checkpoints.save_tiny_checkpoint`, once per session; read only."""
    from helpers.checkpoints import save_tiny_checkpoint

    return save_tiny_checkpoint(tmp_path_factory.mktemp("tiny_checkpoint") / "pretrained_model")
