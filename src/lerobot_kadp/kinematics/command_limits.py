"""The one safety rule for joint commands: finite, rate-limited, inside the limits, binary gripper.

Two places apply it, with the same code:

* the policy, to every chunk it returns, starting from the robot's current joints (so the
  first executed command is reachable in one control period, and every later one from the
  one before it);
* the output safety step of the postprocessor, to whatever reaches it, with no memory of
  earlier calls: a lone command is made finite (or refused) and clamped, a chunk (B, T, J)
  is also rate-limited along its time axis. Memory across calls would leak from one
  episode into the next, because LeRobot's evaluation resets the policy between episodes
  but never the processor pipelines.
"""

from __future__ import annotations

import torch
from torch import Tensor

GRIPPER_CLOSE_THRESHOLD = 0.5
"""A gripper command closes the gripper at or above this value (policy, safety step and env alike)."""


def limit_step(target: Tensor, reference: Tensor, max_step: Tensor) -> Tensor:
    """``target`` moved at most ``max_step`` (per joint) away from ``reference``."""
    max_step = max_step.to(target)
    return reference + torch.maximum(torch.minimum(target - reference, max_step), -max_step)


def safe_joint_chunk(
    chunk: Tensor, lower: Tensor, upper: Tensor, max_step: Tensor | None = None, reference: Tensor | None = None
) -> Tensor:
    """Joint commands (B, T, J) made safe to execute in order.

    Each step is made finite (a non-finite joint holds the previous step's value, the
    first step's holds ``reference``), moved at most ``max_step`` from the step before (the
    first from ``reference``, when given), and clamped to ``[lower, upper]``.

    Raises:
        ValueError: a non-finite value in the first step with no ``reference`` to hold:
            there is no safe command to send in its place.
    """
    if chunk.ndim != 3:
        raise ValueError(f"expected joint commands (B, T, J), got shape {tuple(chunk.shape)}")
    lower, upper = lower.to(chunk), upper.to(chunk)
    previous = None if reference is None else torch.maximum(torch.minimum(reference.to(chunk), upper), lower)
    steps = []
    for t in range(chunk.shape[1]):
        step = chunk[:, t]
        finite = torch.isfinite(step)
        if not bool(finite.all()):
            if previous is None:
                raise ValueError(
                    f"refusing a non-finite joint command {step.tolist()}: there is no earlier command to hold"
                )
            step = torch.where(finite, step, previous)
        if max_step is not None and previous is not None:
            step = limit_step(step, previous, max_step)
        previous = torch.maximum(torch.minimum(step, upper), lower)
        steps.append(previous)
    return torch.stack(steps, dim=1)


def binary_gripper(command: Tensor, threshold: float = GRIPPER_CLOSE_THRESHOLD) -> Tensor:
    """Gripper commands (B, T, 1) as 1.0 (close) at or above ``threshold``, else 0.0.

    A non-finite command keeps the step before; in the first step it opens (0.0), the
    gripper's resting state.
    """
    previous = torch.zeros_like(command[:, 0])
    steps = []
    for t in range(command.shape[1]):
        value = command[:, t]
        previous = torch.where(torch.isfinite(value), (value >= threshold).to(command.dtype), previous)
        steps.append(previous)
    return torch.stack(steps, dim=1)
