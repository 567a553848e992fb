"""KADP's optimizer preset: AdamW with PyTorch's fused kernel where the parameters allow it.

On a CPU, ``torch.optim.AdamW`` defaults to its per-tensor loop: for the ``cpu`` preset's
267 parameter tensors that loop took about 40 ms of a 160 ms training step, while the
fused kernel does the same update (same math, same state dict) in about 4 ms. LeRobot's
own ``AdamWConfig`` never asks for it, so KADP registers this variant as its preset.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from lerobot.optim import AdamWConfig
from lerobot.optim.optimizers import OptimizerConfig

FUSED_DEVICE_TYPES = ("cpu", "cuda")
"""Devices whose fused AdamW kernel every supported PyTorch has."""


@OptimizerConfig.register_subclass("kadp_adamw")
@dataclass
class KADPAdamWConfig(AdamWConfig):
    """``AdamWConfig`` plus ``fused``: use the fused kernel when every parameter supports it.

    Parameters on another device (e.g. ``mps``) or of a non-float dtype fall back to the
    plain loop instead of failing.
    """

    fused: bool = True

    def build(self, params) -> torch.optim.Optimizer:
        params = list(params)
        kwargs = asdict(self)
        kwargs.pop("grad_clip_norm")
        kwargs["fused"] = self.fused and all(_fusable(p) for p in _tensors(params))
        return torch.optim.AdamW(params, **kwargs)


def _tensors(params: list) -> list[torch.Tensor]:
    """The tensors of a parameter list or of a list of parameter groups."""
    tensors: list[torch.Tensor] = []
    for entry in params:
        tensors.extend(entry["params"] if isinstance(entry, dict) else [entry])
    return tensors


def _fusable(tensor: torch.Tensor) -> bool:
    return tensor.device.type in FUSED_DEVICE_TYPES and tensor.is_floating_point()
