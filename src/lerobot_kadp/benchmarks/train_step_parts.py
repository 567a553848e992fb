"""Where a KADP training step's time goes: each part timed on its own, on the step's own batches.

``kadp-bench policy`` times whole training steps of KADP and of LeRobot's diffusion policy;
this splits KADP's into the parts the policy adds up, each called alone on the same
preprocessed batches, interleaved round by round with the whole step so that all see the
same machine noise:

* ``observation_encoder``: the point-cloud (and camera) and state encoder, forward and backward;
* ``denoiser``: the U-Net on the step's noisy chunk and timesteps, forward and backward of the loss;
* ``forward_process``: the training pair, with FK of the noised joints under kinematic
  constraints and the IK-MLP's F_ik(A_0) where the policy uses it (no gradient flows there);
* ``optimizer``: gradient clipping, the optimizer's step and ``zero_grad``, the EMA fold;
* ``rest``: the whole step minus the parts (the batch's features, the loss and its report,
  autograd's bookkeeping between the parts).

The parts' medians need not add up to the whole step's median; ``rest`` is their difference.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
import torch.nn.functional as F

from lerobot_kadp.benchmarks.policy_variants import BenchedPolicy

PARTS: tuple[str, ...] = ("observation_encoder", "denoiser", "forward_process", "optimizer")
"""The timed parts, in the order the step runs them (``rest`` is derived)."""


def _inputs(variant: BenchedPolicy, index: int) -> tuple:
    """(clouds, states, images, joints, targets) of training batch ``index``, as ``forward`` reads them."""
    clouds, states, joints, targets, _, images = variant.policy.loss_inputs(
        variant.train_batches[index % len(variant.train_batches)]
    )
    return clouds, states, images, joints, targets


def part_functions(variant: BenchedPolicy) -> dict[str, Callable[[int], None]]:
    """The whole step and each of :data:`PARTS` of a KADP variant, as functions of the batch index."""
    model = variant.policy.model
    parameters = [p for group in variant.optimizer.param_groups for p in group["params"]]

    def encoder(index: int) -> None:
        clouds, states, images, _, _ = _inputs(variant, index)
        model.observation_encoder(clouds, states, images).square().mean().backward()
        variant.optimizer.zero_grad(set_to_none=True)

    def training_pair(index: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        _, _, _, joints, targets = _inputs(variant, index)
        timesteps = torch.randint(0, model.config.num_train_timesteps, (joints.shape[0],))
        with torch.no_grad():
            target, noisy = model.action_space.training_pair(targets, model._forward_map(targets, joints), timesteps)
        return target, noisy, timesteps

    pairs: dict[int, tuple] = {}  # the denoiser's inputs per batch, made once, outside its timing

    def denoiser(index: int) -> None:
        if index not in pairs:
            clouds, states, images, _, _ = _inputs(variant, index)
            with torch.no_grad():
                tokens = model.observation_encoder(clouds, states, images)
            pairs[index] = (*training_pair(index), tokens)
        target, noisy, timesteps, tokens = pairs[index]
        F.mse_loss(model.unet(noisy, timesteps, tokens), target).backward()
        variant.optimizer.zero_grad(set_to_none=True)

    def forward_process(index: int) -> None:
        training_pair(index)

    def optimizer(index: int) -> None:
        for parameter in parameters:
            parameter.grad = torch.zeros_like(parameter)
        torch.nn.utils.clip_grad_norm_(parameters, variant.grad_clip_norm)
        variant.optimizer.step()
        variant.optimizer.zero_grad(set_to_none=True)
        variant.policy.update()

    return {
        "whole_step": variant.train_step,
        "observation_encoder": encoder,
        "denoiser": denoiser,
        "forward_process": forward_process,
        "optimizer": optimizer,
    }


def measure_training_parts(variant: BenchedPolicy, steps: int, warmup: int) -> dict[str, float]:
    """Median seconds of the whole training step, of each of :data:`PARTS`, and ``rest``.

    Runs in training mode and leaves the variant acting, with its weights and optimizer state
    as they were (the parts take optimizer steps on zero gradients, which AdamW's weight
    decay still moves).
    """
    from lerobot_kadp.benchmarks.policy import time_round_robin

    saved = {k: v.clone() for k, v in variant.policy.state_dict().items()}
    optimizer_state = variant.optimizer.state_dict()
    variant.policy.train(True)
    functions = part_functions(variant)
    try:
        for function in functions.values():
            for index in range(warmup):
                function(index)
        timings = time_round_robin(functions, steps)
    finally:
        variant.policy.load_state_dict(saved)
        variant.optimizer.load_state_dict(optimizer_state)
        variant.policy.train(False)
        variant.policy.reset()
    medians = {name: float(np.median(values)) for name, values in timings.items()}
    medians["rest"] = medians["whole_step"] - sum(medians[name] for name in PARTS)
    return medians


def format_training_parts(name: str, medians: dict[str, float], reference_step_s: float | None) -> list[str]:
    """Table lines: each part in ms and as a share of the whole step (and of the reference's step)."""
    whole = medians["whole_step"]
    lines = [f"  {name} training step by part (medians, ms; share of its step"
             + ("; of diffusion's step)" if reference_step_s else ")")]
    for part in (*PARTS, "rest", "whole_step"):
        value = medians[part]
        extra = f"  {value / reference_step_s:>5.0%} of diffusion's" if reference_step_s else ""
        lines.append(f"    {part:<20} {value * 1e3:>8.1f}  {value / whole:>5.0%}{extra}")
    return lines
