"""Which checkpoint a killed lerobot-train run resumes from, and pruning a finished run's."""

from __future__ import annotations

import json
from pathlib import Path

from helpers.training_runs import write_checkpoint

from lerobot_kadp.experiments.training_checkpoints import (
    TrainingCheckpoint,
    is_whole_checkpoint,
    prune_checkpoints,
    resumable_checkpoint,
)


def point_last_at(train_dir: Path, folder: Path) -> None:
    last = train_dir / "checkpoints" / "last"
    last.unlink(missing_ok=True)
    last.symlink_to(folder.name)


def test_last_names_the_checkpoint_even_when_a_newer_one_is_half_written(tmp_path):
    second = write_checkpoint(tmp_path, 2000)
    write_checkpoint(tmp_path, 1000)
    write_checkpoint(tmp_path, 3000, whole=False)  # killed while lerobot-train saved it
    point_last_at(tmp_path, second)
    found = resumable_checkpoint(tmp_path)
    assert found == TrainingCheckpoint(second.resolve(), 2000)
    assert found.train_config == second.resolve() / "pretrained_model" / "train_config.json"


def test_without_last_the_newest_whole_checkpoint_is_taken(tmp_path):
    """Killed between removing ``last`` and making it again: the newest whole folder."""
    write_checkpoint(tmp_path, 1000)
    second = write_checkpoint(tmp_path, 2000)
    write_checkpoint(tmp_path, 3000, whole=False)
    assert resumable_checkpoint(tmp_path) == TrainingCheckpoint(second, 2000)


def test_a_run_killed_before_its_first_checkpoint_was_whole_has_none(tmp_path):
    assert resumable_checkpoint(tmp_path) is None
    first = write_checkpoint(tmp_path, 1000, whole=False)
    assert resumable_checkpoint(tmp_path) is None
    assert not is_whole_checkpoint(first)
    (first / "training_state" / "optimizer_state.safetensors").unlink()
    assert not is_whole_checkpoint(first)


def test_a_checkpoint_is_whole_without_a_scheduler_state_only_when_the_run_has_no_scheduler(tmp_path):
    folder = write_checkpoint(tmp_path, 1000)
    assert is_whole_checkpoint(folder)
    (folder / "training_state" / "scheduler_state.json").unlink()
    assert not is_whole_checkpoint(folder)
    (folder / "pretrained_model" / "train_config.json").write_text(json.dumps({"scheduler": None}))
    assert is_whole_checkpoint(folder)


def test_pruning_keeps_the_last_checkpoint_and_points_last_at_it(tmp_path):
    first, second = write_checkpoint(tmp_path, 1000), write_checkpoint(tmp_path, 2000)
    point_last_at(tmp_path, first)  # e.g. the last link was not yet moved to the final checkpoint
    keep = TrainingCheckpoint(second, 2000)
    assert prune_checkpoints(tmp_path, keep) == [first]
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["002000", "last"]
    assert resumable_checkpoint(tmp_path) == TrainingCheckpoint(second.resolve(), 2000)
    assert not list((tmp_path / "checkpoints").glob(".*"))  # the staged link was renamed into place


def test_a_run_is_finished_at_the_checkpoint_of_its_last_step_only(tmp_path):
    write_checkpoint(tmp_path / "killed", 2000)
    assert not resumable_checkpoint(tmp_path / "killed").finished
    write_checkpoint(tmp_path / "done", 3000)
    assert resumable_checkpoint(tmp_path / "done").finished
