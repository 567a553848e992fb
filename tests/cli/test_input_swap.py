"""``kadp-diagnose input-swap``: the score says which input decides the action, a real camera
checkpoint is probed on a real two-camera recording, and bad input is refused before any policy runs.

In-process (the probe's ``main`` and its reader), on the session's camera recording.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from helpers.checkpoints import save_tiny_checkpoint
from lerobot_kadp.diagnostics.input_swap import OBSERVATIONS, STATE, IntentReader, main, pair_row, swap_score

FRONT, WRIST = "observation.images.front", "observation.images.wrist"
FRAME_SIZE = 48
"""The session camera recording's frame side (``camera_recording``)."""


def test_the_score_is_the_mixed_intents_place_between_the_two_episodes_intents():
    a, b = np.array([0.0, 0.0]), np.array([2.0, 0.0])
    assert swap_score(a, a, b) == 0.0 and swap_score(b, a, b) == 1.0
    assert swap_score(np.array([1.0, 5.0]), a, b) == pytest.approx(0.5)  # off the line: its projection
    assert np.isnan(swap_score(a, a, a))  # two equal intents leave nothing to measure


class WristFollower:
    """A one-step policy (not KADP) whose command is the arm's joints plus the wrist frame's mean
    brightness on every joint: only the wrist camera decides where it goes."""

    def __init__(self, joints: int) -> None:
        self.config = SimpleNamespace(type="wrist_follower", n_obs_steps=1, image_features={FRONT: None, WRIST: None})
        self.joints = joints

    def reset(self) -> None:
        pass

    def predict_action_chunk(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        joints = batch["observation.state"][:, :self.joints]
        command = joints + batch[WRIST].mean(dim=(1, 2, 3))[:, None]
        return torch.cat([command, torch.zeros(len(command), 1)], dim=1)[:, None].repeat(1, 6, 1)


def test_a_policy_led_by_its_wrist_camera_scores_one_there_and_zero_elsewhere(camera_recording):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/test_cams", root=camera_recording)
    joints = dataset.meta.features["action"]["shape"][0] - 1
    identity = lambda batch: batch  # noqa: E731
    reader = IntentReader(WristFollower(joints), identity, identity, identity, dataset, ahead=4)
    row = pair_row(reader, 0, 1, step=3)
    assert row["intent_gap"] > 0  # the two episodes' wrist frames differ
    scores = row["scores"]
    assert set(scores) == {STATE, FRONT, WRIST, OBSERVATIONS}
    assert scores[WRIST] == pytest.approx(1.0, abs=1e-3) and scores[OBSERVATIONS] == pytest.approx(1.0, abs=1e-3)
    assert scores[FRONT] == pytest.approx(0.0, abs=1e-3) and scores[STATE] == pytest.approx(0.0, abs=1e-3)


def test_a_camera_checkpoint_is_probed_on_a_recording_and_the_record_written(camera_recording, tmp_path):
    checkpoint = save_tiny_checkpoint(tmp_path / "pretrained_model", cameras=("front", "wrist"),
                                      image_size=FRAME_SIZE)
    output = tmp_path / "swap.json"
    main([str(camera_recording), str(checkpoint), "--pairs", "0-1", "--steps", "2", "--output", str(output)])
    record = json.loads(output.read_text())
    assert record["command"].startswith("kadp-diagnose input-swap") and record["task"] == "PushButtonElbow-v0"
    probed = record["checkpoints"][str(checkpoint)]
    assert [(row["a"], row["b"], row["step"]) for row in probed["rows"]] == [(0, 1, 2)]
    assert set(probed["median_scores"]) == {STATE, FRONT, WRIST, OBSERVATIONS}  # the cameras it reads, no cloud
    assert all(row["intent_gap"] >= 0 for row in probed["rows"])


def test_bad_pairs_steps_and_episodes_are_refused(camera_recording, tmp_path, capsys):
    for arguments, message in (
        (["--pairs", "1-1"], "two different episodes"),
        (["--pairs", "0-7"], "the recording holds episodes 0-1"),
        (["--steps", "9-2"], "--steps are episode steps"),
        (["--ahead", "0"], "--ahead must be >= 1"),
    ):
        with pytest.raises(SystemExit) as refused:
            main([str(camera_recording), str(tmp_path), *arguments])
        assert refused.value.code == 2 and message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(camera_recording), str(tmp_path)])
    assert "must be a saved policy folder" in capsys.readouterr().err
