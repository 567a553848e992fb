"""Shared fixtures: kinematics objects are built once per test session (about 1 s each), and a
calibration folder for LeRobot's devices (kadp_sim, kadp_expert), kept out of HOME."""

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
