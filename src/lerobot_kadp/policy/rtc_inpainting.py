"""Real-time chunking (RTC) for KADP: a new chunk that starts where the last one is still going.

``lerobot-rollout --inference.type=rtc`` computes the next chunk in a background thread
while the robot keeps executing the current one. When a chunk is asked for, it passes

* ``prev_chunk_left_over``: the rows of the last chunk not yet executed, exactly as
  :meth:`~lerobot_kadp.policy.modeling_kadp.KADPPolicy.predict_action_chunk` returned them
  (before the postprocessor: joint targets in radians, then the gripper command 0 / 1),
  padded with zero rows or cut to the RTC ``execution_horizon``;
* ``inference_delay`` d: ``ceil(latency * fps)``, the control steps the robot executes
  from that leftover while the new chunk is computed. LeRobot drops the new chunk's first
  d actions and executes the rest, so those d rows must be the leftover's, and the rest
  must continue from them.

Row i of the leftover is the chunk's executable step i, horizon step ``n_obs_steps - 1 + i``.
KADP predicts the clean sample at every DDIM step, so it inpaints that prediction
(a DDIM sample prediction, not a velocity field): after the network (and, in node space
under kinematic constraints, the IK of its prediction) has given the clean chunk, its
held steps are replaced by the leftover mapped into the diffused space (normalised
joints, nodes, poses, the gripper channel), the next few steps are pulled towards it by
weights falling linearly to zero over d more steps (the release ramp, so that the new
plan takes over without a jump), and the DDIM step re-noises the result to the next
noise level with its own noise estimate. The network sees the held values at every
noise level; DDIM's last step lands on the clean prediction, so the held steps end on the
leftover, up to the IK that turns them back into joints (warm-started at the leftover's
own joints, so it returns them within its tolerance). Every kinematic constraint and IK
of the action space still applies, and the policy's safety rule still shapes the result.

A zero row cannot be a Panda command (joint 4's range excludes 0) and is LeRobot's
padding: the robot ran out of commands and held its last one, so the leftover's last
real row is held over the remaining delay. An all-padding leftover, or d = 0, leaves the
sampling exactly as without RTC.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from lerobot_kadp.policy.gripper_channel import command_to_channel

ChunkIK = Callable[[slice, np.ndarray, bool], tuple[np.ndarray, np.ndarray]]
"""(horizon steps, warm start, chain) -> (joints (B, n, J), residual (B, n) metres) of those
steps' targets. With ``chain`` the warm start is one configuration per chunk (B, J) and
each step starts from the answer of the one before; without, one per step (B, n, J)."""


@dataclass(frozen=True)
class ChunkPrefix:
    """What RTC fixes of a new chunk, over its whole predicted horizon H.

    Attributes:
        joints: (B, H, J) radians, inside the joint limits: the leftover's joint targets at
            the horizon steps they cover (the held ones and the ramp), elsewhere the last
            covered step's (never used there: weight 0).
        gripper_channel: (B, H, 1) the leftover's gripper as the diffused channel (+1 / -1).
        weight: (H,) float32 in [0, 1]: 1 on the held steps, falling on the release ramp,
            0 where the new chunk is free.
        held: the horizon steps held exactly (``weight == 1``), a contiguous range.
    """

    joints: Tensor
    gripper_channel: Tensor
    weight: Tensor
    held: range

    @property
    def horizon(self) -> int:
        return int(self.weight.shape[0])

    def blend(self, clean: Tensor, target: Tensor) -> Tensor:
        """``clean`` (B, H, ...) moved towards ``target`` (same shape) by each step's weight.

        Held steps become ``target`` exactly, free steps stay ``clean`` exactly.
        """
        if clean.shape != target.shape or clean.shape[1] != self.horizon:
            raise ValueError(
                f"blend needs two (B, {self.horizon}, ...) tensors of one shape, got "
                f"{tuple(clean.shape)} and {tuple(target.shape)}"
            )
        weight = self.weight.to(clean).reshape(1, self.horizon, *([1] * (clean.ndim - 2)))
        blended = torch.lerp(clean, target.to(clean), weight)
        held = torch.zeros(self.horizon, dtype=torch.bool)
        held[self.held.start : self.held.stop] = True
        held = held.to(clean.device).reshape(weight.shape)
        return torch.where(held, target.to(clean), blended)

    def solve_in_segments(self, solve: ChunkIK, current_joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The IK of a whole chunk with the held steps warm-started at the leftover's joints.

        The steps before the held ones are chained from ``current_joints`` (B, J), as
        without RTC; the held steps each start from their own leftover configuration, so
        a target that is the leftover's own gives its joints back (no drift along the
        arm's self-motion); the steps after are chained from the last held answer.
        Returns joints (B, H, J) and residuals (B, H), metres.
        """
        first, stop = self.held.start, self.held.stop
        warm_held = self.joints[:, first:stop].detach().cpu().double().numpy()
        parts: list[tuple[np.ndarray, np.ndarray]] = []
        if first > 0:
            parts.append(solve(slice(0, first), np.asarray(current_joints, dtype=np.float64), True))
        parts.append(solve(slice(first, stop), warm_held, False))
        if stop < self.horizon:
            parts.append(solve(slice(stop, self.horizon), parts[-1][0][:, -1], True))
        return np.concatenate([q for q, _ in parts], axis=1), np.concatenate([r for _, r in parts], axis=1)


def _real_rows(leftover: Tensor) -> int:
    """Rows before the trailing all-zero rows (LeRobot's padding) of a (B, T, A) leftover."""
    nonzero = (leftover != 0).any(dim=-1).any(dim=0)  # (T,)
    rows = torch.nonzero(nonzero).flatten()
    return 0 if rows.numel() == 0 else int(rows[-1]) + 1


def release_weights(delay: int, covered: int, first: int, horizon: int) -> Tensor:
    """(H,) weights: 1 on the ``delay`` held steps from horizon step ``first``, then
    ``(2 delay - i) / (delay + 1)`` for leftover rows ``i`` in ``[delay, 2 delay)`` that the
    leftover covers (``i < covered``), 0 elsewhere."""
    weight = torch.zeros(horizon, dtype=torch.float32)
    for row in range(min(2 * delay, covered, horizon - first)):
        weight[first + row] = 1.0 if row < delay else (2 * delay - row) / (delay + 1)
    return weight


def prefix_from_leftover(
    leftover: Tensor | None,
    inference_delay: int,
    *,
    batch_size: int,
    horizon: int,
    first_executed: int,
    chunk_length: int,
    lower: Tensor,
    upper: Tensor,
) -> ChunkPrefix | None:
    """The :class:`ChunkPrefix` of an RTC call, or None when there is nothing to follow.

    Args:
        leftover: the last chunk's unexecuted actions, (T, J + 1) or (B, T, J + 1): joint
            targets (radians) then the gripper command, row 0 the next one due; trailing
            all-zero rows are padding. None: no previous chunk.
        inference_delay: d, the actions the robot executes from ``leftover`` while this
            chunk is computed, in ``[0, chunk_length]``.
        batch_size: B of the observation batch.
        horizon: H, the predicted horizon.
        first_executed: the horizon step of the chunk's first executable action.
        chunk_length: the actions the chunk returns (under RTC, every executable step of the horizon).
        lower, upper: (J,) joint limits, radians; the leftover's joints are clipped to them.

    Returns None when ``leftover`` is None, d is 0, or every row is padding: the sampling is
    then exactly the one without RTC.

    Raises:
        TypeError: d is not an integer, or ``leftover`` not a tensor.
        ValueError: d is outside ``[0, chunk_length]``, or ``leftover`` is not a finite
            (T, J + 1) / (B, T, J + 1) tensor with T >= 1 and this batch's B.
    """
    if isinstance(inference_delay, bool) or not isinstance(inference_delay, (int, np.integer)):
        raise TypeError(f"inference_delay must be an integer number of control steps, got {inference_delay!r}")
    delay = int(inference_delay)
    if not 0 <= delay <= chunk_length:
        raise ValueError(
            f"inference_delay must be in [0, {chunk_length}] (the actions one chunk holds: the horizon from "
            f"the current step on), got {delay}; a longer latency needs a longer horizon or a faster policy"
        )
    if leftover is None:
        return None
    num_joints = int(lower.shape[0])
    width = num_joints + 1
    expected = f"(T, {width}) or ({batch_size}, T, {width}) (T >= 1: joint targets, radians, then the gripper command)"
    if not isinstance(leftover, Tensor):
        raise TypeError(f"prev_chunk_left_over must be a torch.Tensor {expected}, got {type(leftover).__name__}")
    rows = leftover.detach().cpu().float()
    if rows.ndim == 2:
        rows = rows.unsqueeze(0).expand(batch_size, -1, -1)
    if rows.ndim != 3 or rows.shape[0] != batch_size or rows.shape[-1] != width or rows.shape[1] < 1:
        raise ValueError(f"prev_chunk_left_over must have shape {expected}, got {tuple(leftover.shape)}")
    if not bool(torch.isfinite(rows).all()):
        raise ValueError(f"prev_chunk_left_over {expected} must be finite; got NaN or inf")
    if delay == 0:
        return None
    covered = min(_real_rows(rows), horizon - first_executed)
    if covered == 0:
        return None
    rows = rows[:, :covered]
    if covered < delay:
        # The robot ran out of commands during the delay and held its last one.
        rows = torch.cat([rows, rows[:, -1:].expand(-1, delay - covered, -1)], dim=1)
        covered = delay
    joints = torch.clamp(rows[..., :num_joints], lower.float(), upper.float())
    gripper = command_to_channel(rows[..., num_joints:])
    # Over the horizon: the steps before the first executable one and after the last
    # covered one repeat the nearest row (weight 0 there).
    index = torch.clamp(torch.arange(horizon) - first_executed, 0, covered - 1)
    return ChunkPrefix(
        joints=joints[:, index],
        gripper_channel=gripper[:, index],
        weight=release_weights(delay, covered, first_executed, horizon),
        held=range(first_executed, first_executed + delay),
    )
