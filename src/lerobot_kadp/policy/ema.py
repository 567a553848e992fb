"""Exponential moving average of network weights, the weights a diffusion policy acts with.

Diffusion policies (Diffusion Policy, DP3) evaluate an EMA of the training weights: the
denoiser's output moves with every optimizer step, and averaging over the last few
hundred steps gives steadier actions than any single step's weights. The warm-up
schedule follows theirs: decay = 1 - (1 + step) ** -power, capped at ``max_decay``, so
early on the average follows the weights closely.
"""

from __future__ import annotations

import math

import torch
from torch import nn


def ema_decay(step: int, power: float = 0.75, max_decay: float = 0.9999) -> float:
    """Decay after ``step`` updates (0 at step 0: the average starts as a copy)."""
    if step <= 0:
        return 0.0
    return float(min(max_decay, 1.0 - (1.0 + step) ** -power))


def window_decay(last_step: int, window: int, power: float = 0.75, max_decay: float = 0.9999) -> float:
    """Decay of one update that folds the ``window`` steps ending at ``last_step`` at once.

    The product of the per-step decays: averaging every ``window`` steps with it gives
    exactly the per-step average whenever the weights held still over the window, and
    about it otherwise, since the average spans hundreds of steps. One update every few
    steps is what makes the average cheap: each costs a pass over every weight.
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    return float(math.prod(ema_decay(step, power, max_decay) for step in range(last_step - window + 1, last_step + 1)))


@torch.no_grad()
def update_ema(average: nn.Module, live: nn.Module, decay: float) -> None:
    """average <- decay * average + (1 - decay) * live for every parameter (buffers copied).

    One multi-tensor lerp instead of one call per tensor: the per-tensor loop cost about
    7 ms per training step on a CPU for the ``cpu`` preset's 267 tensors.
    """
    averaged = list(average.parameters())
    current = [p.detach() for p in live.parameters()]
    if len(averaged) != len(current):
        raise ValueError(f"the average has {len(averaged)} parameters, the live network {len(current)}")
    torch._foreach_lerp_(averaged, current, 1.0 - decay)
    for averaged, current in zip(average.buffers(), live.buffers(), strict=True):
        averaged.copy_(current)
