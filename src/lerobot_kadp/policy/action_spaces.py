"""The four action spaces of the paper's comparison, each owning its whole diffusion.

The comparison changes only how the robot's state and action are represented; encoder,
U-Net, schedules and the gripper channel are shared. Each class here is one action space,
end to end: the width of its arm features, the encoding of joints (radians) into them,
the training pair (clean target, noisy input) of a batch, the sampling of a chunk and its
decoding into joint commands.

* ``node``  (KADP, :class:`NodeSpace`): nodes FK(q) in the workspace map shared with the
  point cloud; sampled by :class:`~lerobot_kadp.policy.kinematic_diffusion.KinematicDiffusion`
  (noise in joint space and IK at every step with kinematic constraints, plain node-space
  diffusion and one IK at the end without: the paper's "w/o KC").
* ``joint`` (DP3-Joint, :class:`JointSpace`): joints scaled to [-1, 1] by their limits.
* ``ee``    (DP3-EE, :class:`PoseSpace`): gripper position (workspace map) + 6D rotation;
  mink IK to joints at the end.
* ``erj``   (DP3-ERJ, after Mazzaglia et al., :class:`PoseSpace` with a redundant joint):
  the ``ee`` pose plus one limit-normalised joint, which the IK holds fixed while it solves
  the others for the pose, settling the self-motion (the elbow) a pose leaves free.

The gripper channel beside the arm features is :mod:`lerobot_kadp.policy.gripper_channel`'s, the
same in every space.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor

from lerobot_kadp.kinematics import RobotKinematics, load_robot
from lerobot_kadp.kinematics.description import END_EFFECTOR_NODE_SET
from lerobot_kadp.kinematics.end_effector import (
    frame_points_to_pose,
    pose_to_frame_points,
)
from lerobot_kadp.policy.configuration_kadp import ACTION_SPACES
from lerobot_kadp.policy.gripper_channel import (
    GripperRidingDenoiser,
    Network,
    noisy_channel,
)
from lerobot_kadp.policy.kinematic_diffusion import KinematicDiffusion, make_schedulers
from lerobot_kadp.policy.normalization import JointNormalizer, WorkspaceNormalizer

if TYPE_CHECKING:
    from lerobot_kadp.policy.rtc_inpainting import ChunkPrefix

@dataclass(frozen=True)
class DiffusionSettings:
    """How an action space diffuses; every field is the KADPConfig field of the same name.

    ``kinematic_constraints`` matters to node space only; ``intermediate_ik_iterations``
    (0 or None: uncapped) caps the IK of every denoising step but the last.
    """

    num_train_timesteps: int = 100
    num_inference_steps: int = 10
    beta_schedule: str = "squaredcos_cap_v2"
    kinematic_constraints: bool = True
    intermediate_ik_iterations: int | None = None

    @classmethod
    def from_config(cls, config) -> DiffusionSettings:
        return cls(**{f.name: getattr(config, f.name) for f in fields(cls)})



@dataclass
class SampledChunk:
    """A sampled chunk, decoded.

    Attributes:
        joints: (B, T, J) joint commands in radians, inside the limits.
        gripper: (B, T, 1) the denoised gripper channel.
        command_ik_error: (B,) metres between the points the chunk's IK aimed at and FK of
            its joints; None where no IK runs (joint space).
        prediction_ik_error: (B,) the same for the IK of the network's last prediction (the
            paper's figure: how far the network's points are from any configuration).
    """

    joints: Tensor
    gripper: Tensor
    command_ik_error: Tensor | None
    prediction_ik_error: Tensor | None


class ActionSpace:
    """What every action space shares: the gripper channel and the sampling frame around the arm.

    Subclasses set ``name``, ``dim`` (width of the arm features) and implement
    :meth:`encode`, :meth:`_arm_training_pair`, :meth:`_sample_arm` and, when their
    diffused width is not ``dim``, :meth:`noise_width`.
    """

    name: str
    dim: int
    _inpainting: ChunkPrefix | None = None

    def __init__(self, diffusion: DiffusionSettings) -> None:
        self.diffusion = diffusion
        self.train_scheduler, self.sample_scheduler = make_schedulers(diffusion.num_train_timesteps, diffusion.beta_schedule)

    def encode(self, joints: Tensor) -> Tensor:
        """Joints (..., J) radians -> arm features (..., dim)."""
        raise NotImplementedError

    @property
    def noise_width(self) -> int:
        """Width of the diffused arm iterate (the noise's last axis, before the gripper channel)."""
        return self.dim

    def noise_shape(self, batch: int, horizon: int) -> tuple[int, int, int]:
        """Shape of the sampling noise: the arm iterate, then the gripper channel."""
        return (batch, horizon, self.noise_width + 1)

    def training_pair(self, targets: Tensor, joints: Tensor, timesteps: Tensor) -> tuple[Tensor, Tensor]:
        """(clean target, noisy input), both (B, H, dim + 1), for a training batch.

        ``targets`` are the action's features (arm, then gripper channel); ``joints`` the
        action's joints in radians, for spaces whose noise lives in joint space.
        """
        gripper = targets[..., -1:]
        gripper_noisy = noisy_channel(gripper, self.train_scheduler, timesteps)
        arm_target, arm_noisy = self._arm_training_pair(targets[..., :-1], joints, timesteps)
        return torch.cat([arm_target, gripper], dim=-1), torch.cat([arm_noisy, gripper_noisy], dim=-1)

    def sample(
        self, network: Network, tokens: Tensor, noise: Tensor, current_joints: np.ndarray,
        prefix: ChunkPrefix | None = None,
    ) -> SampledChunk:
        """Denoise ``noise`` (:meth:`noise_shape`) into a chunk, warm-started from ``current_joints`` (B, J).

        ``prefix`` (real-time chunking, :mod:`lerobot_kadp.policy.rtc_inpainting`) inpaints
        every step's clean prediction, arm and gripper, with the previous chunk's leftover;
        None samples exactly as without it, unless an :meth:`inpainting` block set one.
        """
        prefix = prefix if prefix is not None else self._inpainting
        denoiser = GripperRidingDenoiser(
            network, tokens, noise[..., -1:], self.sample_scheduler, self.diffusion.num_inference_steps, prefix
        )
        joints, command_error, prediction_error = self._sample_arm(denoiser, noise[..., :-1], current_joints, prefix)
        return SampledChunk(joints, denoiser.gripper, command_error, prediction_error)

    @contextmanager
    def inpainting(self, prefix: ChunkPrefix | None) -> Iterator[None]:
        """Every chunk :meth:`sample` draws inside the block is inpainted with ``prefix``.

        The way real-time chunking reaches the sampling through the networks' ``generate``,
        which knows nothing of it; None (or leaving the block) restores plain sampling.
        """
        previous, self._inpainting = self._inpainting, prefix
        try:
            yield
        finally:
            self._inpainting = previous

    def training_report(self, prediction: Tensor, target: Tensor) -> dict[str, float]:
        """Figures for lerobot-train's log beyond the loss (none by default)."""
        return {}

    def _arm_training_pair(self, arm: Tensor, joints: Tensor, timesteps: Tensor) -> tuple[Tensor, Tensor]:
        """(clean, noisy) arm features, with plain DDPM noise in the features' own space."""
        return arm, self.train_scheduler.add_noise(arm, torch.randn_like(arm), timesteps)

    def _sample_arm(
        self, denoiser: GripperRidingDenoiser, noise: Tensor, current_joints: np.ndarray,
        prefix: ChunkPrefix | None = None,
    ) -> tuple[Tensor, Tensor | None, Tensor | None]:
        """(joints (B, H, J), command IK error (B,) | None, prediction IK error (B,) | None) of a
        chunk denoised from the arm ``noise``, inpainted with ``prefix`` when given."""
        raise NotImplementedError

    def _plain_ddim(self, denoiser: GripperRidingDenoiser, noise: Tensor, prefix: ChunkPrefix | None = None) -> Tensor:
        """Plain DDIM over the arm features (the baselines' spaces); returns the clean sample.

        With ``prefix`` each step's clean prediction is inpainted with :meth:`encode` of its joints.
        """
        scheduler = self.sample_scheduler  # stateless between steps (see GripperRidingDenoiser)
        scheduler.set_timesteps(self.diffusion.num_inference_steps)
        target = None if prefix is None else self.encode(prefix.joints)
        sample = noise
        for t in scheduler.timesteps:
            timesteps = torch.full((noise.shape[0],), int(t), dtype=torch.long)
            clean = denoiser(sample, timesteps)
            if prefix is not None:
                clean = prefix.blend(clean, target)
            sample = scheduler.step(clean, t, sample).prev_sample
        return sample


class NodeSpace(ActionSpace):
    """KADP: nodes FK(q), flattened (N * 3), in the workspace map shared with the point cloud.

    Under kinematic constraints the training input is FK of noised joints, where the
    joints are F_ik(A_0): the dataset's own joints or the IK-MLP's answer, which the
    caller passes as ``joints``.
    """

    name = "node"

    def __init__(self, robot: RobotKinematics, workspace: WorkspaceNormalizer, diffusion: DiffusionSettings) -> None:
        self.diffusion = diffusion
        self.robot = robot
        self.workspace = workspace
        self.dim = robot.num_nodes * 3
        self.kinematic_diffusion = KinematicDiffusion(
            robot, workspace,
            num_train_timesteps=diffusion.num_train_timesteps,
            num_inference_steps=diffusion.num_inference_steps,
            beta_schedule=diffusion.beta_schedule,
            constrained=diffusion.kinematic_constraints,
            intermediate_ik_iterations=diffusion.intermediate_ik_iterations or None,
        )
        self.train_scheduler = self.kinematic_diffusion.train_scheduler
        self.sample_scheduler = self.kinematic_diffusion.sample_scheduler

    @property
    def constrained(self) -> bool:
        return self.diffusion.kinematic_constraints

    def encode(self, joints: Tensor) -> Tensor:
        return self.workspace.normalize(self.robot.fk(joints)).flatten(-2)

    def nodes(self, features: Tensor) -> Tensor:
        """Arm features (..., N * 3) -> normalised nodes (..., N, 3)."""
        return features.reshape(*features.shape[:-1], self.robot.num_nodes, 3)

    @property
    def noise_width(self) -> int:
        # Joint-space noise with the constraints, node-space noise without.
        return self.robot.num_joints if self.constrained else self.dim

    def _arm_training_pair(self, arm: Tensor, joints: Tensor, timesteps: Tensor) -> tuple[Tensor, Tensor]:
        batch, horizon = arm.shape[:2]
        clean_nodes = self.nodes(arm)
        noise = torch.randn(self.kinematic_diffusion.noise_shape(batch, horizon), device=arm.device)
        noisy = self.kinematic_diffusion.add_noise(clean_nodes, joints if self.constrained else None, noise, timesteps)
        return arm, noisy.flatten(-2)

    def _sample_arm(
        self, denoiser: GripperRidingDenoiser, noise: Tensor, current_joints: np.ndarray,
        prefix: ChunkPrefix | None = None,
    ) -> tuple[Tensor, Tensor | None, Tensor | None]:
        batch, horizon = noise.shape[:2]
        inner = noise.reshape(self.kinematic_diffusion.noise_shape(batch, horizon))
        result = self.kinematic_diffusion.sample(denoiser, current_joints, horizon, noise=inner, prefix=prefix)
        return result.joints, result.ik_error, result.prediction_ik_error

    def training_report(self, prediction: Tensor, target: Tensor) -> dict[str, float]:
        """``node_error_mm``: mean distance of the predicted clean nodes from the demonstrated ones
        (over the batch's random noise levels); ``node_error_mm_worst``: the same for the node
        that is worst on average, which is where a whole-arm task tends to be decided."""
        offsets = (self.nodes(prediction[..., :-1]) - self.nodes(target[..., :-1])).norm(dim=-1)
        per_node_mm = offsets.mean(dim=(0, 1)) * float(self.workspace.scale) * 1000.0
        return {"node_error_mm": float(per_node_mm.mean()), "node_error_mm_worst": float(per_node_mm.max())}


class JointSpace(ActionSpace):
    """DP3-Joint: limit-normalised joints; decoding is the inverse map, clamped to the limits."""

    name = "joint"

    def __init__(self, robot: RobotKinematics, diffusion: DiffusionSettings) -> None:
        super().__init__(diffusion)
        self.normalizer = JointNormalizer(robot.lower, robot.upper)
        self.dim = robot.num_joints

    def encode(self, joints: Tensor) -> Tensor:
        return self.normalizer.normalize(joints)

    def decode(self, features: Tensor) -> Tensor:
        return self.normalizer.denormalize(features.clamp(-1.0, 1.0))

    def _sample_arm(
        self, denoiser: GripperRidingDenoiser, noise: Tensor, current_joints: np.ndarray,
        prefix: ChunkPrefix | None = None,
    ) -> tuple[Tensor, Tensor | None, Tensor | None]:
        return self.decode(self._plain_ddim(denoiser, noise, prefix)), None, None


class PoseSpace(ActionSpace):
    """DP3-EE (``redundant_joint=None``) and DP3-ERJ: the gripper's pose [+ one joint].

    Features: position (3, workspace map), 6D rotation (6), and for ERJ the redundant
    joint (1, limit-normalised). Decoding solves the gripper-frame points with the
    project's mink IK, warm-started from the current joints and then frame to frame along
    the chunk, with the redundant joint pinned for ERJ. The commands land where that IK put
    them, so its residual is both the command's and the prediction's IK error.
    """

    def __init__(
        self, robot_name: str, workspace: WorkspaceNormalizer, diffusion: DiffusionSettings,
        redundant_joint: int | None = None,
    ) -> None:
        super().__init__(diffusion)
        self.frame = load_robot(robot_name, END_EFFECTOR_NODE_SET)
        frame_spec = self.frame.description.end_effector
        assert frame_spec is not None  # load_robot already refused arms without one
        self.axis_length = frame_spec.axis_length
        self.workspace = workspace
        self.normalizer = JointNormalizer(self.frame.lower, self.frame.upper)
        if redundant_joint is not None and not 0 <= redundant_joint < self.frame.num_joints:
            raise ValueError(f"redundant_joint must be in [0, {self.frame.num_joints}), got {redundant_joint}")
        self.redundant_joint = redundant_joint
        self.name = "ee" if redundant_joint is None else "erj"
        self.dim = 9 + (0 if redundant_joint is None else 1)

    def encode(self, joints: Tensor) -> Tensor:
        position, rotation = frame_points_to_pose(self.frame.fk(joints), self.axis_length)
        parts = [self.workspace.normalize(position), rotation]
        if self.redundant_joint is not None:
            j = self.redundant_joint
            parts.append(self.normalizer.normalize(joints)[..., j : j + 1])
        return torch.cat(parts, dim=-1)

    def decode(
        self, features: Tensor, current_joints: np.ndarray, prefix: ChunkPrefix | None = None
    ) -> tuple[Tensor, Tensor]:
        """(joints (B, T, J), IK residual (B,) metres) of generated pose features.

        The IK is chained along the chunk from ``current_joints`` (B, J); with a real-time
        chunking ``prefix`` its held steps start from the prefix's own joints instead
        (:meth:`~lerobot_kadp.policy.rtc_inpainting.ChunkPrefix.solve_in_segments`).
        """
        features = features.detach().cpu().double()
        position = self.workspace.denormalize(features[..., :3])
        points = pose_to_frame_points(position, features[..., 3:9], self.axis_length)
        pinned_values = None
        if self.redundant_joint is not None:
            j = self.redundant_joint
            scale, center = self.normalizer.half_range[j].double(), self.normalizer.center[j].double()
            pinned_values = features[..., 9].clamp(-1.0, 1.0) * scale + center
        points, pins = points.numpy(), None if pinned_values is None else pinned_values.numpy()

        def solve(steps: slice, start: np.ndarray, chain: bool) -> tuple[np.ndarray, np.ndarray]:
            result = self.frame.ik(
                points[:, steps], q_init=start, chain=chain, pinned_joint=self.redundant_joint,
                pinned_values=None if pins is None else pins[:, steps],
            )
            return result.q, result.residual

        if prefix is None:
            q, residual = solve(slice(None), np.asarray(current_joints, dtype=np.float64), True)
        else:
            q, residual = prefix.solve_in_segments(solve, current_joints)
        return (
            torch.as_tensor(q, dtype=torch.float32),
            torch.as_tensor(residual.mean(axis=-1), dtype=torch.float32),
        )

    def _sample_arm(
        self, denoiser: GripperRidingDenoiser, noise: Tensor, current_joints: np.ndarray,
        prefix: ChunkPrefix | None = None,
    ) -> tuple[Tensor, Tensor | None, Tensor | None]:
        joints, error = self.decode(self._plain_ddim(denoiser, noise, prefix), current_joints, prefix)
        return joints, error, error


def make_action_space(
    action_space: str,
    robot: RobotKinematics,
    workspace: WorkspaceNormalizer,
    diffusion: DiffusionSettings | None = None,
    redundant_joint: int | None = None,
) -> ActionSpace:
    """The action space named ``action_space`` (``node``, ``joint``, ``ee`` or ``erj``).

    ``redundant_joint`` (0-based) is the joint ERJ carries; the others ignore it. Without
    ``diffusion`` the defaults are used (enough for encoding, as the preprocessor does).
    """
    diffusion = diffusion or DiffusionSettings()
    if action_space == "node":
        return NodeSpace(robot, workspace, diffusion)
    if action_space == "joint":
        return JointSpace(robot, diffusion)
    if action_space == "ee":
        return PoseSpace(robot.name, workspace, diffusion)
    if action_space == "erj":
        if redundant_joint is None:
            raise ValueError("action_space='erj' needs the redundant joint it carries")
        return PoseSpace(robot.name, workspace, diffusion, redundant_joint)
    raise ValueError(f"unknown action_space {action_space!r}; expected one of {list(ACTION_SPACES)}")
