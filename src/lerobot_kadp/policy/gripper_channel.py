"""The gripper as one binary diffusion channel, shared by every action space.

The paper found discrete gripper control more effective than a continuous opening. Every
action space (nodes, joints, poses) diffuses its arm features and, beside them, one
gripper channel: +1 close, -1 open, the scale of the other normalised dimensions, so it
needs no statistics. This module is the one place that channel is made, noised, denoised
and turned back into a command.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import torch
from diffusers import DDIMScheduler, DDPMScheduler
from torch import Tensor

from lerobot_kadp.kinematics.command_limits import GRIPPER_CLOSE_THRESHOLD
from lerobot_kadp.stage_timing import DENOISER, stage

if TYPE_CHECKING:  # rtc_inpainting imports this module
    from lerobot_kadp.policy.rtc_inpainting import ChunkPrefix

Network = Callable[[Tensor, Tensor, Tensor], Tensor]
"""(noisy chunk (B, T, D + 1), timesteps (B,), observation tokens) -> predicted clean chunk."""


def command_to_channel(command: Tensor) -> Tensor:
    """Gripper command -> the diffused channel: +1 close (at or above the threshold), -1 open."""
    return torch.where(command >= GRIPPER_CLOSE_THRESHOLD, 1.0, -1.0).to(command.dtype)


def channel_to_command(channel: Tensor) -> Tensor:
    """Denoised channel -> command 1.0 (close) or 0.0 (open); the decision boundary is 0."""
    return (channel > 0).to(channel.dtype)


def noisy_channel(channel: Tensor, scheduler: DDPMScheduler, timesteps: Tensor) -> Tensor:
    """The channel's training input at ``timesteps`` (its own Gaussian noise, the arm's schedule)."""
    return scheduler.add_noise(channel, torch.randn_like(channel), timesteps)


class GripperRidingDenoiser:
    """The network seen from an arm's sampling loop, with the gripper channel riding along.

    The arm's loop (node space under kinematic constraints, or plain DDIM) owns the arm
    iterate and calls this once per denoising step with it; the gripper iterate lives here
    and is stepped by its own DDIM scheduler (same configuration, same timesteps) right
    after the shared prediction. DDIM's step is elementwise, so this is the step the whole
    concatenated chunk would take.

    With a real-time-chunking ``prefix`` the channel's predicted clean value is inpainted
    with the previous chunk's gripper before each step, as the arm's is by its loop.
    """

    def __init__(self, network: Network, tokens: Tensor, gripper_noise: Tensor, template: DDIMScheduler,
                 num_inference_steps: int, prefix: ChunkPrefix | None = None) -> None:
        self.network = network
        self.prefix = prefix
        self.tokens = tokens
        self.device = tokens.device
        self.gripper = gripper_noise.to(torch.float32)
        # DDIM's step keeps no state between calls: the arm's scheduler serves the channel too
        # (a fresh one per chunk cost 8 ms of configuration parsing).
        self.scheduler = template
        self.scheduler.set_timesteps(num_inference_steps)

    def __call__(self, arm: Tensor, timesteps: Tensor) -> Tensor:
        """arm (B, T, ...) noisy arm features -> their predicted clean value, same shape."""
        batch, horizon = arm.shape[:2]
        sample = torch.cat([arm.reshape(batch, horizon, -1), self.gripper], dim=-1)
        with stage(DENOISER):
            prediction = self.network(sample.to(self.device), timesteps.to(self.device), self.tokens).cpu().float()
        gripper = prediction[..., -1:]
        if self.prefix is not None:
            gripper = self.prefix.blend(gripper, self.prefix.gripper_channel)
        self.gripper = self.scheduler.step(gripper, int(timesteps[0]), self.gripper).prev_sample
        return prediction[..., :-1].reshape(arm.shape)
