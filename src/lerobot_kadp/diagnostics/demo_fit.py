"""How closely KADP checkpoints fit their demonstrations: the training loss on recorded frames.

Each checkpoint's diffusion loss (the objective ``lerobot-train`` minimises) is computed on
the same frames of one dataset, with the same diffusion noise and timesteps for every
checkpoint, in evaluation mode (no random crops), with the weights the checkpoint acts with
(the EMA) and with the ones training left (the live weights). Two checkpoints of one task and action
space, for instance one read from the cloud and one from the cameras, can then be told
apart: a policy that fails on the very scenes it was trained on, with a loss several times
the other's, has not fitted its demonstrations (more samples, or a better reader, is what
it needs); one whose loss matches but whose closed loop still fails has fitted them and
drifts off them when acting.

    kadp-diagnose demo-fit DATA_ROOT CHECKPOINT [CHECKPOINT ...] --samples 160 --output fit.json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

DEFAULT_SAMPLES = 160
"""Frames drawn (without replacement) from the dataset when ``--samples`` is not given."""


def open_kadp(checkpoint: Path) -> tuple[Any, Any]:
    """(policy in eval mode on the CPU, its saved preprocessor) of a KADP ``pretrained_model`` folder.

    Raises:
        ValueError: the folder holds no policy, or a policy of another type (other losses
            are not comparable with KADP's).
    """
    config_file = checkpoint / "config.json"
    if not config_file.is_file():
        raise ValueError(f"{checkpoint} must be a saved policy folder (pretrained_model) with config.json")
    policy_type = json.loads(config_file.read_text()).get("type")
    if policy_type != "kadp":
        raise ValueError(f"{checkpoint} holds a {policy_type!r} policy; demo-fit compares KADP checkpoints")
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_kadp.policy.configuration_kadp import KADPConfig
    from lerobot_kadp.policy.modeling_kadp import KADPPolicy

    config = KADPConfig.from_pretrained(checkpoint)
    config.device = "cpu"
    policy = KADPPolicy.from_pretrained(checkpoint, config=config).eval()
    preprocessor, _ = make_pre_post_processors(
        policy_cfg=config, pretrained_path=str(checkpoint),
        preprocessor_overrides={"device_processor": {"device": "cpu"}},
    )
    return policy, preprocessor


def frame_losses(policy: Any, preprocessor: Any, dataset: Any, indices: list[int], batch_size: int,
                 seed: int) -> torch.Tensor:
    """The per-frame diffusion loss of ``policy`` on ``dataset[i]`` for ``i`` in ``indices``.

    Batch ``b`` draws its noise and timesteps after ``torch.manual_seed(seed + b)``, so every
    policy of the same action space and horizon sees the same ones on the same frames.
    """
    from torch.utils.data import default_collate

    losses = []
    for number, start in enumerate(range(0, len(indices), batch_size)):
        batch = preprocessor(default_collate([dataset[i] for i in indices[start:start + batch_size]]))
        torch.manual_seed(seed + number)
        with torch.no_grad():
            per_frame, _ = policy.forward(batch, reduction="none")
        losses.append(per_frame.reshape(-1))
    return torch.cat(losses)


@contextlib.contextmanager
def acting_weights(policy: Any):
    """Within the block, ``policy.forward`` computes its loss with the networks that act (the EMA
    once training has folded one), not the live ones it trains."""
    model = policy.model
    live = model.observation_encoder, model.unet
    encoder, unet = model.acting_networks()
    model.observation_encoder, model.unet = encoder, getattr(unet, "module", unet)  # a traced U-Net wraps the module
    try:
        yield
    finally:
        model.observation_encoder, model.unet = live


def summary(losses: torch.Tensor) -> dict[str, float]:
    """Mean, median and 90th percentile of per-frame losses."""
    return {"mean": float(losses.mean()), "median": float(losses.median()), "p90": float(losses.quantile(0.9))}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("data_root", type=Path, help="a LeRobotDataset folder (meta/info.json) every checkpoint reads")
    parser.add_argument("checkpoints", type=Path, nargs="+", help="KADP pretrained_model folders")
    parser.add_argument("--samples", type=int, default=DEFAULT_SAMPLES, help="frames drawn from the dataset")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0, help="seeds the frames drawn and the diffusion noise")
    parser.add_argument("--output", type=Path, default=None, help="also write the record as JSON here")
    args = parser.parse_args(argv)
    if not (args.data_root / "meta" / "info.json").is_file():
        parser.error(f"{args.data_root} must be a LeRobotDataset folder (meta/info.json)")
    if args.samples < 1 or args.batch_size < 1:
        parser.error("--samples and --batch-size must be at least 1")
    try:
        loaded = {str(path): open_kadp(path) for path in args.checkpoints}
    except ValueError as error:
        parser.error(str(error))
    spaces = {path: (policy.config.action_space, policy.config.horizon) for path, (policy, _) in loaded.items()}
    if len(set(spaces.values())) > 1:
        parser.error(f"losses compare only within one action space and horizon; got {spaces}")

    from lerobot_kadp.benchmarks.data_loading import open_training_dataset

    started = time.perf_counter()
    rows = {}
    for path, (policy, preprocessor) in loaded.items():
        dataset = open_training_dataset("local/demo_fit", str(args.data_root), policy.config)
        count = min(args.samples, len(dataset))
        indices = np.random.default_rng(args.seed).choice(len(dataset), count, replace=False).tolist()
        with acting_weights(policy):
            acting = frame_losses(policy, preprocessor, dataset, indices, args.batch_size, args.seed)
        live = frame_losses(policy, preprocessor, dataset, indices, args.batch_size, args.seed)
        rows[path] = {"acting_weights": summary(acting), "training_weights": summary(live),
                      "frames": count, "observation": policy.config.observation}
        print(json.dumps({"checkpoint": path, **rows[path]}), flush=True)
    if args.output is not None:
        from lerobot_kadp.diagnostics.probe_record import write_probe_record

        write_probe_record(args.output, "demo-fit", argv, {
            "data_root": str(args.data_root), "seed": args.seed, "losses": rows,
            "wall_s": round(time.perf_counter() - started, 1)})


if __name__ == "__main__":
    main()
