"""Record the pinned checkpoints and their chunks that ``tests/policy/test_pinned_behaviour.py`` checks.

Run once with the code whose behaviour is to be kept (``python tests/pinned/make_reference.py``):
for every action space it trains a tiny policy a few steps, folds the weights into the EMA
so that the averaged networks act, saves the checkpoint and records the chunk and the
training loss of fixed inputs. A refactor that keeps behaviour gives the same figures
from the same files.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from helpers.pinned_inputs import VARIANTS, fixed_observation, fixed_training_batch, make_tiny_policy  # noqa: E402


def main() -> None:
    for name, overrides in VARIANTS.items():
        policy = make_tiny_policy(**overrides)
        optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-3)
        torch.manual_seed(1)
        for _ in range(policy.config.ema_update_every):
            loss, _ = policy.forward(fixed_training_batch(policy))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            policy.update()
        policy.eval()
        folder = HERE / name
        policy.save_pretrained(folder)
        chunk = policy.predict_action_chunk(fixed_observation(policy), generator=torch.Generator().manual_seed(3))
        torch.manual_seed(4)
        loss, _ = policy.forward(fixed_training_batch(policy))
        (folder / "reference.json").write_text(
            json.dumps({"chunk": chunk.tolist(), "loss": float(loss.detach())}, indent=1) + "\n"
        )
        print(name, tuple(chunk.shape), float(loss), sum(p.numel() for p in policy.parameters()))


if __name__ == "__main__":
    main()
