"""LeRobot 0.6 training-run checkpoint folders as a run leaves them, whole or killed midway."""

from __future__ import annotations

import json
from pathlib import Path


def write_checkpoint(train_dir: Path, step: int, whole: bool = True, steps: int = 3000) -> Path:
    """A checkpoint folder in LeRobot 0.6's layout of a run of ``steps`` steps, with real
    safetensors files; ``whole=False``: killed while it wrote the optimizer's state (the step and
    the RNG state are written first)."""
    import numpy as np
    from safetensors.numpy import save_file

    folder = train_dir / "checkpoints" / f"{step:06d}"
    model, state = folder / "pretrained_model", folder / "training_state"
    model.mkdir(parents=True)
    state.mkdir()
    (model / "train_config.json").write_text(json.dumps({"scheduler": {"type": "diffuser"}, "steps": steps}))
    save_file({"weight": np.zeros(64, np.float32)}, str(model / "model.safetensors"))
    (state / "training_step.json").write_text(json.dumps({"step": step}))
    save_file({"torch": np.zeros(16, np.uint8)}, str(state / "rng_state.safetensors"))
    save_file({"exp_avg": np.zeros(64, np.float32)}, str(state / "optimizer_state.safetensors"))
    if not whole:
        optimizer = (state / "optimizer_state.safetensors").read_bytes()
        (state / "optimizer_state.safetensors").write_bytes(optimizer[: len(optimizer) // 2])
        return folder
    (state / "optimizer_param_groups.json").write_text("[]")
    (state / "scheduler_state.json").write_text("{}")
    return folder
