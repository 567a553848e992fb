"""Shared fixtures: kinematics objects are built once per test session (about 1 s each)."""

from __future__ import annotations

import pytest

from lerobot_kadp.kinematics import RobotKinematics, load_robot


@pytest.fixture(scope="session")
def panda() -> RobotKinematics:
    return load_robot("panda", nodes="node8")
