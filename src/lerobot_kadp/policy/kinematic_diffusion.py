"""The kinematics-aware diffusion process of KADP (Section IV-B, Algorithms 1 and 2).

Noise lives in normalised joint space and reaches the network through FK, so every noisy
action A_k = FK(q_k) is a configuration the arm can take:

    training:  A_k = FK( sqrt(abar_k) * F_ik(A_0) + sqrt(1 - abar_k) * eps ),  loss MSE(A_0, mu(A_k))
    sampling:  predict A0_hat = mu(A_k); q0_hat = F_ik_opt(A0_hat) (mink, warm-started);
               DDIM step in joint space from (q_k, q0_hat); A_{k-1} = FK(q_{k-1}).

The joint iterate q_k is kept between steps, so IK(A_k) is q_k itself and each step needs
one IK, of the prediction, solved for the whole chunk in one batched call and warm-started
from the previous step's answer. With ``constrained=False`` (the paper's "w/o KC") the
process is plain diffusion in node space and IK runs once, at the end.

The network sees nodes in the shared workspace normalisation; F_ik during training is
either the IK-MLP or the dataset's own joints (``exact``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from diffusers import DDIMScheduler, DDPMScheduler

from lerobot_kadp.kinematics import RobotKinematics
from lerobot_kadp.policy.normalization import JointNormalizer, WorkspaceNormalizer

if TYPE_CHECKING:
    from lerobot_kadp.policy.rtc_inpainting import ChunkPrefix

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""(noisy normalised nodes (B, T, N, 3), timesteps (B,)) -> predicted A_0, same shape."""


def make_schedulers(num_train_timesteps: int, beta_schedule: str) -> tuple[DDPMScheduler, DDIMScheduler]:
    """(training, sampling) schedulers of every action space: DDPM noise, DDIM steps, and the
    network predicting the clean sample (DP3, Eq. 8)."""
    common = dict(
        num_train_timesteps=num_train_timesteps, beta_schedule=beta_schedule, clip_sample=False, prediction_type="sample",
    )
    return DDPMScheduler(**common), DDIMScheduler(**common)


@dataclass
class SampleResult:
    """Output of :meth:`KinematicDiffusion.sample`.

    Attributes:
        nodes: generated nodes, normalised, (B, T, N, 3) (the network's final prediction).
        joints: joint commands from IK of those nodes, radians, (B, T, J).
        ik_error: mean per-node distance between ``nodes`` and FK(``joints``), metres, (B,):
            how far the commands are from the nodes the chunk lands on (near 0 with
            constraints, by construction).
        prediction_ik_error: the same for the IK of the network's last prediction A0_hat,
            metres, (B,): the paper's IK error, how far the network's nodes are from any
            configuration (equal to ``ik_error`` without constraints, where they coincide).
    """

    nodes: torch.Tensor
    joints: torch.Tensor
    ik_error: torch.Tensor
    prediction_ik_error: torch.Tensor


class KinematicDiffusion:
    """Forward (training) and reverse (sampling) processes over node trajectories."""

    def __init__(
        self,
        robot: RobotKinematics,
        workspace: WorkspaceNormalizer,
        num_train_timesteps: int = 100,
        num_inference_steps: int = 10,
        beta_schedule: str = "squaredcos_cap_v2",
        constrained: bool = True,
        intermediate_ik_iterations: int | None = None,
    ) -> None:
        """``intermediate_ik_iterations`` caps the IK of every denoising step but the last.

        Feasibility never depends on it (A_k = FK(q_k) by construction); it only sets how
        closely the joint-space step follows an early, noisy prediction, while the last
        step, the one the chunk lands on, is always solved to full precision.
        """
        self.robot = robot
        self.workspace = workspace
        self.joints = JointNormalizer(robot.lower, robot.upper)
        self.constrained = constrained
        self.train_scheduler, self.sample_scheduler = make_schedulers(num_train_timesteps, beta_schedule)
        self.num_inference_steps = num_inference_steps
        self.intermediate_ik_iterations = intermediate_ik_iterations

    # ------------------------------------------------------------------ helpers
    def nodes_of(self, u: torch.Tensor) -> torch.Tensor:
        """Normalised nodes of normalised joints (differentiable)."""
        return self.workspace.normalize(self.robot.fk(self.joints.denormalize(u)))

    def _solve_ik(
        self, nodes_normalized: torch.Tensor, q_init: np.ndarray, chain: bool, max_iterations: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        metric = self.workspace.denormalize(nodes_normalized).detach().cpu().double().numpy()
        result = self.robot.ik(metric, q_init=q_init, chain=chain, max_iterations=max_iterations)
        return result.q, result.residual

    # ------------------------------------------------------------------ training
    def add_noise(
        self, clean_nodes: torch.Tensor, clean_joints: torch.Tensor | None, noise: torch.Tensor, timesteps: torch.Tensor
    ) -> torch.Tensor:
        """A_k for training.

        Args:
            clean_nodes: A_0, normalised nodes (B, T, N, 3).
            clean_joints: F_ik(A_0) in radians (B, T, J), from the IK-MLP or the dataset;
                required when constrained, ignored otherwise.
            noise: (B, T, J) when constrained (joint space), else shaped like clean_nodes.
            timesteps: (B,) integers in [0, num_train_timesteps).
        """
        if not self.constrained:
            return self.train_scheduler.add_noise(clean_nodes, noise, timesteps)
        if clean_joints is None:
            raise ValueError("the constrained forward process needs F_ik(A_0): clean_joints (B, T, J)")
        u0 = self.joints.normalize(clean_joints)
        u_k = self.train_scheduler.add_noise(u0, noise, timesteps)
        return self.nodes_of(u_k)

    def noise_shape(self, batch: int, horizon: int) -> tuple[int, ...]:
        if self.constrained:
            return (batch, horizon, self.robot.num_joints)
        return (batch, horizon, self.robot.num_nodes, 3)

    # ------------------------------------------------------------------ sampling
    @torch.no_grad()
    def sample(
        self,
        denoise: Denoiser,
        current_joints: np.ndarray,
        horizon: int,
        generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
        prefix: ChunkPrefix | None = None,
    ) -> SampleResult:
        """Generate a node trajectory of ``horizon`` steps per batch element.

        Args:
            denoise: the network, conditioned on the observation already.
            current_joints: (B, J) radians; warm start of the first IK of the chunk.
            noise: optional initial noise of :meth:`noise_shape`, for reproducibility.
            prefix: real-time chunking's prefix (:mod:`lerobot_kadp.policy.rtc_inpainting`):
                at every step the clean prediction is inpainted with it where the iterate
                lives, the IK'd normalised joints under constraints (so A_k = FK(q_k)
                stays a configuration), the nodes FK(prefix joints) without; the final IK
                of the held steps starts at the prefix's joints. None: plain sampling.
        """
        current_joints = np.asarray(current_joints, dtype=np.float64)
        batch = current_joints.shape[0]
        shape = self.noise_shape(batch, horizon)
        sample = noise if noise is not None else torch.randn(shape, generator=generator)
        sample = sample.to(torch.float32)
        scheduler = self.sample_scheduler
        scheduler.set_timesteps(self.num_inference_steps)
        q_init: np.ndarray = current_joints
        chain = True
        prediction_residual = None
        last = len(scheduler.timesteps) - 1
        target = None if prefix is None else self._prefix_target(prefix)
        for index, t in enumerate(scheduler.timesteps):
            nodes_t = self.nodes_of(sample) if self.constrained else sample
            timesteps = torch.full((batch,), int(t), dtype=torch.long)
            prediction = denoise(nodes_t, timesteps)
            if self.constrained:
                cap = None if index == last else self.intermediate_ik_iterations
                q_hat, residual = self._solve_ik(prediction, q_init, chain=chain, max_iterations=cap)
                if index == last:
                    prediction_residual = residual
                q_init, chain = q_hat, False
                u0_hat = self.joints.normalize(torch.as_tensor(q_hat, dtype=torch.float32))
                if prefix is not None:
                    u0_hat = prefix.blend(u0_hat, target)
                sample = scheduler.step(u0_hat, t, sample).prev_sample
            else:
                if prefix is not None:
                    prediction = prefix.blend(prediction, target)
                sample = scheduler.step(prediction, t, sample).prev_sample
        if self.constrained:
            # The last DDIM step lands on q0_hat: A_0 = FK(q_0) is feasible by construction,
            # and its IK (warm-started at q_0) measures what the joint limits cost.
            final_nodes = self.nodes_of(sample)
            q_init, chain = self.joints.denormalize(sample).double().numpy(), False
        else:
            final_nodes = sample
        if prefix is not None and not self.constrained:
            q_final, residual = prefix.solve_in_segments(
                lambda steps, start, chained: self._solve_ik(final_nodes[:, steps], start, chain=chained), q_init
            )
        else:
            q_final, residual = self._solve_ik(final_nodes, q_init, chain=chain)
        if prediction_residual is None:
            prediction_residual = residual
        return SampleResult(
            nodes=final_nodes,
            joints=torch.as_tensor(q_final, dtype=torch.float32),
            ik_error=torch.as_tensor(residual.mean(axis=-1), dtype=torch.float32),
            prediction_ik_error=torch.as_tensor(prediction_residual.mean(axis=-1), dtype=torch.float32),
        )

    def _prefix_target(self, prefix: ChunkPrefix) -> torch.Tensor:
        """The prefix where the iterate lives: normalised joints (B, H, J) under constraints,
        normalised nodes FK(joints) (B, H, N, 3) without."""
        if self.constrained:
            return self.joints.normalize(prefix.joints)
        return self.workspace.normalize(self.robot.fk(prefix.joints))
