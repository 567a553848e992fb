"""kadp-experiment loses nothing finished: no half-written report or chart, finished runs adopted.

The report is rendered by the real ``kadp-experiment report`` in a subprocess that is
SIGKILLed at random instants; after each kill every file it writes is either its previous
complete version or the new complete one.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from PIL import Image

from helpers.cli import script
from lerobot_kadp.experiments.grid import (
    Cell,
    CellStillRunningError,
    cell_lock,
    finished_launch,
    launch_path,
    quickstart_command,
    quickstart_result_path,
    result_path,
    run_cell,
    write_report,
)

HOLDER = """
import sys, time
from lerobot_kadp.data.safe_files import WriterLock
with WriterLock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(600)
"""
"""Holds the writer lock of the folder argv[1] until killed."""


def _result(task: str, variant: str, seed: int, success: float) -> dict:
    """A cell's result file as run_cell writes it (the figures the report reads)."""
    return {
        "experiment_task": task, "variant": variant, "train_seed": seed, "success_rate_percent": success,
        "eval_episodes": 25, "episode_successes": [bool((seed + i) % 3) for i in range(25)],
        "chunk_metrics": {"command_ik_error_mm_mean": 0.01, "prediction_ik_error_mm_mean": 2.0,
                          "inference_s_per_chunk_median": 0.05},
        "training_samples_per_s": 60.0, "contacts": {"episodes": 25, "episodes_with_arm_contact": 1},
    }


def _write_results(output: Path, results: list[dict]) -> None:
    for result in results:
        cell = Cell(result["experiment_task"], result["variant"], result["train_seed"])
        path = result_path(output, cell)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result))


def _report_files(output: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in [output / "results.md", *sorted(output.glob("*.png"))]
            if path.is_file()}


def test_a_report_killed_at_random_instants_leaves_each_file_old_or_new_and_whole(tmp_path):
    seed = random.randrange(1 << 30)
    rng = random.Random(seed)
    output = tmp_path / "grid"
    _write_results(output, [_result("PickCube5-v0", "KADP", 1000, 80.0)])
    write_report(output)
    old = _report_files(output)
    _write_results(output, [_result("PickCube5-v0", "DP3-Joint", 1000, 60.0), _result("PickCube5-v0", "KADP", 1001, 90.0),
                            _result("PushButtonElbow-v0", "KADP", 1000, 70.0)])
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    command = [script("kadp-experiment"), "report", "--output", str(output)]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, env=environment, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    duration, new = time.perf_counter() - started, _report_files(output)
    assert set(new) == {"results.md", "success.png", "heatmap_PickCube5-v0.png"} and new != old
    for name, content in old.items():  # back to the old report, then re-render it and kill that
        (output / name).write_bytes(content)
    for _ in range(2):
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=environment)
        time.sleep(rng.uniform(0.4, 1.0) * duration)
        process.send_signal(signal.SIGKILL)
        process.wait()
        for name, content in _report_files(output).items():
            assert content in (old.get(name), new[name]), f"{name} half-written (random seed {seed})"
            if name.endswith(".png"):
                with Image.open(output / name) as image:
                    image.load()
        for name, content in old.items():
            (output / name).write_bytes(content)
    assert not [p for p in (output / "results").iterdir() if not p.name.endswith(".json")]


def test_a_cell_that_finished_while_its_grid_was_killed_is_adopted_not_run_again(tmp_path):
    """The grid died after kadp-quickstart had finished but before it wrote the cell's result file."""
    output, cell = tmp_path / "grid", Cell("PickCube-v0", "KADP", 1000)
    command = quickstart_command(output, cell, {"steps": 10})
    launch_path(output, cell).parent.mkdir(parents=True)
    launch_path(output, cell).write_text(json.dumps({"command": ["kadp-quickstart", *command[1:]], "commit": "abc",
                                                     "process_group": None}))
    quickstart_result_path(output, cell).parent.mkdir(parents=True)
    quickstart_result_path(output, cell).write_text(json.dumps({**_result("PickCube-v0", "KADP", 1000, 85.0),
                                                                "minutes": 12.5}))
    # Another command (other steps, say) is not the launch that finished; a retrain flag does not count.
    assert finished_launch(output, cell, quickstart_command(output, cell, {"steps": 20})) is None
    assert finished_launch(output, cell, quickstart_command(output, cell, {"steps": 10}, reuse_training=True))
    result = run_cell(output, cell, {"steps": 10})
    assert result["success_rate_percent"] == 85.0 and result["commit"] == "abc" and result["wall_minutes"] == 12.5
    assert json.loads(result_path(output, cell).read_text()) == result
    assert not launch_path(output, cell).exists()  # consumed: a forced rerun launches anew
    assert not (output / cell.task / f"{cell.name}.log").exists()  # nothing was run


def test_a_cell_still_running_from_a_killed_grid_is_not_launched_twice(tmp_path):
    output, cell = tmp_path / "grid", Cell("PickCube-v0", "KADP", 1000)
    orphan = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"], start_new_session=True)
    try:
        launch_path(output, cell).parent.mkdir(parents=True)
        launch_path(output, cell).write_text(json.dumps({"command": ["kadp-quickstart"], "commit": None,
                                                         "process_group": orphan.pid}))
        with pytest.raises(CellStillRunningError, match=rf"process group {orphan.pid}.*kill -- -{orphan.pid}"):
            run_cell(output, cell, {"steps": 10})
        assert not (output / cell.task / f"{cell.name}.log").exists()
    finally:
        os.killpg(orphan.pid, signal.SIGKILL)
        orphan.wait()


def test_a_cell_another_grid_runs_is_left_to_it_naming_it(tmp_path):
    """Two grids in one output folder: the second neither refuses the folder nor runs the first's cell."""
    output, cell = tmp_path / "grid", Cell("PickCube-v0", "KADP", 1000)
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(cell_lock(output, cell).folder)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        done = subprocess.run([script("kadp-experiment"), "run", "--tasks", "PickCube-v0", "--variants", "KADP",
                               "--seeds", "1000", "--output", str(output), "--no-progress"],
                              capture_output=True, text=True, timeout=600, check=False)
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"run by PID {holder.pid}" in done.stdout and "1 run(s) left to the other kadp-experiment" in done.stdout
    assert not (output / cell.task / f"{cell.name}.log").exists() and not launch_path(output, cell).exists()
    assert (output / "results.md").is_file() and not result_path(output, cell).exists()
