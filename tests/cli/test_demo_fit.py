"""``kadp-diagnose demo-fit`` on a real kadp-collect recording: a checkpoint trained on its frames
fits them closer than the same checkpoint untrained, with the same noise for both.

In-process (the probe's ``main``), since the training it compares is made here too.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from torch.utils.data import default_collate

from lerobot_kadp.benchmarks.data_loading import open_training_dataset
from lerobot_kadp.diagnostics.demo_fit import frame_losses, main, open_kadp


def _train_briefly(checkpoint, recording, steps: int = 30) -> None:
    """A few optimizer steps of ``checkpoint`` on ``recording``'s frames, saved in place."""
    policy, preprocessor = open_kadp(checkpoint)
    dataset = open_training_dataset("local/demo_fit", str(recording), policy.config)
    policy.train()
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-3)
    picks = np.random.default_rng(0)
    torch.manual_seed(0)
    for _ in range(steps):
        batch = preprocessor(default_collate([dataset[int(i)] for i in picks.choice(len(dataset), 8)]))
        loss, _ = policy.forward(batch)
        loss.backward()
        optimizer.step()
        optimizer.zero_grad()
        policy.update()
    policy.save_pretrained(checkpoint)


def test_a_checkpoint_trained_on_the_frames_fits_them_closer(pick_recording, tiny_checkpoint, tmp_path):
    fitted = tmp_path / "fitted"
    shutil.copytree(tiny_checkpoint, fitted)
    _train_briefly(fitted, pick_recording)
    output = tmp_path / "fit.json"
    main([str(pick_recording), str(tiny_checkpoint), str(fitted), "--samples", "24", "--batch-size", "8",
          "--output", str(output)])
    record = json.loads(output.read_text())
    assert record["command"].startswith("kadp-diagnose demo-fit") and record["seed"] == 0
    untrained, trained = record["losses"][str(tiny_checkpoint)], record["losses"][str(fitted)]
    assert trained["frames"] == untrained["frames"] == 24
    for weights in ("training_weights", "acting_weights"):
        assert trained[weights]["mean"] < 0.5 * untrained[weights]["mean"], weights

    # The same frames and seed give the same noise: a checkpoint's losses repeat exactly.
    policy, preprocessor = open_kadp(fitted)
    dataset = open_training_dataset("local/demo_fit", str(pick_recording), policy.config)
    first = frame_losses(policy, preprocessor, dataset, [0, 5, 9], batch_size=2, seed=3)
    assert torch.equal(first, frame_losses(policy, preprocessor, dataset, [0, 5, 9], batch_size=2, seed=3))


def test_other_policies_and_folders_are_refused_before_any_frame_is_read(pick_recording, tmp_path, capsys):
    act = tmp_path / "act"
    act.mkdir()
    (act / "config.json").write_text(json.dumps({"type": "act"}))
    with pytest.raises(SystemExit) as refused:
        main([str(pick_recording), str(act)])
    assert refused.value.code == 2 and "holds a 'act' policy" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(tmp_path), str(act)])
    assert "must be a LeRobotDataset folder (meta/info.json)" in capsys.readouterr().err
