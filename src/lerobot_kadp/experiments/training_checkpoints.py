"""The checkpoints of a ``lerobot-train`` run: the one to resume from, and pruning them.

``lerobot-train`` writes checkpoint ``<output_dir>/checkpoints/<step>/`` (``pretrained_model/``
and ``training_state/``) in place, then points the ``last`` link at it by removing the old
link and making a new one. A process killed at any instant therefore leaves either ``last``
naming a whole checkpoint (a newer numbered folder may be half-written), or no ``last``:
killed between the link's removal and its replacement (the newest folder is whole), or
while it saved its first checkpoint (the only folder is not). :func:`resumable_checkpoint`
finds the checkpoint to continue from in every case; without ``last`` it checks each file
a resume reads (JSON that parses, safetensors whose data are all there).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

CHECKPOINTS_DIR = "checkpoints"
LAST_CHECKPOINT_LINK = "last"
PRETRAINED_MODEL_DIR = "pretrained_model"
TRAINING_STATE_DIR = "training_state"
TRAINING_STEP_FILE = "training_step.json"
TRAIN_CONFIG_FILE = "train_config.json"
TRAINING_STATE_FILES = ("training_step.json", "rng_state.safetensors", "optimizer_state.safetensors",
                        "optimizer_param_groups.json")
SCHEDULER_STATE_FILE = "scheduler_state.json"
"""LeRobot 0.6's names inside a training run's output folder (the scheduler's state is
saved last, when the run has a scheduler)."""


@dataclass(frozen=True)
class TrainingCheckpoint:
    """One whole checkpoint of a training run: its folder and the optimizer step it saved."""

    folder: Path
    step: int

    @property
    def train_config(self) -> Path:
        """The ``train_config.json`` that ``lerobot-train --config_path=... --resume=true`` reads."""
        return self.folder / PRETRAINED_MODEL_DIR / TRAIN_CONFIG_FILE

    @property
    def finished(self) -> bool:
        """Whether the run had reached its last step here (its config's ``steps``) when it saved it."""
        try:
            return self.step >= int(json.loads(self.train_config.read_text())["steps"])
        except (OSError, ValueError, KeyError, TypeError):
            return False


def last_policy_folder(train_dir: Path) -> Path:
    """``<train_dir>/checkpoints/last/pretrained_model``: the policy ``lerobot-eval --policy.path`` reads."""
    return train_dir / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK / PRETRAINED_MODEL_DIR


def _saved_step(folder: Path) -> int | None:
    """The step a checkpoint folder saved, or None when its training state is missing or unreadable."""
    try:
        return int(json.loads((folder / TRAINING_STATE_DIR / TRAINING_STEP_FILE).read_text())["step"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _readable(path: Path) -> bool:
    """Whether a JSON or safetensors file is whole: it parses, or all its tensors' bytes are there."""
    try:
        if path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix == ".safetensors":
            from safetensors import safe_open

            with safe_open(str(path), framework="numpy"):
                pass  # opening checks that the file covers every tensor the header lists
        return True
    except Exception:  # noqa: BLE001 - any failure to read means "not whole"
        return False


def is_whole_checkpoint(folder: Path) -> bool:
    """Whether ``folder`` holds every file a resume reads, each whole (see the module docstring)."""
    config = folder / PRETRAINED_MODEL_DIR / TRAIN_CONFIG_FILE
    if not _readable(config):
        return False
    state = folder / TRAINING_STATE_DIR
    wanted = list(TRAINING_STATE_FILES)
    if json.loads(config.read_text()).get("scheduler") is not None:
        wanted.append(SCHEDULER_STATE_FILE)
    files = [state / name for name in wanted] + [
        path for path in (folder / PRETRAINED_MODEL_DIR).iterdir() if path.suffix in (".json", ".safetensors")
    ]
    return all(path.is_file() and _readable(path) for path in files)


def resumable_checkpoint(train_dir: Path) -> TrainingCheckpoint | None:
    """The checkpoint a killed or finished ``lerobot-train`` run in ``train_dir`` continues from.

    ``last`` when it names a checkpoint (LeRobot moves it only after a whole save); else the
    numbered checkpoint with the highest step that :func:`is_whole_checkpoint`. None when the
    run saved no whole checkpoint.
    """
    checkpoints = train_dir / CHECKPOINTS_DIR
    last = checkpoints / LAST_CHECKPOINT_LINK
    if last.exists():
        folder = last.resolve()
        step = _saved_step(folder)
        if step is not None:
            return TrainingCheckpoint(folder, step)
    if not checkpoints.is_dir():
        return None
    numbered = sorted((f for f in checkpoints.iterdir() if f.name.isdigit()), key=lambda f: int(f.name), reverse=True)
    for folder in numbered:
        step = _saved_step(folder)
        if step is not None and is_whole_checkpoint(folder):
            return TrainingCheckpoint(folder, step)
    return None


def prune_checkpoints(train_dir: Path, keep: TrainingCheckpoint) -> list[Path]:
    """Remove every numbered checkpoint of ``train_dir`` but ``keep``; returns those removed.

    For a finished run: the intermediate checkpoints only served resuming. ``last`` is
    pointed at ``keep`` first (a link made beside it and renamed over it), so a kill at any
    instant leaves ``last`` naming a whole checkpoint.
    """
    checkpoints = train_dir / CHECKPOINTS_DIR
    last = checkpoints / LAST_CHECKPOINT_LINK
    if not last.exists() or last.resolve() != keep.folder.resolve():
        staged = checkpoints / f".{LAST_CHECKPOINT_LINK}.partial"
        staged.unlink(missing_ok=True)
        staged.symlink_to(keep.folder.name)
        staged.replace(last)
    removed = []
    for folder in sorted(checkpoints.iterdir()):
        if folder.name.isdigit() and folder.resolve() != keep.folder.resolve():
            shutil.rmtree(folder)
            removed.append(folder)
    return removed
