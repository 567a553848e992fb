"""Pre- and post-processing pipelines of KADP.

Input: LeRobot's default steps (rename, add batch dimension, move to device), a step
that batches a lone (P, 3) point cloud, then :class:`KADPArmFeaturesProcessorStep`:
joint-space state and action become the network's features by batched FK (nodes for
KADP), the gripper a binary channel, and point cloud and nodes share ONE workspace map;
LeRobot's normaliser leaves them unchanged, because per-feature dataset statistics would
put the point cloud and the nodes in different frames, and scales only camera frames
(``observation.images.<name>``, float [0, 1] channels first, as LeRobot's datasets and
evaluation give them) by the dataset's per-channel mean and std.

Output: a safety step (:class:`KADPActionSafetyProcessorStep`) that every command
crosses before it reaches a robot (finite, inside the limits, a chunk rate-limited along
its steps; it remembers nothing between calls, so nothing crosses from one episode to
the next), then the move back to the CPU. Turning nodes into joints happens in
the policy, not here: the kinematically constrained reverse process solves the IK at
every denoising step and keeps the joint-space iterate, and it warm-starts from the
robot's current joints, which a LeRobot postprocessor (it sees only the action) does not
have. Both steps are registered with LeRobot's ``ProcessorStepRegistry``, so they are
saved with the checkpoint (``policy_preprocessor.json``, ``policy_postprocessor.json``)
and rebuilt by ``lerobot-eval`` from it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import torch

from lerobot.lerobot_types import PolicyAction
from lerobot.processor import (
    ObservationProcessorStep,
    PolicyActionProcessorStep,
    PolicyProcessorPipeline,
    ProcessorStep,
    ProcessorStepRegistry,
    TransitionKey,
)
from lerobot.lerobot_types import EnvTransition
from lerobot.utils.constants import OBS_STATE
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines

from lerobot_kadp.kinematics.command_limits import GRIPPER_CLOSE_THRESHOLD, binary_gripper, safe_joint_chunk
from lerobot_kadp.policy.configuration_kadp import POINTCLOUD_KEY, KADPConfig
from lerobot_kadp.policy.feature_conversion import (
    ACTION_FEATURES_KEY,
    ARM_FEATURES_KEY,
    CLOUD_FEATURES_KEY,
    FeatureConverter,
    FeatureSettings,
)
from lerobot_kadp.policy.joint_convention_processor import (
    KADPJointCommandConventionProcessorStep,
    KADPJointConventionProcessorStep,
)
from lerobot_kadp.kinematics import load_robot
from lerobot_kadp.policy.feature_preserving_step import FeaturePreservingStep

SAFETY_STEP_NAME = "kadp_action_safety_processor"
ARM_FEATURES_STEP_NAME = "kadp_arm_features_processor"
POINTCLOUD_BATCH_STEP_NAME = "kadp_pointcloud_batch_processor"


@ProcessorStepRegistry.register(POINTCLOUD_BATCH_STEP_NAME)
@dataclass
class PointCloudBatchProcessorStep(FeaturePreservingStep, ObservationProcessorStep):
    """Give a single (P, 3) point cloud a batch axis, (1, P, 3).

    LeRobot's batch step knows states (1-D) and images (3-D) but not point clouds; a
    robot or a single unbatched observation would otherwise reach the policy as (P, 3).
    Batched clouds ((B, P, 3) from lerobot-eval, (B, T_o, P, 3) from a dataset) pass.
    """

    key: str = POINTCLOUD_KEY

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        cloud = observation.get(self.key)
        if isinstance(cloud, torch.Tensor) and cloud.ndim == 2:
            observation[self.key] = cloud.unsqueeze(0)
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"key": self.key}


@ProcessorStepRegistry.register(ARM_FEATURES_STEP_NAME)
class KADPArmFeaturesProcessorStep(FeaturePreservingStep, ProcessorStep):
    """Joint-space batches -> the features KADP's networks read, by batched FK.

    Adds ``observation.arm_features`` (the arm in the action space's features, nodes =
    FK(joints) for KADP, then the gripper opening scaled to [-1, 1]) and, for a policy that
    reads the point cloud, ``observation.pointcloud_features`` (the cloud thinned to
    ``encoder_points`` and in the ONE workspace map shared with the nodes). Camera frames
    pass unchanged (LeRobot's normaliser, the pipeline's last step, scales them). With an
    action chunk (training) it adds the targets ``action_arm_features`` (the action's
    features, then the +-1 gripper channel).
    The raw joints stay: the IK warm start and the constrained forward process use them.
    Its settings are :class:`~lerobot_kadp.policy.feature_conversion.FeatureSettings`, saved with
    the checkpoint and rebuilt exactly; a checkpoint saved before a setting existed gets
    that setting's default.
    """

    def __init__(self, **settings: Any) -> None:
        unknown = sorted(set(settings) - {f.name for f in fields(FeatureSettings)})
        if unknown:
            raise ValueError(
                f"{ARM_FEATURES_STEP_NAME} got unknown settings {unknown}; "
                f"known: {[f.name for f in fields(FeatureSettings)]}"
            )
        self.settings = FeatureSettings(**settings)
        self._converter = FeatureConverter(self.settings)

    @classmethod
    def from_config(cls, config: KADPConfig) -> KADPArmFeaturesProcessorStep:
        return cls(**asdict(FeatureSettings.from_config(config)))

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        transition = dict(transition)
        observation = transition.get(TransitionKey.OBSERVATION)
        if isinstance(observation, dict) and OBS_STATE in observation:
            observation = dict(observation)
            observation[ARM_FEATURES_KEY] = self._converter.arm_features(observation[OBS_STATE])
            if self.settings.uses_pointcloud and POINTCLOUD_KEY in observation:
                observation[CLOUD_FEATURES_KEY] = self._converter.cloud_features(observation[POINTCLOUD_KEY])
            transition[TransitionKey.OBSERVATION] = observation
        action = transition.get(TransitionKey.ACTION)
        if isinstance(action, torch.Tensor) and action.ndim == 3:  # a training chunk (B, H, J + 1)
            complementary = dict(transition.get(TransitionKey.COMPLEMENTARY_DATA) or {})
            # The batch's episode_index and index name the episode and frame of a bad action.
            complementary[ACTION_FEATURES_KEY] = self._converter.action_features(action, complementary)
            transition[TransitionKey.COMPLEMENTARY_DATA] = complementary
        return transition

    def get_config(self) -> dict[str, Any]:
        return self.settings.as_json()


@ProcessorStepRegistry.register(SAFETY_STEP_NAME)
@dataclass
class KADPActionSafetyProcessorStep(FeaturePreservingStep, PolicyActionProcessorStep):
    """Make every action safe to send: finite, inside joint limits, rate-limited, binary gripper.

    It applies :func:`~lerobot_kadp.kinematics.command_limits.safe_joint_chunk` and
    :func:`~lerobot_kadp.kinematics.command_limits.binary_gripper`, the same rule as the policy, and
    remembers nothing between calls. LeRobot's evaluation resets the policy between
    episodes but never the processor pipelines, so a remembered last command would pull
    the first commands of an episode toward where the previous one ended. The rate limit
    against the robot's measured joints is the policy's (it has them; this step sees only
    the action): here a lone action (B, J + 1) is made finite and clamped, and a chunk
    (B, T, J + 1), as LeRobot's chunk consumers send it, is also rate-limited along T.
    A non-finite joint holds the chunk's previous step; with no previous step it is
    refused with ``ValueError`` (no command is the safe answer); a non-finite gripper
    command keeps the previous step's, else opens.

    Attributes:
        lower, upper: joint limits (radians), one value per joint.
        home: the arm's home configuration; kept for the checkpoint's record of the robot.
        max_step: largest change per joint between consecutive steps of a chunk (radians);
            empty means no rate limit (checkpoints saved before it existed).
        gripper_threshold: close at or above this command.
    """

    lower: list[float] = field(default_factory=list)
    upper: list[float] = field(default_factory=list)
    home: list[float] = field(default_factory=list)
    max_step: list[float] = field(default_factory=list)
    gripper_threshold: float = GRIPPER_CLOSE_THRESHOLD

    def __post_init__(self) -> None:
        if not (len(self.lower) == len(self.upper) == len(self.home)) or not self.lower:
            raise ValueError("lower, upper and home need one value per joint, the same count each")
        if any(hi <= lo for lo, hi in zip(self.lower, self.upper)):
            raise ValueError(f"joint limits need lower < upper, got {self.lower} and {self.upper}")
        if self.max_step and (len(self.max_step) != len(self.lower) or any(not s > 0 for s in self.max_step)):
            raise ValueError(f"max_step needs one positive value per joint, got {self.max_step}")

    def action(self, action: PolicyAction) -> PolicyAction:
        num_joints = len(self.lower)
        if action.shape[-1] != num_joints + 1 or action.ndim not in (2, 3):
            raise ValueError(
                f"KADP actions are (B, {num_joints + 1}) or (B, T, {num_joints + 1}): {num_joints} joints + gripper; "
                f"got shape {tuple(action.shape)}"
            )
        chunk = action.float() if action.ndim == 3 else action.float().unsqueeze(1)
        joints = safe_joint_chunk(
            chunk[..., :num_joints],
            torch.as_tensor(self.lower, dtype=chunk.dtype),
            torch.as_tensor(self.upper, dtype=chunk.dtype),
            torch.as_tensor(self.max_step, dtype=chunk.dtype) if self.max_step else None,
        )
        result = torch.cat([joints, binary_gripper(chunk[..., num_joints:], self.gripper_threshold)], dim=-1)
        return result if action.ndim == 3 else result.squeeze(1)

    def get_config(self) -> dict[str, Any]:
        return {
            "lower": list(self.lower),
            "upper": list(self.upper),
            "home": list(self.home),
            "max_step": list(self.max_step),
            "gripper_threshold": self.gripper_threshold,
        }


def make_safety_step(config: KADPConfig) -> KADPActionSafetyProcessorStep:
    """The safety step for ``config.robot`` (limits, home and speed limits read from its description)."""
    robot = load_robot(config.robot, config.nodes)
    return KADPActionSafetyProcessorStep(
        lower=[float(x) for x in robot.lower],
        upper=[float(x) for x in robot.upper],
        home=[float(x) for x in robot.home],
        max_step=[float(x) for x in config.max_joint_step(robot.velocity_limits)],
    )


def make_kadp_pre_post_processors(
    config: KADPConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
    **kwargs: Any,
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    """(preprocessor, postprocessor) for a KADP policy.

    ``dataset_stats`` is accepted for LeRobot's factory; with KADP's identity
    normalisation mapping the statistics never change a value. An arm whose description
    has a joint convention (the SO-101's degrees and 0-100 gripper) gets a conversion step
    on each side (:mod:`lerobot_kadp.policy.joint_convention_processor`); others get none.
    """
    steps = make_default_policy_processor_steps(config, dataset_stats)
    to_internal = KADPJointConventionProcessorStep.for_robot(config.robot, config.gripper_max_opening)
    to_robot = KADPJointCommandConventionProcessorStep.for_robot(config.robot)
    return make_policy_processor_pipelines(
        input_steps=[
            steps.rename_observations, steps.add_batch_dim, PointCloudBatchProcessorStep(), steps.to_device,
            *([to_internal] if to_internal else []), KADPArmFeaturesProcessorStep.from_config(config), steps.normalize,
        ],
        output_steps=[steps.unnormalize, make_safety_step(config), *([to_robot] if to_robot else []), steps.to_cpu],
    )
