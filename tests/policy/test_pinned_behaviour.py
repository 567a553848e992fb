"""Behaviour pins: saved tiny checkpoints of every action space give the chunks and losses they gave
when they were recorded (``tests/pinned/make_reference.py``), so that a restructuring of the
policy's code keeps what it computes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from lerobot_kadp.policy.modeling_kadp import KADPPolicy
from helpers.pinned_inputs import VARIANTS, fixed_observation, fixed_training_batch

PINNED = Path(__file__).resolve().parents[1] / "pinned"


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_a_pinned_checkpoint_gives_its_recorded_chunk_and_loss(name):
    reference = json.loads((PINNED / name / "reference.json").read_text())
    # Saved before the networks moved under ``model.``: the old layout loads, every key accounted for.
    policy = KADPPolicy.from_pretrained(PINNED / name, strict=True)
    policy.eval()
    assert policy.config.action_space == ("node" if name.startswith("node") else name)
    chunk = policy.predict_action_chunk(fixed_observation(policy), generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(chunk, torch.tensor(reference["chunk"]), atol=1e-5, rtol=0)
    torch.manual_seed(4)
    with torch.no_grad():
        loss, _ = policy.forward(fixed_training_batch(policy))
    assert float(loss) == pytest.approx(reference["loss"], abs=1e-6)
