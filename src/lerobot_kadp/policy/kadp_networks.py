"""KADP's networks as one ``nn.Module``: what trains, what is averaged, what acts.

The LeRobot policy (:mod:`lerobot_kadp.policy.modeling_kadp`) handles LeRobot's API (batches,
observation queues, safety, metrics); everything with weights lives here, as in LeRobot's
own ``DiffusionModel``: the observation encoder (per observation step one state token, one
point-cloud token when the cloud is read, each camera's tokens), the conditional U-Net,
their exponential moving averages and the IK-MLP of the constrained forward process. EMA, the optimizer's parameters and the traced
inference therefore all see one module, and the diffusion itself is the action space's
(:mod:`lerobot_kadp.policy.action_spaces`).
"""

from __future__ import annotations

import copy
import logging

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot_kadp.policy.action_spaces import ActionSpace, NodeSpace, SampledChunk
from lerobot_kadp.policy.ema import update_ema, window_decay
from lerobot_kadp.kinematics import RobotKinematics
from lerobot_kadp.kinematics.ik_mlp import IKMLP, train_ik_mlp
from lerobot_kadp.policy.networks.image_encoder import CameraEncoders, ImageEncoderSettings
from lerobot_kadp.policy.networks.point_encoder import PointCloudEncoder
from lerobot_kadp.policy.traced_inference import TracedInference
from lerobot_kadp.policy.networks.unet import CrossAttentionUNet1D
from lerobot_kadp.stage_timing import ENCODER, stage

logger = logging.getLogger(__name__)


class KADPObservationEncoder(nn.Module):
    """Observation -> tokens (B, L * T_o, cond_dim): per step, the tokens of each source.

    The sources, in token order: the point cloud (when read), the arm state, then each
    camera (``camera_keys``' order); each gives one token per step but a camera read as a
    feature map (one per cell); L is the tokens per step (2 for a point-cloud policy).
    Cross-attention is order-blind, so each token slot gets a learned embedding that says
    which step and which source it is.

    Args:
        state_dim: width of the arm features (the action space's plus the gripper opening).
        n_obs_steps: observation steps T_o.
        encoder_dims: the point encoder's per-point widths.
        cond_dim: the token width.
        pointcloud: whether the point cloud is read (its encoder exists only then).
        camera_keys / camera_settings: the cameras read and their encoders' settings (none: no camera).
        shared_image_encoder: one image encoder for every camera, else one each.
        camera_dropout: in training, each sample loses each camera's tokens (all its steps, set to
            zero before the slot embedding, its frames not encoded) with this probability, on its
            own draw per camera; a policy then cannot act on one camera alone. 0 (the default)
            draws nothing; at inference every camera is read.
        state_dropout: in training, each sample loses its arm-state tokens (all its steps, set to
            zero before the slot embedding) with this probability, so that the policy keeps
            reading its cloud or cameras instead of continuing the demonstration its arm state
            recognises. 0 (the default) draws nothing; at inference the state is always read.
    """

    def __init__(
        self, state_dim: int, n_obs_steps: int, encoder_dims: tuple[int, ...], cond_dim: int,
        pointcloud: bool = True, camera_keys: tuple[str, ...] = (),
        camera_settings: tuple[ImageEncoderSettings, ...] = (), shared_image_encoder: bool = True,
        camera_dropout: float = 0.0, state_dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.camera_dropout = camera_dropout
        self.state_dropout = state_dropout
        # Creation order is kept so that a point-cloud policy draws the same initial weights as before
        # cameras existed: point encoder, state encoder, slot embedding, and only then the cameras.
        self.point_encoder = PointCloudEncoder(encoder_dims, cond_dim) if pointcloud else None
        self.state_encoder = nn.Sequential(
            nn.Linear(state_dim, cond_dim), nn.Mish(), nn.Linear(cond_dim, cond_dim), nn.LayerNorm(cond_dim)
        )
        camera_tokens = sum(settings.tokens_per_frame for settings in camera_settings)
        slots = (int(pointcloud) + 1 + camera_tokens) * n_obs_steps
        self.slot_embedding = nn.Parameter(torch.zeros(slots, cond_dim))
        nn.init.normal_(self.slot_embedding, std=0.02)
        self.camera_encoders = (
            CameraEncoders(tuple(camera_keys), tuple(camera_settings), cond_dim, shared_image_encoder)
            if camera_keys else None
        )

    def forward(self, clouds: Tensor | None, states: Tensor, images: dict[str, Tensor] | None = None) -> Tensor:
        """clouds (B, T_o, P, 3) normalised (None when no cloud is read), states (B, T_o, state_dim),
        images {camera key: (B, T_o, 3, H, W)} (those read) -> (B, L T_o, cond_dim).

        Raises:
            ValueError: a source the encoder reads is missing (or one it does not read is given).
        """
        tokens = []
        if self.point_encoder is not None:
            if clouds is None:
                raise ValueError("this policy reads the point cloud; got none")
            tokens.append(self.point_encoder(clouds))
        elif clouds is not None:
            raise ValueError("this policy reads no point cloud; got one (pass None)")
        state_tokens = self.state_encoder(states)
        if self.training and self.state_dropout > 0:
            kept_state = torch.rand(states.shape[0], 1, 1, device=states.device) >= self.state_dropout
            state_tokens = state_tokens * kept_state.to(state_tokens.dtype)
        tokens.append(state_tokens)
        if self.camera_encoders is not None:
            kept = None
            if self.training and self.camera_dropout > 0:
                # Each sample keeps each camera with probability 1 - camera_dropout; a dropped
                # camera's frames are not encoded, its tokens are zero.
                cameras = len(self.camera_encoders.camera_keys)
                kept = torch.rand(states.shape[0], cameras, device=states.device) >= self.camera_dropout
            tokens.append(self.camera_encoders(images or {}, kept=kept))
        return torch.cat(tokens, dim=1) + self.slot_embedding


class KADPModel(nn.Module):
    """The networks of one KADP policy and the two things they do: a loss, and a chunk.

    Args:
        config: the policy's :class:`~lerobot_kadp.policy.configuration_kadp.KADPConfig`.
        action_space: the action space whose features the networks read and predict.
        robot: the node kinematics (the IK-MLP is fitted for it).
        state_dim: width of the observation's arm features.
    """

    def __init__(self, config, action_space: ActionSpace, robot: RobotKinematics, state_dim: int) -> None:
        super().__init__()
        self.config = config
        self.action_space = action_space
        self.robot = robot
        camera_keys = config.camera_keys
        self.observation_encoder = KADPObservationEncoder(
            state_dim, config.n_obs_steps, config.encoder_dims, config.encoder_out_dim,
            pointcloud=config.uses_pointcloud, camera_keys=camera_keys,
            camera_settings=config.camera_encoder_settings() if camera_keys else (),
            shared_image_encoder=config.image_shared_encoder, camera_dropout=config.camera_dropout,
            state_dropout=config.state_dropout,
        )
        self.unet = CrossAttentionUNet1D(
            action_space.dim + 1, config.encoder_out_dim, config.down_dims,
            kernel=config.kernel_size, groups=config.n_groups, heads=config.attention_heads,
        )
        if config.use_ema:
            # The averaged networks act at inference; saved with the checkpoint, never optimised.
            self.ema_observation_encoder = copy.deepcopy(self.observation_encoder).requires_grad_(False)
            self.ema_unet = copy.deepcopy(self.unet).requires_grad_(False)
            self.register_buffer("ema_updates", torch.zeros((), dtype=torch.long))
        if self.uses_ik_mlp:
            # Built now so that the checkpoint has its weights; fitted on the first loss.
            self.ik_mlp = IKMLP.for_robot(robot, config.ik_mlp_hidden_dim)
            self.ik_mlp.requires_grad_(False)
            self.register_buffer("ik_mlp_fitted", torch.zeros((), dtype=torch.bool))
        self._traced_networks: dict[int, TracedInference] = {}

    @property
    def uses_ik_mlp(self) -> bool:
        """Node space under kinematic constraints with the IK-MLP as F_ik (``forward_map=mlp``)."""
        space = self.action_space
        return isinstance(space, NodeSpace) and space.constrained and self.config.forward_map == "mlp"

    def optim_parameters(self) -> list[nn.Parameter] | list[dict]:
        """Everything but the frozen IK-MLP and the weight averages: one list, or, when
        ``optimizer_lr_backbone`` is set, two parameter groups (every other weight; the
        camera trunks at that rate)."""
        trained = [(name, p) for name, p in self.named_parameters() if not name.startswith(("ik_mlp.", "ema_"))]
        backbone_lr = self.config.optimizer_lr_backbone
        if backbone_lr is None:
            return [p for _, p in trained]
        is_trunk = [name.startswith("observation_encoder.camera_encoders.") and ".trunk." in name for name, _ in trained]
        return [
            {"params": [p for (_, p), trunk in zip(trained, is_trunk) if not trunk]},
            {"params": [p for (_, p), trunk in zip(trained, is_trunk) if trunk], "lr": backbone_lr},
        ]

    # ------------------------------------------------------------------ EMA
    @torch.no_grad()
    def count_optimizer_step(self) -> None:
        """Count the optimizer step just taken and, every ``ema_update_every`` steps, fold the
        current weights into the average (the fold's decay spans the steps since the last one)."""
        if not self.config.use_ema:
            return
        self.ema_updates += 1
        steps, every = int(self.ema_updates), self.config.ema_update_every
        if steps % every:
            return
        decay = window_decay(steps, every, self.config.ema_power, self.config.ema_max_decay)
        update_ema(self.ema_observation_encoder, self.observation_encoder, decay)
        update_ema(self.ema_unet, self.unet, decay)

    def acting_networks(self) -> tuple[nn.Module, nn.Module | TracedInference]:
        """(observation encoder, U-Net) that generate actions: the averages once training has updated them.

        The U-Net comes wrapped in its trace when ``traced_inference`` is set (it runs ten
        times per chunk; the encoder runs once).
        """
        if self.config.use_ema and int(self.ema_updates) >= self.config.ema_update_every:
            encoder, unet = self.ema_observation_encoder, self.ema_unet
        else:
            encoder, unet = self.observation_encoder, self.unet
        if not self.config.traced_inference:
            return encoder, unet
        traced = self._traced_networks.get(id(unet))
        if traced is None or traced.module is not unet:
            traced = self._traced_networks[id(unet)] = TracedInference(unet)
        return encoder, traced

    # ------------------------------------------------------------------ training
    def compute_loss(
        self, clouds: Tensor | None, states: Tensor, joints: Tensor, targets: Tensor, keep: Tensor | None = None,
        images: dict[str, Tensor] | None = None,
    ) -> tuple[Tensor, dict[str, float]]:
        """Per-sample diffusion loss MSE(A_0, mu_theta(A_k, O, k)) (Eq. 8), and the figures to log.

        Args:
            clouds, states: observation features (B, T_o, P, 3) (None for a policy without a
                cloud) and (B, T_o, S).
            joints: the action chunk's joints in radians (B, H, J).
            targets: the action's features, arm then gripper channel (B, H, D + 1).
            keep: (B, H) bool, the steps that count (None: all).
            images: the cameras' frames {key: (B, T_o, 3, H, W)}, for a policy that reads cameras.
        """
        tokens = self.observation_encoder(clouds, states, images)
        timesteps = torch.randint(0, self.config.num_train_timesteps, (joints.shape[0],), device=joints.device)
        target, noisy = self.action_space.training_pair(targets, self._forward_map(targets, joints), timesteps)
        prediction = self.unet(noisy, timesteps, tokens)
        loss = F.mse_loss(prediction, target, reduction="none")
        if keep is not None:
            keep = keep.unsqueeze(-1).to(loss.dtype)
            per_sample = (loss * keep).sum(dim=(1, 2)) / (keep.sum(dim=(1, 2)) * loss.shape[-1]).clamp(min=1)
        else:
            per_sample = loss.mean(dim=(1, 2))
        mean = float(per_sample.mean().detach())
        # lerobot-train prints every figure with 3 decimals: ``loss`` alone reads 0.000 once
        # the policy fits at all, so the loss is also given in thousandths.
        report = {"loss": mean, "loss_x1000": mean * 1000.0}
        report.update(self.action_space.training_report(prediction.detach(), target))
        return per_sample, report

    def _forward_map(self, targets: Tensor, joints: Tensor) -> Tensor:
        """F_ik(A_0) of the constrained forward process: the dataset's joints, or the IK-MLP's answer."""
        if not self.uses_ik_mlp:
            return joints
        if not bool(self.ik_mlp_fitted):
            self._fit_ik_mlp(joints)
        space = self.action_space
        assert isinstance(space, NodeSpace)
        with torch.no_grad():
            return self.ik_mlp(space.workspace.denormalize(space.nodes(targets[..., :-1])))

    def _fit_ik_mlp(self, joints: Tensor) -> None:
        """Fit the IK-MLP once (the first batch's joints are mixed into its samples).

        The flag buffer travels with the checkpoint, so ``from_pretrained`` never refits.
        """
        logger.info("KADP: fitting the IK-MLP (%d steps) before the first training step", self.config.ik_mlp_steps)
        with torch.enable_grad(), torch.inference_mode(False):
            module, accuracy, seconds = train_ik_mlp(
                self.robot, steps=self.config.ik_mlp_steps, batch_size=self.config.ik_mlp_batch_size,
                hidden_dim=self.config.ik_mlp_hidden_dim,
                dataset_joints=joints.detach().reshape(-1, joints.shape[-1]).cpu().numpy(), progress=False,
            )
        logger.info("KADP: IK-MLP fitted in %.1f s, node error %.2f mm", seconds, accuracy.node_error_mm)
        device = self.ik_mlp_fitted.device
        self.ik_mlp.load_state_dict(module.state_dict())
        self.ik_mlp.to(device).eval()
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            # Multi-process training: every process fitted on its own first batch; all take
            # the main process's fit, so that they share one forward process and one checkpoint.
            for tensor in self.ik_mlp.state_dict().values():
                torch.distributed.broadcast(tensor, src=0)
        self.ik_mlp_fitted.fill_(True)

    # ------------------------------------------------------------------ sampling
    @torch.no_grad()
    def generate(
        self, clouds: Tensor | None, states: Tensor, noise: Tensor, current_joints: np.ndarray,
        images: dict[str, Tensor] | None = None,
    ) -> SampledChunk:
        """A chunk of the whole horizon from ``noise`` (the action space's noise shape),
        warm-started from ``current_joints`` (B, J), by the acting networks; the observation
        as :meth:`compute_loss` takes it."""
        encoder, unet = self.acting_networks()
        with stage(ENCODER):
            tokens = encoder(clouds, states, images)
        return self.action_space.sample(unet, tokens, noise, current_joints)
