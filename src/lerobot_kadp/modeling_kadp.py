"""KADP as a LeRobot policy: nodes in, nodes out, joints to the robot.

Datasets and the simulator speak joints (``observation.state`` = 7 joints + gripper
opening, ``action`` = 7 joint targets + gripper command); the preprocessor turns them
into the paper's representation (:mod:`lerobot_kadp.arm_features`; the policy runs the
same code on a raw batch), so a plain joint-space LeRobotDataset trains it:

* state: nodes = FK(joints), in the ONE workspace map shared with the point cloud, plus
  the gripper opening scaled to [-1, 1];
* action: A_0 = FK(action joints) per step, flattened (N * 3), plus a gripper channel
  (+1 close, -1 open) that diffuses as a plain Euclidean dimension alongside;
* observation tokens: one point-cloud token (DP3-style encoder) and one state token per
  observation step, with a learned embedding per slot, attended by the U-Net.

Training follows Algorithm 1 (``KinematicDiffusion.add_noise``: joint-space noise mapped
through FK when ``kinematic_constraints``), sampling Algorithm 2
(``KinematicDiffusion.sample``: DDIM with one batched, warm-started mink IK per step).
The gripper channel rides along by wrapping the network in a denoiser that also steps
its own DDIM scheduler (same schedule), so no diffusion math is duplicated here.

The baselines (``action_space`` = ``joint``, ``ee``, ``erj``) change only the arm's
representation (:mod:`lerobot_kadp.arm_representation`): the same networks run plain DDIM
in that space, conditioned on the state in that space, and ``ee`` / ``erj`` chunks become
joints by the same mink IK at the end.

Every ``predict_action_chunk`` records its inference time and IK error
(:class:`~lerobot_kadp.chunk_metrics.ChunkMetrics`); the summary is logged when an
evaluation hands the policy back (lerobot-eval ends with ``policy.train(...)``).
"""

from __future__ import annotations

import copy
import logging
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from diffusers import DDIMScheduler
from torch import Tensor, nn

from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.policies.utils import populate_queues
from lerobot.utils.constants import ACTION, OBS_STATE

# Imported for its side effect: it registers the output safety step with LeRobot's
# ProcessorStepRegistry, which lerobot-eval needs before it can load a checkpoint's
# postprocessor (LeRobot imports modeling_kadp first, when it builds the policy).
from lerobot_kadp import processor_kadp  # noqa: F401
from lerobot_kadp.arm_features import (
    ACTION_FEATURES_KEY,
    ARM_FEATURES_KEY,
    CLOUD_FEATURES_KEY,
    ArmFeatureEncoder,
    ArmFeatureSettings,
    gripper_channel_to_command,
)
from lerobot_kadp.arm_representation import NodeRepresentation
from lerobot_kadp.chunk_metrics import ChunkMetrics
from lerobot_kadp.command_limits import safe_joint_chunk
from lerobot_kadp.ema import update_ema, window_decay
from lerobot_kadp.configuration_kadp import POINTCLOUD_KEY, KADPConfig
from lerobot_kadp.kinematic_diffusion import KinematicDiffusion
from lerobot_kadp.kinematics import RobotKinematics
from lerobot_kadp.kinematics.ik_mlp import IKMLP, train_ik_mlp
from lerobot_kadp.model_card import kadp_model_card
from lerobot_kadp.point_encoder import PointCloudEncoder
from lerobot_kadp.traced_inference import TracedInference
from lerobot_kadp.unet import CrossAttentionUNet1D

logger = logging.getLogger(__name__)

UNetCall = Callable[[Tensor, Tensor, Tensor], Tensor]
"""(noisy chunk, timesteps, observation tokens) -> prediction: the U-Net or its trace."""


def _millimetres(metres: Tensor | None) -> Tensor | None:
    return None if metres is None else metres * 1000.0


def _with_time_axis(x: Tensor, feature_ndim: int, steps: int) -> Tensor:
    """(B, T, *feature) unchanged; (B, *feature) repeated to (B, steps, *feature)."""
    if x.ndim == feature_ndim + 2:
        return x
    if x.ndim == feature_ndim + 1:
        return x.unsqueeze(1).expand(-1, steps, *x.shape[1:])
    raise ValueError(f"expected (B, T, ...) or (B, ...) with {feature_ndim} feature dims, got {tuple(x.shape)}")


class KADPObservationEncoder(nn.Module):
    """Observation -> tokens (B, 2 * T_o, cond_dim): one point-cloud and one state token per step.

    Cross-attention is order-blind, so each token slot gets a learned embedding that says
    which step and which modality it is.
    """

    def __init__(self, state_dim: int, n_obs_steps: int, encoder_dims: tuple[int, ...], cond_dim: int) -> None:
        super().__init__()
        self.point_encoder = PointCloudEncoder(encoder_dims, cond_dim)
        self.state_encoder = nn.Sequential(
            nn.Linear(state_dim, cond_dim), nn.Mish(), nn.Linear(cond_dim, cond_dim), nn.LayerNorm(cond_dim)
        )
        self.slot_embedding = nn.Parameter(torch.zeros(2 * n_obs_steps, cond_dim))
        nn.init.normal_(self.slot_embedding, std=0.02)

    def forward(self, clouds: Tensor, states: Tensor) -> Tensor:
        """clouds (B, T_o, P, 3) normalised, states (B, T_o, state_dim) -> (B, 2 T_o, cond_dim)."""
        tokens = torch.cat([self.point_encoder(clouds), self.state_encoder(states)], dim=1)
        return tokens + self.slot_embedding


class _GripperRidingDenoiser:
    """The network as ``KinematicDiffusion.sample`` wants it, with the gripper channel riding along.

    ``sample`` owns the node / joint-space iterate and calls this once per DDIM step with
    the current nodes; the gripper iterate lives here and is stepped by its own DDIM
    scheduler (same configuration, same timesteps) right after the shared prediction.
    """

    def __init__(self, network: UNetCall, tokens: Tensor, gripper_noise: Tensor, template: DDIMScheduler,
                 num_inference_steps: int) -> None:
        self.network = network
        self.tokens = tokens
        self.device = tokens.device
        self.gripper = gripper_noise.to(torch.float32)
        self.scheduler = DDIMScheduler.from_config(template.config)
        self.scheduler.set_timesteps(num_inference_steps)

    def __call__(self, nodes: Tensor, timesteps: Tensor) -> Tensor:
        batch, horizon, num_nodes, _ = nodes.shape
        sample = torch.cat([nodes.reshape(batch, horizon, num_nodes * 3), self.gripper], dim=-1)
        prediction = self.network(sample.to(self.device), timesteps.to(self.device), self.tokens).cpu().float()
        self.gripper = self.scheduler.step(prediction[..., -1:], int(timesteps[0]), self.gripper).prev_sample
        return prediction[..., :-1].reshape(batch, horizon, num_nodes, 3)


class KADPPolicy(PreTrainedPolicy):
    """Kinematics-Aware Diffusion Policy (node space with kinematic constraints by default)."""

    config_class = KADPConfig
    name = "kadp"

    def __init__(self, config: KADPConfig, **kwargs) -> None:
        """``kwargs`` (dataset_stats, dataset_meta from LeRobot's factory) are unused:
        KADP normalises by the workspace box and the joint limits, never by statistics."""
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.features = ArmFeatureEncoder(ArmFeatureSettings.from_config(config))
        self.robot: RobotKinematics = self.features.robot
        self.workspace = self.features.workspace
        self.representation = self.features.representation
        self.diffusion = KinematicDiffusion(
            self.robot, self.workspace,
            num_train_timesteps=config.num_train_timesteps,
            num_inference_steps=config.num_inference_steps,
            beta_schedule=config.beta_schedule,
            constrained=config.kinematic_constraints,
            intermediate_ik_iterations=config.intermediate_ik_iterations or None,
        )
        self.action_dim = self.representation.dim + 1
        state_dim = self.features.state_dim
        self.observation_encoder = KADPObservationEncoder(
            state_dim, config.n_obs_steps, config.encoder_dims, config.encoder_out_dim
        )
        self.unet = CrossAttentionUNet1D(
            self.action_dim, config.encoder_out_dim, config.down_dims,
            kernel=config.kernel_size, groups=config.n_groups, heads=config.attention_heads,
        )
        if config.use_ema:
            # The averaged networks act at inference; saved with the checkpoint, never optimised.
            self.ema_observation_encoder = copy.deepcopy(self.observation_encoder).requires_grad_(False)
            self.ema_unet = copy.deepcopy(self.unet).requires_grad_(False)
            self.register_buffer("ema_updates", torch.zeros((), dtype=torch.long))
        if self._uses_ik_mlp:
            # Built now so that the checkpoint has its weights; fitted on the first forward.
            self.ik_mlp = IKMLP.for_robot(self.robot, config.ik_mlp_hidden_dim)
            self.ik_mlp.requires_grad_(False)
            self.register_buffer("ik_mlp_fitted", torch.zeros((), dtype=torch.bool))
        # The last chunk's two IK errors, mm per batch element (None in joint space); see ChunkMetrics.
        self.last_prediction_ik_error_mm: Tensor | None = None
        self.last_command_ik_error_mm: Tensor | None = None
        self.chunk_metrics = ChunkMetrics()
        self._max_step = torch.as_tensor(config.max_joint_step(self.robot.velocity_limits), dtype=torch.float32)
        self._lower = torch.as_tensor(self.robot.lower, dtype=torch.float32)
        self._upper = torch.as_tensor(self.robot.upper, dtype=torch.float32)
        self._traced_networks: dict[int, TracedInference] = {}
        self._queues: dict[str, deque] = {}
        self.reset()

    # ------------------------------------------------------------------ LeRobot API
    @classmethod
    def _load_as_safetensor(cls, model: KADPPolicy, model_file: str, map_location: str, strict: bool) -> KADPPolicy:
        """LeRobot's weight loading, with an error that names the file and what is wrong with it.

        safetensors reports a truncated file as a bare ``invalid header length`` and a
        checkpoint of another configuration as a list of tensor names; neither says which
        file, nor what to do.
        """
        try:
            return super()._load_as_safetensor(model, model_file, map_location, strict)
        except Exception as error:  # safetensors raises its own error type, torch a RuntimeError
            raise ValueError(
                f"cannot load the KADP weights in {model_file}: {type(error).__name__}: {str(error)[:500]}. "
                "The file is truncated or corrupt, or it was saved with another configuration than the "
                "config.json beside it; re-download or re-save the checkpoint."
            ) from error

    def generate_model_card(self, dataset_repo_id: str, model_type: str, license: str | None, tags: list[str] | None,
                            cfg=None, dataset_meta=None):
        """KADP's card (robot, nodes, action space, dataset, the lerobot-eval command), not LeRobot's generic one."""
        return kadp_model_card(self.config, cfg, dataset_repo_id)

    @property
    def _uses_ik_mlp(self) -> bool:
        c = self.config
        return c.action_space == "node" and c.kinematic_constraints and c.forward_map == "mlp"

    def train(self, mode: bool = True) -> KADPPolicy:
        """Also the end of an evaluation: log and clear the chunk metrics gathered since the last one.

        Both lerobot-eval and lerobot-train's periodic evaluation hand the policy back
        with ``policy.train(was_training)`` once every episode has run.
        """
        metrics: ChunkMetrics | None = getattr(self, "chunk_metrics", None)
        if metrics is not None:
            metrics.log_and_clear(f"{self.name} ({self.config.action_space})")
        return super().train(mode)

    def get_optim_params(self) -> list[nn.Parameter]:
        """Everything but the frozen IK-MLP and the weight averages."""
        return [p for name, p in self.named_parameters() if not name.startswith(("ik_mlp.", "ema_"))]

    @torch.no_grad()
    def update(self) -> None:
        """Count the optimizer step just taken (lerobot-train calls this after each) and,
        every ``ema_update_every`` steps, fold the current weights into the average.

        ``ema_updates`` counts steps; the update's decay spans the steps since the last one.
        """
        if not self.config.use_ema:
            return
        self.ema_updates += 1
        steps, every = int(self.ema_updates), self.config.ema_update_every
        if steps % every:
            return
        decay = window_decay(steps, every, self.config.ema_power, self.config.ema_max_decay)
        update_ema(self.ema_observation_encoder, self.observation_encoder, decay)
        update_ema(self.ema_unet, self.unet, decay)

    def _acting_networks(self) -> tuple[nn.Module, nn.Module | TracedInference]:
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

    def reset(self) -> None:
        """Clear the observation history and the action queue; call on every env reset."""
        self._queues = {
            key: deque(maxlen=self.config.n_obs_steps) for key in (OBS_STATE, ARM_FEATURES_KEY, CLOUD_FEATURES_KEY)
        }
        self._queues[ACTION] = deque(maxlen=self.config.n_action_steps)

    def noise_shape(self, batch_size: int) -> tuple[int, int, int]:
        """Shape of the ``noise`` argument of :meth:`predict_action_chunk`.

        The last axis is the diffusion space (joints when constrained, flattened nodes
        when not, normalised joints in joint space) followed by the gripper channel.
        """
        if self.config.action_space != "node":
            return (batch_size, self.config.horizon, self.representation.dim + 1)
        inner = self.diffusion.noise_shape(batch_size, self.config.horizon)
        return (batch_size, self.config.horizon, int(np.prod(inner[2:])) + 1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """One action (B, 8) for the current step, from a queue refilled every ``n_action_steps``.

        The queue holds exactly what :meth:`predict_action_chunk` returned, executed in order.
        """
        batch = {k: v for k, v in batch.items() if k != ACTION}
        if ARM_FEATURES_KEY not in batch or CLOUD_FEATURES_KEY not in batch:
            # Called without the preprocessor: the features of this step, by the same code.
            self._require(batch, (OBS_STATE, POINTCLOUD_KEY))
            batch[ARM_FEATURES_KEY], batch[CLOUD_FEATURES_KEY] = self.features.observation_features(
                batch[OBS_STATE], batch[POINTCLOUD_KEY]
            )
        self._queues = populate_queues(self._queues, batch)
        if len(self._queues[ACTION]) == 0:
            keys = (OBS_STATE, ARM_FEATURES_KEY, CLOUD_FEATURES_KEY)
            stacked = {key: torch.stack(list(self._queues[key]), dim=1) for key in keys}
            chunk = self.predict_action_chunk(stacked, noise=noise)
            self._queues[ACTION].extend(chunk.transpose(0, 1))
        return self._queues[ACTION].popleft()

    @torch.no_grad()
    def predict_action_chunk(
        self, batch: dict[str, Tensor], noise: Tensor | None = None, generator: torch.Generator | None = None
    ) -> Tensor:
        """The ``n_action_steps`` actions (B, n_action_steps, J + 1) to execute from the current step on.

        As LeRobot's own diffusion policy, the predicted horizon starts at the oldest
        observation step and the executable actions are its steps ``n_obs_steps - 1`` on.
        Each is IK joints and a gripper command 0 / 1, finite and inside the limits, and
        each joint command moves at most one control period's worth of the arm's speed
        limit from the one before, the first from the robot's current joints
        (:func:`~lerobot_kadp.command_limits.safe_joint_chunk`, the rule the output safety
        step applies too).

        Observations are (B, T_o, ...) or, for a single step, (B, ...) (repeated). The IK
        warm start is the latest observed configuration. ``noise`` (see
        :meth:`noise_shape`) or ``generator`` make the result reproducible.
        """
        start_time = time.perf_counter()
        clouds, states, joints = self._observation_inputs(batch)
        encoder, unet = self._acting_networks()
        tokens = encoder(clouds, states)
        batch_size = tokens.shape[0]
        if noise is None:
            noise = torch.randn(self.noise_shape(batch_size), generator=generator)
        noise = noise.detach().cpu().to(torch.float32)
        if tuple(noise.shape) != self.noise_shape(batch_size):
            raise ValueError(f"noise must have shape {self.noise_shape(batch_size)}, got {tuple(noise.shape)}")
        current = joints[:, -1].detach().cpu().double().numpy()
        current = np.clip(current, self.robot.lower, self.robot.upper)
        if self.config.action_space == "node":
            arm, gripper, command_error_m, prediction_error_m = self._sample_node_space(unet, tokens, noise, current)
        else:
            sample = self._sample_plain(unet, tokens, noise)
            decoded = self.representation.decode(sample[..., :-1], current)
            # A pose's IK is both: the commands land where the prediction's IK put them.
            arm, gripper = decoded.joints, sample[..., -1:]
            command_error_m = prediction_error_m = decoded.ik_error
        start = self.config.n_obs_steps - 1
        executed = slice(start, start + self.config.n_action_steps)
        arm = safe_joint_chunk(
            arm[:, executed].float(), self._lower, self._upper, self._max_step,
            reference=torch.as_tensor(current, dtype=torch.float32),
        )
        gripper = gripper_channel_to_command(gripper[:, executed])
        self.last_command_ik_error_mm = _millimetres(command_error_m)
        self.last_prediction_ik_error_mm = _millimetres(prediction_error_m)
        actions = torch.cat([arm, gripper], dim=-1).to(device=joints.device)
        self.chunk_metrics.record(
            time.perf_counter() - start_time,
            prediction_ik_error_mm=self.last_prediction_ik_error_mm, command_ik_error_mm=self.last_command_ik_error_mm,
        )
        return actions

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Diffusion loss MSE(A_0, mu_theta(A_k, O, k)) (Eq. 8) on a dataset batch.

        ``reduction="none"`` returns one loss per sample (LeRobot's sample weighting).
        Padded action steps (``action_is_pad``) count unless ``do_mask_loss_for_padding``.
        """
        if ACTION not in batch:
            raise ValueError(f"KADPPolicy.forward needs '{ACTION}' (B, horizon, {self.robot.num_joints + 1})")
        clouds, states, _ = self._observation_inputs(batch)
        actions = batch[ACTION]
        expected = (self.config.horizon, self.robot.num_joints + 1)
        if actions.ndim != 3 or tuple(actions.shape[1:]) != expected:
            raise ValueError(f"'{ACTION}' must have shape (B, {expected[0]}, {expected[1]}), got {tuple(actions.shape)}")
        targets = batch.get(ACTION_FEATURES_KEY)
        if targets is None:
            targets = self.features.action_features(actions)
        tokens = self.observation_encoder(clouds, states)
        target, noisy, timesteps = self._noisy_training_pair(actions, targets.float())
        prediction = self.unet(noisy, timesteps, tokens)
        loss = F.mse_loss(prediction, target, reduction="none")
        if self.config.do_mask_loss_for_padding and "action_is_pad" in batch:
            keep = (~batch["action_is_pad"].bool()).unsqueeze(-1).to(loss.dtype)
            per_sample = (loss * keep).sum(dim=(1, 2)) / (keep.sum(dim=(1, 2)) * loss.shape[-1]).clamp(min=1)
        else:
            per_sample = loss.mean(dim=(1, 2))
        report = self._training_report(prediction.detach(), target, float(per_sample.mean().detach()))
        if reduction == "none":
            return per_sample, report
        return per_sample.mean(), report

    def _training_report(self, prediction: Tensor, target: Tensor, loss: float) -> dict[str, float]:
        """What lerobot-train logs (it prints every figure with 3 decimals, so each must read well at that).

        ``loss_x1000``: the loss in thousandths (``loss`` alone reads 0.000 once the policy
        fits at all). In node space also ``node_error_mm``: the mean distance between the
        predicted clean nodes and the demonstrated ones, in millimetres, over the batch's
        (random) noise levels; and ``node_error_mm_worst``: the same for the node that is
        worst on average, which is where a whole-arm task tends to be decided.
        """
        report = {"loss": loss, "loss_x1000": loss * 1000.0}
        if isinstance(self.representation, NodeRepresentation):
            batch, horizon = prediction.shape[:2]
            shape = (batch, horizon, self.robot.num_nodes, 3)
            offsets = (prediction[..., :-1].reshape(shape) - target[..., :-1].reshape(shape)).norm(dim=-1)
            per_node_mm = offsets.mean(dim=(0, 1)) * float(self.workspace.scale) * 1000.0
            report["node_error_mm"] = float(per_node_mm.mean())
            report["node_error_mm_worst"] = float(per_node_mm.max())
        return report

    # ------------------------------------------------------------------ representation
    @staticmethod
    def _require(batch: dict[str, Tensor], keys: tuple[str, ...]) -> None:
        for key in keys:
            if key not in batch:
                raise ValueError(f"KADPPolicy needs '{key}' in the batch; got keys {sorted(batch)}")

    def _observation_inputs(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor]:
        """(normalised clouds (B, T_o, P, 3), state features (B, T_o, S), joints (B, T_o, J)).

        The features come from the preprocessor (``observation.arm_features``,
        ``observation.pointcloud_features``) or, for a raw batch, from the same encoder here.
        """
        self._require(batch, (OBS_STATE,))
        steps = self.config.n_obs_steps
        state = _with_time_axis(batch[OBS_STATE], 1, steps).float()
        num_joints = self.robot.num_joints
        if ARM_FEATURES_KEY in batch and CLOUD_FEATURES_KEY in batch:
            states = _with_time_axis(batch[ARM_FEATURES_KEY], 1, steps).float()
            clouds = _with_time_axis(batch[CLOUD_FEATURES_KEY], 2, steps).float()
        else:
            self._require(batch, (POINTCLOUD_KEY,))
            clouds = _with_time_axis(batch[POINTCLOUD_KEY], 2, steps)
            if state.shape[1] == steps and clouds.shape[1] == steps:
                states, clouds = self.features.observation_features(state, clouds)
            else:
                states = None
        if (
            states is None or state.shape[-1] != num_joints + 1 or state.shape[1] != steps
            or clouds.shape[1] != steps or clouds.shape[-1] != 3 or states.shape[-1] != self.features.state_dim
        ):
            raise ValueError(
                f"expected '{OBS_STATE}' (B, {steps}, {num_joints + 1}) and '{POINTCLOUD_KEY}' (B, {steps}, P, 3); "
                f"got {tuple(state.shape)} and {tuple(clouds.shape)}"
            )
        return clouds, states, state[..., :num_joints]

    def _noisy_training_pair(self, actions: Tensor, targets: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(A_0 (B, H, D), A_k (B, H, D), k (B,)) for one training step.

        ``targets`` are the action's features (arm representation, then gripper channel);
        ``actions`` the raw joints, which the constrained forward process maps with F_ik.
        """
        batch, horizon = actions.shape[:2]
        device = actions.device
        joints = actions[..., : self.robot.num_joints].float()
        gripper = targets[..., -1:]
        timesteps = torch.randint(0, self.config.num_train_timesteps, (batch,), device=device)
        gripper_noisy = self.diffusion.train_scheduler.add_noise(gripper, torch.randn_like(gripper), timesteps)
        if not isinstance(self.representation, NodeRepresentation):
            u0 = targets[..., :-1]
            u_k = self.diffusion.train_scheduler.add_noise(u0, torch.randn_like(u0), timesteps)
            return torch.cat([u0, gripper], -1), torch.cat([u_k, gripper_noisy], -1), timesteps
        with torch.no_grad():
            clean_nodes = targets[..., :-1].reshape(batch, horizon, self.robot.num_nodes, 3)
            metric_nodes = self.workspace.denormalize(clean_nodes)
            clean_joints = self._forward_map(metric_nodes, joints) if self.config.kinematic_constraints else None
        noise = torch.randn(self.diffusion.noise_shape(batch, horizon), device=device)
        noisy_nodes = self.diffusion.add_noise(clean_nodes, clean_joints, noise, timesteps)
        target = torch.cat([clean_nodes.flatten(-2), gripper], dim=-1)
        noisy = torch.cat([noisy_nodes.flatten(-2), gripper_noisy], dim=-1)
        return target, noisy, timesteps

    def _forward_map(self, metric_nodes: Tensor, joints: Tensor) -> Tensor:
        """F_ik(A_0) of the constrained forward process: dataset joints or the IK-MLP."""
        if not self._uses_ik_mlp:
            return joints
        if not bool(self.ik_mlp_fitted):
            self._fit_ik_mlp(joints)
        return self.ik_mlp(metric_nodes)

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
    def _sample_node_space(
        self, unet: UNetCall, tokens: Tensor, noise: Tensor, current: np.ndarray
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Algorithm 2 for the nodes, the gripper channel alongside.

        Returns (joints, channel, command IK error m, prediction IK error m); see ChunkMetrics.
        """
        inner_shape = self.diffusion.noise_shape(noise.shape[0], self.config.horizon)
        node_noise = noise[..., :-1].reshape(inner_shape)
        denoiser = _GripperRidingDenoiser(
            unet, tokens, noise[..., -1:], self.diffusion.sample_scheduler, self.config.num_inference_steps
        )
        result = self.diffusion.sample(denoiser, current, self.config.horizon, noise=node_noise)
        return result.joints, denoiser.gripper, result.ik_error, result.prediction_ik_error

    def _sample_plain(self, unet: UNetCall, tokens: Tensor, noise: Tensor) -> Tensor:
        """Plain DDIM in the baselines' space (joint, ee, erj), gripper channel last; returns the sample."""
        scheduler = DDIMScheduler.from_config(self.diffusion.sample_scheduler.config)
        scheduler.set_timesteps(self.config.num_inference_steps)
        sample = noise
        for t in scheduler.timesteps:
            timesteps = torch.full((noise.shape[0],), int(t), dtype=torch.long, device=tokens.device)
            prediction = unet(sample.to(tokens.device), timesteps, tokens).cpu().float()
            sample = scheduler.step(prediction, t, sample).prev_sample
        return sample
