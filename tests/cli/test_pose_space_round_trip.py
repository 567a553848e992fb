"""``kadp-diagnose pose-space-round-trip`` on a real kadp-collect recording, in a subprocess.

DP3-ERJ pins the redundant joint the demonstration had, so its pose round trip must give
back the recorded joints and the recorded success; a recording whose episodes' seeds cannot
be known is refused before any episode runs.
"""

from __future__ import annotations

import pytest

import json
import re
import shutil
import subprocess
from pathlib import Path

from helpers.cli import run, script


def round_trip(root: Path, *args: str) -> subprocess.CompletedProcess:
    return run(script("kadp-diagnose"), "pose-space-round-trip", str(root), "--task", "PickCube-v0", *args)


def test_erj_round_trip_gives_back_the_recorded_joints(pick_recording):
    done = round_trip(pick_recording, "--spaces", "ee", "erj", "--episodes", "2")
    assert done.returncode == 0, done.stderr
    summary = {line.split(":")[0].strip(): line for line in done.stdout.splitlines() if "% of" in line}
    assert set(summary) == {"recorded", "ee", "erj"}
    assert "100.0% of 2" in summary["recorded"]
    assert "100.0% of 2" in summary["erj"]
    erj_deviation = float(re.search(r"deviation ([0-9.]+) rad", summary["erj"]).group(1))
    assert erj_deviation < 0.01
    # The summaries come in the order of --spaces, so the last per-node line is DP3-ERJ's.
    node_lines = [line for line in done.stdout.splitlines() if "deviation per node (cm)" in line]
    assert len(node_lines) == 2
    erj_node_cm = [float(v) for v in re.findall(r"[a-z0-9_]+ ([0-9.]+)", node_lines[-1].split(":", 1)[1])]
    assert len(erj_node_cm) == 8 and max(erj_node_cm) < 0.1


@pytest.mark.e2e
def test_recording_with_discarded_attempts_is_refused(pick_recording, tmp_path):
    copy = tmp_path / "pick"
    shutil.copytree(pick_recording, copy)
    progress_path = copy / "kadp_collect.json"
    progress = json.loads(progress_path.read_text())
    progress["attempts"] = progress["kept"] + 1
    progress_path.write_text(json.dumps(progress))
    done = round_trip(copy, "--episodes", "1")
    assert done.returncode != 0
    assert "seeds are not consecutive" in done.stderr
    assert "episode" not in done.stdout
