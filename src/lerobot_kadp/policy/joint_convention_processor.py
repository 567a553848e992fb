"""Processor steps between a robot's own joint convention and the kinematics core's units.

A LeRobot dataset of an SO-101 stores ``shoulder_pan.pos`` ... in degrees and
``gripper.pos`` from 0 (closed) to 100 (open); the follower's driver takes actions in
the same units. KADP's features, IK and safety limits work in radians, a gripper opening
and a [0, 1] gripper command. The input step converts ``observation.state`` and (in
training) ``action`` on the way in, before FK turns them into nodes; the output step
converts the commands back after the safety step has clamped them, so a checkpoint
trained on such a dataset drives the robot in its own units. Both steps carry the
convention's numbers (not only the robot's name) in the processor JSON, so a checkpoint
keeps converting as it was trained whatever later versions of a description say.

Arms without a convention (the Panda records in KADP's own units) get neither step, so
their pipelines and processor JSON are exactly what they were.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch

from lerobot.lerobot_types import EnvTransition, PolicyAction
from lerobot.processor import PolicyActionProcessorStep, ProcessorStep, ProcessorStepRegistry, TransitionKey
from lerobot.utils.constants import OBS_STATE

from lerobot_kadp.kinematics.convention import JointConvention
from lerobot_kadp.kinematics.registry import get_description
from lerobot_kadp.policy.feature_preserving_step import FeaturePreservingStep

INPUT_STEP_NAME = "kadp_joint_convention_processor"
OUTPUT_STEP_NAME = "kadp_joint_command_convention_processor"


@dataclass
class _ConventionFields:
    """The numbers of a :class:`JointConvention` as processor fields (JSON-friendly lists)."""

    joint_scale: list[float] = field(default_factory=list)
    joint_offset: list[float] = field(default_factory=list)
    gripper_closed: float = 0.0
    gripper_open: float = 100.0

    def _convention(self) -> JointConvention:
        count = len(self.joint_scale)
        if count == 0:
            raise ValueError("a joint convention step needs joint_scale and joint_offset, one value per joint")
        names = tuple(f"joint{i}" for i in range(count)) + ("gripper",)
        return JointConvention(
            state_names=names, action_names=names, joint_scale=tuple(self.joint_scale),
            joint_offset=tuple(self.joint_offset), gripper_closed=self.gripper_closed, gripper_open=self.gripper_open,
        )

    def _convention_config(self) -> dict[str, Any]:
        return {
            "joint_scale": [float(x) for x in self.joint_scale],
            "joint_offset": [float(x) for x in self.joint_offset],
            "gripper_closed": float(self.gripper_closed),
            "gripper_open": float(self.gripper_open),
        }


def _fields_of(robot: str) -> dict[str, Any] | None:
    convention = get_description(robot).convention
    if convention is None:
        return None
    return {
        "joint_scale": list(convention.joint_scale), "joint_offset": list(convention.joint_offset),
        "gripper_closed": convention.gripper_closed, "gripper_open": convention.gripper_open,
    }


@ProcessorStepRegistry.register(INPUT_STEP_NAME)
@dataclass
class KADPJointConventionProcessorStep(FeaturePreservingStep, _ConventionFields, ProcessorStep):
    """``observation.state`` and ``action`` from the robot's convention to radians, opening and command.

    Attributes:
        gripper_max_opening: the opening the fully open gripper maps to (the config's field).
    """

    gripper_max_opening: float = 1.0

    def __post_init__(self) -> None:
        self._rule = self._convention()

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        transition = dict(transition)
        observation = transition.get(TransitionKey.OBSERVATION)
        if isinstance(observation, dict) and isinstance(observation.get(OBS_STATE), torch.Tensor):
            observation = dict(observation)
            observation[OBS_STATE] = self._rule.state_to_internal(observation[OBS_STATE], self.gripper_max_opening)
            transition[TransitionKey.OBSERVATION] = observation
        action = transition.get(TransitionKey.ACTION)
        if isinstance(action, torch.Tensor):
            transition[TransitionKey.ACTION] = self._rule.action_to_internal(action)
        return transition

    def get_config(self) -> dict[str, Any]:
        return {**self._convention_config(), "gripper_max_opening": float(self.gripper_max_opening)}

    @classmethod
    def for_robot(cls, robot: str, gripper_max_opening: float) -> KADPJointConventionProcessorStep | None:
        """The step for ``robot``'s convention; None when it has none (nothing to convert)."""
        fields = _fields_of(robot)
        return None if fields is None else cls(**fields, gripper_max_opening=float(gripper_max_opening))


@ProcessorStepRegistry.register(OUTPUT_STEP_NAME)
@dataclass
class KADPJointCommandConventionProcessorStep(FeaturePreservingStep, _ConventionFields, PolicyActionProcessorStep):
    """Safe commands (radians + gripper command) -> the robot's convention (e.g. degrees, gripper 0-100)."""

    def __post_init__(self) -> None:
        self._rule = self._convention()

    def action(self, action: PolicyAction) -> PolicyAction:
        return self._rule.action_from_internal(action)

    def get_config(self) -> dict[str, Any]:
        return self._convention_config()

    @classmethod
    def for_robot(cls, robot: str) -> KADPJointCommandConventionProcessorStep | None:
        """The step for ``robot``'s convention; None when it has none."""
        fields = _fields_of(robot)
        return None if fields is None else cls(**fields)
