"""KADP as a LeRobot policy: nodes in, nodes out, joints to the robot.

Datasets and the simulator speak joints (``observation.state`` = 7 joints + gripper
opening, ``action`` = 7 joint targets + gripper command); the preprocessor turns them
into the network's features (:mod:`lerobot_kadp.policy.feature_conversion`; the policy runs the
same code on a raw batch), so a plain joint-space LeRobotDataset trains it. This module is
the LeRobot wrapper around three parts, one job each:

* :mod:`lerobot_kadp.policy.action_spaces`: the action space (KADP's nodes, or a baseline's
  joints / poses) and its whole diffusion: training pair, sampling, decoding to joints;
* :mod:`lerobot_kadp.policy.kadp_networks`: the networks as one ``nn.Module`` (encoder, U-Net, EMA,
  IK-MLP), which compute the loss and generate chunks;
* :mod:`lerobot_kadp.kinematics.command_limits`: the one safety rule every command crosses.

What stays here is LeRobot's API: batch checks, the observation and action queues, the
executable slice of a chunk, the output safety, the model card and the checkpoint loading.
Before it acts on an observation, the policy checks that the env or robot gives what it was
trained on (:mod:`lerobot_kadp.policy.deployment_checks`: the point count, the cameras, the
arm, the cloud itself; the task only warns).
Every ``predict_action_chunk`` records its inference time and IK error
(:class:`~lerobot_kadp.policy.chunk_metrics.ChunkMetrics`); the summary is logged when an
evaluation hands the policy back (lerobot-eval ends with ``policy.train(...)``).
"""

import logging
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file
from torch import Tensor, nn

from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.policies.utils import log_model_loading_keys, populate_queues
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.device_utils import resolve_safetensors_device

# Imported for its side effect: it registers the output safety step with LeRobot's
# ProcessorStepRegistry, which lerobot-eval needs before it can load a checkpoint's
# postprocessor (LeRobot imports modeling_kadp first, when it builds the policy).
from lerobot_kadp.policy import processor_kadp  # noqa: F401
from lerobot_kadp.policy.action_spaces import DiffusionSettings
from lerobot_kadp.policy.chunk_metrics import ChunkMetrics
from lerobot_kadp.policy.deployment_checks import DeploymentCheck
from lerobot_kadp.kinematics.command_limits import safe_joint_chunk
from lerobot_kadp.policy.configuration_kadp import POINTCLOUD_KEY, KADPConfig
from lerobot_kadp.policy.feature_conversion import (
    ACTION_FEATURES_KEY,
    ARM_FEATURES_KEY,
    CLOUD_FEATURES_KEY,
    FeatureConverter,
    FeatureSettings,
)
from lerobot_kadp.policy.gripper_channel import channel_to_command
from lerobot_kadp.policy.kadp_networks import KADPModel
from lerobot_kadp.kinematics import RobotKinematics
from lerobot_kadp.policy.model_card import kadp_model_card
from lerobot_kadp.policy.rtc_inpainting import prefix_from_leftover

logger = logging.getLogger(__name__)

def _millimetres(metres: Tensor | None) -> Tensor | None:
    return None if metres is None else metres * 1000.0


def _with_time_axis(x: Tensor, feature_ndim: int, steps: int) -> Tensor:
    """(B, T, *feature) unchanged; (B, *feature) repeated to (B, steps, *feature)."""
    if x.ndim == feature_ndim + 2:
        return x
    if x.ndim == feature_ndim + 1:
        return x.unsqueeze(1).expand(-1, steps, *x.shape[1:])
    raise ValueError(f"expected (B, T, ...) or (B, ...) with {feature_ndim} feature dims, got {tuple(x.shape)}")


class KADPPolicy(PreTrainedPolicy):
    """Kinematics-Aware Diffusion Policy (node space with kinematic constraints by default)."""

    config_class = KADPConfig
    name = "kadp"

    def __init__(self, config: KADPConfig, **kwargs) -> None:
        """``kwargs`` come from LeRobot's factory. ``dataset_meta`` names the arm the data was
        recorded on (adopted when the config names none) and the tasks, which the config
        records for the deployment checks; ``dataset_stats`` are unused: KADP normalises by
        the workspace box and the joint limits, never by statistics."""
        dataset_meta = kwargs.get("dataset_meta")
        if dataset_meta is not None:
            config.remember_training_data(dataset_meta)
        adopted = config.adopt_dataset_robot(getattr(dataset_meta, "robot_type", None))
        if adopted is not None:
            logger.info("KADP: robot %r, the arm the dataset was recorded on", adopted)
            # LeRobot checked the feature names against the arm before it was adopted.
            config.set_dataset_feature_metadata(dataset_meta.features)
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.features = FeatureConverter(FeatureSettings.from_config(config), DiffusionSettings.from_config(config))
        self.robot: RobotKinematics = self.features.robot
        self.action_space = self.features.action_space
        self.model = KADPModel(config, self.action_space, self.robot, self.features.state_dim)
        # The last chunk's two IK errors, mm per batch element (None in joint space); see ChunkMetrics.
        self.last_prediction_ik_error_mm: Tensor | None = None
        self.last_command_ik_error_mm: Tensor | None = None
        self.chunk_metrics = ChunkMetrics()
        self._max_step = torch.as_tensor(config.max_joint_step(self.robot.velocity_limits), dtype=torch.float32)
        self._lower = torch.as_tensor(self.robot.lower, dtype=torch.float32)
        self._upper = torch.as_tensor(self.robot.upper, dtype=torch.float32)
        self._queues: dict[str, deque] = {}
        # What the checkpoint was trained on, checked against what it is asked to act on.
        self.deployment_check = DeploymentCheck.from_config(config)
        self.reset()

    # ------------------------------------------------------------------ LeRobot API
    @classmethod
    def _load_as_safetensor(cls, model: "KADPPolicy", model_file: str, map_location: str, strict: bool) -> "KADPPolicy":
        """LeRobot's weight loading, with an error that names the file and what is wrong with it.

        safetensors reports a truncated file as a bare ``invalid header length`` and a
        checkpoint of another configuration as a list of tensor names; neither says which
        file, nor what to do.
        """
        if model.deployment_check.checkpoint is None:  # lerobot's CLIs set pretrained_path, from_pretrained does not
            model.deployment_check.checkpoint = str(Path(model_file).parent)
        try:
            state = load_file(model_file, device=resolve_safetensors_device(map_location))
            missing, unexpected = model.load_state_dict(state, strict=strict)
        except Exception as error:  # safetensors raises its own error type, torch a RuntimeError
            raise ValueError(
                f"cannot load the KADP weights in {model_file}: {type(error).__name__}: {str(error)[:500]}. "
                "The file is truncated or corrupt, or it was saved with another configuration than the "
                "config.json beside it; re-download or re-save the checkpoint."
            ) from error
        log_model_loading_keys(missing, unexpected)
        return model

    def generate_model_card(self, dataset_repo_id: str, model_type: str, license: str | None, tags: list[str] | None,
                            cfg=None, dataset_meta=None):
        """KADP's card (robot, nodes, action space, dataset, the lerobot-eval command), not LeRobot's generic one."""
        return kadp_model_card(self.config, cfg, dataset_repo_id)

    def train(self, mode: bool = True) -> "KADPPolicy":
        """Also the end of an evaluation: log and clear the chunk metrics gathered since the last one.

        Both lerobot-eval and lerobot-train's periodic evaluation hand the policy back
        with ``policy.train(was_training)`` once every episode has run.
        """
        metrics: ChunkMetrics | None = getattr(self, "chunk_metrics", None)
        if metrics is not None:
            metrics.log_and_clear(f"{self.name} ({self.config.action_space})")
        return super().train(mode)

    def get_optim_params(self) -> list[nn.Parameter] | list[dict]:
        """Everything but the frozen IK-MLP and the weight averages (two parameter groups
        when ``optimizer_lr_backbone`` is set)."""
        return self.model.optim_parameters()

    def update(self) -> None:
        """lerobot-train calls this after each optimizer step: the model counts it and folds the EMA."""
        self.model.count_optimizer_step()

    def reset(self) -> None:
        """Clear the observation history and the action queue; call on every env reset."""
        self._queues = {
            key: deque(maxlen=self.config.n_obs_steps)
            for key in (OBS_STATE, ARM_FEATURES_KEY, CLOUD_FEATURES_KEY, *self.config.camera_keys)
        }
        self._queues[ACTION] = deque(maxlen=self.config.n_action_steps)

    def noise_shape(self, batch_size: int) -> tuple[int, int, int]:
        """Shape of the ``noise`` argument of :meth:`predict_action_chunk`.

        The last axis is the diffusion space (joints when constrained, flattened nodes
        when not, normalised joints in joint space) followed by the gripper channel.
        """
        return self.action_space.noise_shape(batch_size, self.config.horizon)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """One action (B, 8) for the current step, from a queue refilled every ``n_action_steps``.

        The queue holds exactly what :meth:`predict_action_chunk` returned, executed in order.
        An observation unlike the trained ones is refused first (see
        :mod:`~lerobot_kadp.policy.deployment_checks`).
        """
        batch = {k: v for k, v in batch.items() if k != ACTION}
        self.deployment_check(batch)
        uses_cloud = self.config.uses_pointcloud
        if ARM_FEATURES_KEY not in batch or (uses_cloud and CLOUD_FEATURES_KEY not in batch):
            # Called without the preprocessor: the features of this step, by the same code.
            self._require(batch, (OBS_STATE, *((POINTCLOUD_KEY,) if uses_cloud else ())))
            batch[ARM_FEATURES_KEY] = self.features.arm_features(batch[OBS_STATE])
            if uses_cloud:
                batch[CLOUD_FEATURES_KEY] = self.features.cloud_features(batch[POINTCLOUD_KEY])
        self._require(batch, self.config.camera_keys)
        self._queues = populate_queues(self._queues, batch)
        if len(self._queues[ACTION]) == 0:
            keys = (OBS_STATE, ARM_FEATURES_KEY, *((CLOUD_FEATURES_KEY,) if uses_cloud else ()), *self.config.camera_keys)
            stacked = {key: torch.stack(list(self._queues[key]), dim=1) for key in keys}
            chunk = self.predict_action_chunk(stacked, noise=noise)
            self._queues[ACTION].extend(chunk.transpose(0, 1))
        return self._queues[ACTION].popleft()

    @property
    def rtc_chunk_length(self) -> int:
        """Actions a real-time-chunking chunk holds: every step of the horizon from the current one on."""
        return self.config.horizon - (self.config.n_obs_steps - 1)

    def supports_rtc(self) -> bool:
        """Real-time chunking: ``lerobot-rollout --inference.type=rtc`` may drive this policy
        (:meth:`predict_action_chunk` takes ``inference_delay`` and ``prev_chunk_left_over``)."""
        return True

    @torch.no_grad()
    def predict_action_chunk(
        self,
        batch: dict[str, Tensor],
        noise: Tensor | None = None,
        generator: torch.Generator | None = None,
        inference_delay: int | None = None,
        prev_chunk_left_over: Tensor | None = None,
    ) -> Tensor:
        """The ``n_action_steps`` actions (B, n_action_steps, J + 1) to execute from the current step on
        (under real-time chunking, every executable step of the horizon: :attr:`rtc_chunk_length`).

        As LeRobot's own diffusion policy, the predicted horizon starts at the oldest
        observation step and the executable actions are its steps ``n_obs_steps - 1`` on.
        Each is IK joints and a gripper command 0 / 1, finite and inside the limits, and
        each joint command moves at most one control period's worth of the arm's speed
        limit from the one before, the first from the robot's current joints
        (:func:`~lerobot_kadp.kinematics.command_limits.safe_joint_chunk`, the rule the output safety
        step applies too).

        Observations are (B, T_o, ...) or, for a single step, (B, ...) (repeated). The IK
        warm start is the latest observed configuration. ``noise`` (see
        :meth:`noise_shape`) or ``generator`` make the result reproducible.

        Real-time chunking (``lerobot-rollout --inference.type=rtc``, which always passes both
        RTC arguments, ``None`` leftover on its first call): the chunk holds every executable
        step of the horizon (:attr:`rtc_chunk_length`, its first ``n_action_steps`` rows those
        of the chunk without RTC), so that the next call's leftover carries the plan beyond
        the steps the robot executes meanwhile. ``prev_chunk_left_over``
        (T, J + 1) or (B, T, J + 1) is the last chunk's unexecuted rows as this method
        returned them, and the first ``inference_delay`` actions of the new chunk follow
        them (inpainted during sampling in the action space's own diffused space, see
        :mod:`~lerobot_kadp.policy.rtc_inpainting`), the next ``inference_delay`` are
        released towards the new plan. The rate limit then chains from the leftover's
        first row instead of the observed joints, so that the actions LeRobot executes
        (from row ``inference_delay`` on) continue the leftover rows the robot executed
        meanwhile. With the defaults (None, None) the chunk is exactly the one without RTC.

        Raises:
            DeploymentMismatchError: (a ``ValueError``) an observation unlike the trained ones:
                another point count, arm or camera set, or depth images without the cloud
                (:mod:`~lerobot_kadp.policy.deployment_checks`; another task only warns).
            ValueError: a batch, ``noise``, ``inference_delay`` (outside ``[0, rtc_chunk_length]``)
                or ``prev_chunk_left_over`` of the wrong shape, naming the one expected.
            TypeError: an ``inference_delay`` that is no integer, a leftover that is no tensor.
        """
        self.deployment_check(batch)
        start_time = time.perf_counter()
        clouds, states, joints = self._observation_inputs(batch)
        batch_size = states.shape[0]
        if noise is None:
            noise = torch.randn(self.noise_shape(batch_size), generator=generator)
        noise = noise.detach().cpu().to(torch.float32)
        if tuple(noise.shape) != self.noise_shape(batch_size):
            raise ValueError(f"noise must have shape {self.noise_shape(batch_size)}, got {tuple(noise.shape)}")
        real_time = inference_delay is not None or prev_chunk_left_over is not None
        length = self.rtc_chunk_length if real_time else self.config.n_action_steps
        prefix = prefix_from_leftover(
            prev_chunk_left_over, 0 if inference_delay is None else inference_delay, batch_size=batch_size,
            horizon=self.config.horizon, first_executed=self.config.n_obs_steps - 1, chunk_length=length,
            lower=self._lower, upper=self._upper,
        )
        current = joints[:, -1].detach().cpu().double().numpy()
        current = np.clip(current, self.robot.lower, self.robot.upper)
        with self.action_space.inpainting(prefix):
            chunk = self.model.generate(clouds, states, noise, current, images=self._image_inputs(batch))
        arm, gripper = chunk.joints, chunk.gripper
        command_error_m, prediction_error_m = chunk.command_ik_error, chunk.prediction_ik_error
        start = self.config.n_obs_steps - 1
        executed = slice(start, start + length)
        # The rate limit's chain starts at the robot's joints, or under RTC at the leftover's
        # first row: the command due next, already limited from the ones before it.
        reference = torch.as_tensor(current, dtype=torch.float32) if prefix is None else prefix.joints[:, start]
        arm = safe_joint_chunk(
            arm[:, executed].float(), self._lower, self._upper, self._max_step, reference=reference,
        )
        gripper = channel_to_command(gripper[:, executed])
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
        clouds, states, joints, targets, keep, images = self.loss_inputs(batch)
        per_sample, report = self.model.compute_loss(clouds, states, joints, targets, keep, images=images)
        if reduction == "none":
            return per_sample, report
        return per_sample.mean(), report

    # ------------------------------------------------------------------ batches
    def loss_inputs(self, batch: dict[str, Tensor]) -> tuple:
        """What :meth:`forward` hands ``KADPModel.compute_loss`` for a dataset batch: clouds
        (B, T_o, P, 3) or None, state features (B, T_o, S), action joints (B, H, J) radians,
        action features (B, H, D + 1), the steps that count (B, H) or None, the camera frames.

        Raises:
            ValueError: no ``action``, or one of the wrong shape.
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
        keep = None
        if self.config.do_mask_loss_for_padding and "action_is_pad" in batch:
            keep = ~batch["action_is_pad"].bool()
        joints = actions[..., : self.robot.num_joints].float()
        return clouds, states, joints, targets.float(), keep, self._image_inputs(batch)

    @staticmethod
    def _require(batch: dict[str, Tensor], keys: tuple[str, ...]) -> None:
        for key in keys:
            if key not in batch:
                raise ValueError(f"KADPPolicy needs '{key}' in the batch; got keys {sorted(batch)}")

    def _observation_inputs(self, batch: dict[str, Tensor]) -> tuple[Tensor | None, Tensor, Tensor]:
        """(normalised clouds (B, T_o, P, 3), or None for a policy that reads no cloud; state
        features (B, T_o, S); joints (B, T_o, J)).

        The features come from the preprocessor (``observation.arm_features``,
        ``observation.pointcloud_features``) or, for a raw batch, from the same encoder here.
        """
        self._require(batch, (OBS_STATE,))
        steps = self.config.n_obs_steps
        state = _with_time_axis(batch[OBS_STATE], 1, steps).float()
        num_joints = self.robot.num_joints
        uses_cloud = self.config.uses_pointcloud
        clouds = None
        if ARM_FEATURES_KEY in batch and (CLOUD_FEATURES_KEY in batch or not uses_cloud):
            states = _with_time_axis(batch[ARM_FEATURES_KEY], 1, steps).float()
            if uses_cloud:
                clouds = _with_time_axis(batch[CLOUD_FEATURES_KEY], 2, steps).float()
        else:
            if uses_cloud:
                self._require(batch, (POINTCLOUD_KEY,))
                clouds = _with_time_axis(batch[POINTCLOUD_KEY], 2, steps)
            states = None
            if state.shape[1] == steps and (clouds is None or clouds.shape[1] == steps):
                states = self.features.arm_features(state)
                if clouds is not None:
                    clouds = self.features.cloud_features(clouds)
        if (
            states is None or state.shape[-1] != num_joints + 1 or state.shape[1] != steps
            or states.shape[-1] != self.features.state_dim
            or (clouds is not None and (clouds.shape[1] != steps or clouds.shape[-1] != 3))
        ):
            expected = f"'{OBS_STATE}' (B, {steps}, {num_joints + 1})"
            got = f"{tuple(state.shape)}"
            if uses_cloud:
                expected += f" and '{POINTCLOUD_KEY}' (B, {steps}, P, 3)"
                got += f" and {tuple(clouds.shape)}"
            raise ValueError(f"expected {expected}; got {got}")
        return clouds, states, state[..., :num_joints]

    def _image_inputs(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The frames of the cameras the policy reads, {key: (B, T_o, 3, H, W) float} (empty for none).

        Frames come as LeRobot's datasets and evaluation give them (float, channels first,
        [0, 1], then normalised by the preprocessor); a single step (B, 3, H, W) is repeated.
        """
        self._require(batch, self.config.camera_keys)
        steps = self.config.n_obs_steps
        images = {}
        for key in self.config.camera_keys:
            expected = tuple(self.config.input_features[key].shape)
            frames = batch[key]
            if frames.ndim not in (4, 5) or tuple(frames.shape[-3:]) != expected:
                raise ValueError(f"'{key}' must be (B, {steps}, *{expected}) or (B, *{expected}) camera frames, "
                                 f"got {tuple(frames.shape)}")
            frames = _with_time_axis(frames, 3, steps)
            if frames.shape[1] != steps:
                raise ValueError(f"'{key}' must hold {steps} observation steps, got {tuple(frames.shape)}")
            images[key] = frames
        return images
