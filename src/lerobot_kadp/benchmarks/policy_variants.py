"""The policies ``kadp-bench policy`` compares, each with its optimizer preset and preprocessing.

KADP's variants (:data:`KADP_VARIANTS`), a trained KADP checkpoint (:data:`TRAINED`) and
LeRobot's Diffusion Policy (:data:`REFERENCE`), built with the same diffusion settings and
U-Net widths, as :class:`BenchedPolicy` objects the timing loop calls alike.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_kadp.benchmarks.policy_batches import Episode
from lerobot_kadp.feature_keys import POINTCLOUD_KEY

KADP_VARIANTS: dict[str, dict[str, Any]] = {
    "kadp": {},
    "kadp_eager": {"traced_inference": False},
    "kadp_no_kc": {"kinematic_constraints": False},
    "joint": {"action_space": "joint"},
    "ee": {"action_space": "ee"},
    "erj": {"action_space": "erj"},
}
"""KADP variant name -> ``KADPConfig`` overrides (preset ``cpu`` unless overridden)."""

REFERENCE = "diffusion"
"""LeRobot's own Diffusion Policy, the baseline every ratio is taken against."""

TRAINED = "kadp_trained"
"""A trained KADP checkpoint (``--kadp-checkpoint``): its chunks cost what a deployed policy's do,
since the IK's iteration count depends on the predictions."""

CHECKPOINT_FILES = ("config.json", "model.safetensors")
"""What a saved policy folder (``.../checkpoints/last/pretrained_model``) must hold."""


def missing_checkpoint_files(folder: str) -> list[str]:
    """The files of :data:`CHECKPOINT_FILES` that ``folder`` lacks (empty: it can be loaded)."""
    from pathlib import Path

    return [name for name in CHECKPOINT_FILES if not (Path(folder) / name).is_file()]




def known_variants() -> list[str]:
    return [*KADP_VARIANTS, REFERENCE]


# ---------------------------------------------------------------------------- variants
@dataclass
class BenchedPolicy:
    """One variant: its policy, its optimizer, its preprocessing and its view of the shared batches.

    ``raw_train_batches`` / ``raw_observations`` are the shared raw batches; ``preprocess``
    turns one into what the policy reads, and the timed calls use its results.
    """

    name: str
    policy: torch.nn.Module
    optimizer: torch.optim.Optimizer
    grad_clip_norm: float
    raw_train_batches: list[dict[str, Tensor]]
    raw_observations: list[dict[str, Tensor]]
    preprocess: Callable[[dict[str, Tensor]], dict[str, Tensor]]
    acting_state: dict[str, Tensor] | None = None
    """Weights to act with, restored before chunks are timed (a checkpoint's, untouched by the timed training)."""

    def __post_init__(self) -> None:
        self.train_batches = [self.preprocess(batch) for batch in self.raw_train_batches]
        self.observations = [self.preprocess(batch) for batch in self.raw_observations]

    def preprocess_step(self, index: int) -> dict[str, Tensor]:
        return self.preprocess(self.raw_train_batches[index % len(self.raw_train_batches)])

    def restore_acting_state(self) -> None:
        if self.acting_state is not None:
            self.policy.load_state_dict(self.acting_state)

    def train_step(self, index: int) -> None:
        loss, _ = self.policy.forward(self.train_batches[index % len(self.train_batches)])
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self._parameters, self.grad_clip_norm)
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        if hasattr(self.policy, "update"):  # what lerobot-train does after each step (KADP: its EMA)
            self.policy.update()

    def predict_chunk(self, index: int) -> Tensor:
        return self.policy.predict_action_chunk(self.observations[index % len(self.observations)])

    @property
    def _parameters(self) -> list[torch.nn.Parameter]:
        return [p for group in self.optimizer.param_groups for p in group["params"]]

    @property
    def parameter_count(self) -> int:
        return sum(p.numel() for p in self._parameters)


def preset_optimizer(policy, config) -> tuple[torch.optim.Optimizer, float]:
    """(optimizer, gradient-clip norm) of the policy's training preset, as lerobot-train builds them."""
    preset = config.get_optimizer_preset()
    return preset.build(policy.get_optim_params()), preset.grad_clip_norm


def observation_only(batch: dict[str, Tensor], index: int) -> dict[str, Tensor]:
    """Sample ``index`` of a batch as a batch of one, observations only."""
    return {k: v[index : index + 1] for k, v in batch.items() if k.startswith("observation.")}


def build_kadp(name: str, overrides: dict[str, Any], num_points: int, train: list[dict], obs: list[dict],
               seed: int) -> BenchedPolicy:
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_kadp.policy.configuration_kadp import KADPConfig
    from lerobot_kadp.policy.modeling_kadp import KADPPolicy

    config = KADPConfig(
        device="cpu",
        input_features={
            OBS_STATE: PolicyFeature(FeatureType.STATE, (8,)),
            POINTCLOUD_KEY: PolicyFeature(FeatureType.ENV, (num_points, 3)),
        },
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
        **overrides,
    )
    torch.manual_seed(seed)
    policy = KADPPolicy(config)
    return BenchedPolicy(name, policy, *preset_optimizer(policy, config), train, obs, kadp_preprocessing(config))


def kadp_preprocessing(config) -> Callable[[dict[str, Tensor]], dict[str, Tensor]]:
    """Batch -> batch through KADP's saved preprocessor step for ``config``, as the pipeline runs it."""
    from lerobot.processor.converters import batch_to_transition, transition_to_batch

    from lerobot_kadp.policy.processor_kadp import KADPArmFeaturesProcessorStep

    step = KADPArmFeaturesProcessorStep.from_config(config)

    def preprocess(batch: dict[str, Tensor]) -> dict[str, Tensor]:
        return transition_to_batch(step(batch_to_transition(batch)))

    return preprocess


def load_trained_kadp(
    checkpoint: str, train: list[dict], obs: list[dict], num_inference_steps: int | None = None
) -> BenchedPolicy:
    """A saved KADP policy (a ``pretrained_model`` folder), timed like the other variants.

    Its training steps use its own optimizer preset; its chunks are timed with the
    checkpoint's weights, restored after the timed training steps have changed them, and
    ``num_inference_steps`` DDIM steps (None: the checkpoint's own).
    """
    import copy

    from lerobot_kadp.policy.modeling_kadp import KADPPolicy

    missing = missing_checkpoint_files(checkpoint)
    if missing:
        raise ValueError(f"{checkpoint} must be a saved KADP policy folder; missing {missing}")
    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    config = KADPConfig.from_pretrained(checkpoint)
    if num_inference_steps is not None:
        config.num_inference_steps = num_inference_steps
    policy = KADPPolicy.from_pretrained(checkpoint, config=config)
    policy.config.device = "cpu"
    policy.to("cpu")
    state = copy.deepcopy(policy.state_dict())
    return BenchedPolicy(TRAINED, policy, *preset_optimizer(policy, policy.config), train, obs,
                         kadp_preprocessing(policy.config), acting_state=state)


def reference_config_kwargs(kadp_config) -> dict[str, Any]:
    """DiffusionConfig settings that mirror a KADP config: same schedules, sizes and chunking."""
    return {
        "n_obs_steps": kadp_config.n_obs_steps,
        "horizon": kadp_config.horizon,
        "n_action_steps": kadp_config.n_action_steps,
        "down_dims": tuple(kadp_config.down_dims),
        "kernel_size": kadp_config.kernel_size,
        "n_groups": kadp_config.n_groups,
        "diffusion_step_embed_dim": 64,  # KADP's U-Net step embedding width
        "num_train_timesteps": kadp_config.num_train_timesteps,
        "num_inference_steps": kadp_config.num_inference_steps,
        "beta_schedule": kadp_config.beta_schedule,
        "noise_scheduler_type": "DDIM",
        "pretrained_backbone_weights": None,  # no images: nothing to download
    }


def build_reference(env_points: int, train: list[dict], obs: list[dict], seed: int,
                    preprocess: Callable[[dict[str, Tensor]], dict[str, Tensor]]) -> BenchedPolicy:
    """LeRobot's DiffusionPolicy on normalised state + flattened, downsampled cloud."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    config = DiffusionConfig(
        device="cpu",
        input_features={
            OBS_STATE: PolicyFeature(FeatureType.STATE, (8,)),
            OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (env_points * 3,)),
        },
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
        **reference_config_kwargs(KADPConfig(device="cpu")),
    )
    torch.manual_seed(seed)
    policy = DiffusionPolicy(config)
    return BenchedPolicy(REFERENCE, policy, *preset_optimizer(policy, config), train, obs, preprocess)


class ReferenceInputs:
    """Turns the shared raw batches into what LeRobot's diffusion policy reads after its processors.

    Min/max statistics (to [-1, 1], LeRobot's MIN_MAX) come from all the frames used, as
    a dataset's statistics would; the cloud is downsampled to fixed, evenly spread indices.
    """

    def __init__(self, episodes: list[Episode], env_points: int) -> None:
        num_points = episodes[0].clouds.shape[1]
        if not 1 <= env_points <= num_points:
            raise ValueError(f"--env-state-points must be in [1, {num_points}], got {env_points}")
        self.indices = torch.from_numpy(np.linspace(0, num_points - 1, env_points).round().astype(np.int64))
        states = np.concatenate([e.states for e in episodes])
        actions = np.concatenate([e.actions for e in episodes])
        clouds = np.concatenate([e.clouds[:, self.indices.numpy()].reshape(len(e), -1) for e in episodes])
        self.stats = {key: (torch.from_numpy(x.min(0)), torch.from_numpy(x.max(0)))
                      for key, x in ((OBS_STATE, states), (ACTION, actions), (OBS_ENV_STATE, clouds))}

    def _normalise(self, key: str, x: Tensor) -> Tensor:
        low, high = self.stats[key]
        return (x - low) / (high - low).clamp(min=1e-8) * 2.0 - 1.0

    def __call__(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        cloud = batch[POINTCLOUD_KEY][:, :, self.indices].flatten(-2)
        converted = {
            OBS_STATE: self._normalise(OBS_STATE, batch[OBS_STATE]),
            OBS_ENV_STATE: self._normalise(OBS_ENV_STATE, cloud),
        }
        if ACTION in batch:
            converted[ACTION] = self._normalise(ACTION, batch[ACTION])
            converted["action_is_pad"] = batch["action_is_pad"]
        return converted
