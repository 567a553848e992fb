"""``kadp-diagnose grasp-tolerance``: the expert aiming off, counted per offset.

A grasp aimed 16 mm short of the cube never reaches it, one aimed 5 mm to the side lifts it;
the record names the command, the commit and the seeds. A task without a cube is refused
before any episode runs.
"""

from __future__ import annotations

import json

import pytest
from helpers.cli import run, run_entry_point, script

@pytest.mark.e2e  # kadp-diagnose has its default-run test (pose-space-round-trip)
def test_offsets_are_counted_and_recorded(tmp_path):
    output = tmp_path / "tolerance.json"
    done = run(script("kadp-diagnose"), "grasp-tolerance", "--task", "SO101PickCube-v0", "--seeds", "1000-1001",
               "--offsets", "0,5", "16,0", "--output", str(output))
    assert done.returncode == 0, done.stderr
    record = json.loads(output.read_text())
    assert record["seeds"] == [1000, 1001] and record["command"].startswith("kadp-diagnose grasp-tolerance")
    successes = {(row["dx_mm"], row["dy_mm"]): row["successes"] for row in record["rows"]}
    assert successes == {(0.0, 5.0): 2, (16.0, 0.0): 0}


def test_a_task_without_a_cube_is_refused_before_any_episode():
    done = run_entry_point("kadp-diagnose", "grasp-tolerance", "--task", "OpenDoor-v0", "--seeds", "1000-1001")
    assert done.returncode == 2
    assert "OpenDoor-v0 has no cube" in done.stderr and "dx_mm" not in done.stdout
    bad = run_entry_point("kadp-diagnose", "grasp-tolerance", "--offsets", "5")
    assert bad.returncode == 2 and "an offset is 'dx,dy' in millimetres" in bad.stderr
