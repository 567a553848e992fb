"""kadp-viz and kadp-bench env through their real CLIs."""

from __future__ import annotations

import pytest

import json

import numpy as np

from helpers.cli import run, run_entry_point, script
from helpers.cli import collect

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_viz_renders_an_env_observation(tmp_path):
    out = tmp_path / "obs.png"
    done = run(script("kadp-viz"), "--task", "PickCube-v0", "--seed", "2", "--output", str(out))
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == PNG_SIGNATURE and out.stat().st_size > 10_000


@pytest.mark.e2e
def test_viz_renders_a_dataset_frame_and_a_rerun_recording(tmp_path):
    root = tmp_path / "pick"
    assert collect(root, "--episodes", "1").returncode == 0
    png, rrd = tmp_path / "frame.png", tmp_path / "episode.rrd"
    done = run(
        script("kadp-viz"), "--root", str(root), "--repo-id", "local/test_pick", "--frame", "3",
        "--output", str(png), "--rerun", str(rrd),
    )
    assert done.returncode == 0, done.stderr
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert rrd.stat().st_size > 1_000


def test_viz_rejects_two_sources_and_unknown_tasks(tmp_path):
    both = run_entry_point("kadp-viz", "--task", "PickCube-v0", "--root", str(tmp_path))
    assert both.returncode == 2 and "exactly one source" in both.stderr
    unknown = run_entry_point("kadp-viz", "--task", "Juggle-v0")
    assert unknown.returncode == 2 and "known" in unknown.stderr


def test_skeleton_connects_base_arm_and_fingers():
    from lerobot_kadp.visualization import skeleton_polylines

    names = ("j1", "j2", "finger_left", "finger_right")
    nodes = np.arange(12, dtype=float).reshape(4, 3)
    strips = skeleton_polylines(nodes, names)
    np.testing.assert_array_equal(strips[0], np.vstack([np.zeros(3), nodes[:2]]))
    assert len(strips) == 4  # arm, two finger links, across the fingers


@pytest.mark.e2e
def test_bench_env_prints_rates_next_to_physics(tmp_path):
    out = tmp_path / "env.json"
    done = run(
        script("kadp-bench"), "--json", "--output", str(out), "env", "--tasks", "PickCube-v0",
        "--steps", "10", "--resolution", "16", "16", "--num-points", "64",
    )
    assert done.returncode == 0, done.stderr
    figures = json.loads(out.read_text())
    row = figures["tasks"][0]
    assert row["task"] == "PickCube-v0" and not figures["failed"]
    assert row["control_steps_per_s"] > 0 and row["physics_only_steps_per_s"] > row["control_steps_per_s"]
    assert 0 < row["ratio_control_vs_physics"] < 1
