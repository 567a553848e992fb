"""How a robot's own interface writes its joints and gripper, and the map to KADP's units.

The kinematics core works in radians, the gripper state as an opening in
``[0, gripper_max_opening]`` (0 closed) and the gripper action as a command in [0, 1]
(>= 0.5 closes). A real robot, and the LeRobot datasets recorded on it, may use other
units and names: LeRobot's SO-101 follower writes ``shoulder_pan.pos`` ... in degrees
and ``gripper.pos`` from 0 (closed) to 100 (open). A :class:`JointConvention` says so as
data (per-joint scale and offset, the gripper's closed and open values, the feature
names), so one conversion serves every arm; an arm without one (the Panda) records in
KADP's own units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

DEGREES_PER_RADIAN = 180.0 / math.pi


@dataclass(frozen=True)
class JointConvention:
    """The units and names of a robot's joint interface (its datasets, its driver).

    A joint reads ``value = joint_scale * radians + joint_offset`` in this convention
    (``180 / pi`` and 0 for degrees with the model's zero; a negative scale flips the
    direction). The gripper reads ``gripper_closed`` when closed and ``gripper_open`` when
    fully open, linearly in between.

    Args:
        state_names: names of ``observation.state``'s entries: the arm joints in the
            description's order, then the gripper.
        action_names: names of ``action``'s entries, in the same order.
        joint_scale / joint_offset: one value per arm joint.
        gripper_closed / gripper_open: the gripper's values at the two ends.
        robot_type: LeRobot's name of the robot, written into recorded datasets.
    """

    state_names: tuple[str, ...]
    action_names: tuple[str, ...]
    joint_scale: tuple[float, ...]
    joint_offset: tuple[float, ...]
    gripper_closed: float = 0.0
    gripper_open: float = 100.0
    robot_type: str = ""

    def __post_init__(self) -> None:
        joints = len(self.joint_scale)
        if len(self.joint_offset) != joints:
            raise ValueError(f"joint_scale and joint_offset need one value per joint, got {joints} and {len(self.joint_offset)}")
        for label, names in (("state_names", self.state_names), ("action_names", self.action_names)):
            if len(names) != joints + 1:
                raise ValueError(f"{label} needs {joints + 1} names ({joints} joints + gripper), got {list(names)}")
        if any(scale == 0 for scale in self.joint_scale):
            raise ValueError(f"joint_scale must be non-zero, got {self.joint_scale}")
        if self.gripper_open == self.gripper_closed:
            raise ValueError("gripper_open and gripper_closed must differ")

    @property
    def num_joints(self) -> int:
        return len(self.joint_scale)

    # ------------------------------------------------------------------ helpers
    def _affine(self, like: Tensor) -> tuple[Tensor, Tensor]:
        scale = torch.as_tensor(self.joint_scale, dtype=like.dtype, device=like.device)
        offset = torch.as_tensor(self.joint_offset, dtype=like.dtype, device=like.device)
        return scale, offset

    def _fraction_open(self, gripper: Tensor) -> Tensor:
        return (gripper - self.gripper_closed) / (self.gripper_open - self.gripper_closed)

    def _value_at(self, fraction_open: Tensor) -> Tensor:
        return self.gripper_closed + fraction_open * (self.gripper_open - self.gripper_closed)

    def _split(self, values: Tensor, what: str) -> tuple[Tensor, Tensor]:
        if values.shape[-1] != self.num_joints + 1:
            raise ValueError(
                f"{what} must end in {self.num_joints + 1} values ({list(self.state_names)}), got shape {tuple(values.shape)}"
            )
        values = values if values.is_floating_point() else values.float()
        return values[..., : self.num_joints], values[..., self.num_joints :]

    # ------------------------------------------------------------------ state
    def state_to_internal(self, state: Tensor, gripper_max_opening: float) -> Tensor:
        """(..., J + 1) in this convention -> radians and the opening in [0, gripper_max_opening]."""
        joints, gripper = self._split(state, "observation.state")
        scale, offset = self._affine(joints)
        return torch.cat([(joints - offset) / scale, self._fraction_open(gripper) * gripper_max_opening], dim=-1)

    def state_from_internal(self, state: Tensor, gripper_max_opening: float) -> Tensor:
        """Inverse of :meth:`state_to_internal`."""
        joints, opening = self._split(state, "internal state")
        scale, offset = self._affine(joints)
        return torch.cat([joints * scale + offset, self._value_at(opening / gripper_max_opening)], dim=-1)

    # ------------------------------------------------------------------ action
    def action_to_internal(self, action: Tensor) -> Tensor:
        """(..., J + 1) targets in this convention -> radians and a gripper command in [0, 1].

        The command is how closed the target is (1 closed, 0 fully open), so KADP's binary
        channel closes for targets past half-way to closed.
        """
        joints, gripper = self._split(action, "action")
        scale, offset = self._affine(joints)
        command = (1.0 - self._fraction_open(gripper)).clamp(0.0, 1.0)
        return torch.cat([(joints - offset) / scale, command], dim=-1)

    def action_from_internal(self, action: Tensor) -> Tensor:
        """Radians and gripper command -> targets in this convention (command 1 -> closed, 0 -> open)."""
        joints, command = self._split(action, "internal action")
        scale, offset = self._affine(joints)
        return torch.cat([joints * scale + offset, self._value_at(1.0 - command.clamp(0.0, 1.0))], dim=-1)


def degrees_convention(
    joint_names: tuple[str, ...], gripper_name: str = "gripper", suffix: str = ".pos", robot_type: str = ""
) -> JointConvention:
    """LeRobot's usual convention: ``<joint>.pos`` in degrees about the model's zero, gripper 0-100."""
    names = tuple(f"{name}{suffix}" for name in (*joint_names, gripper_name))
    return JointConvention(
        state_names=names, action_names=names, joint_scale=(DEGREES_PER_RADIAN,) * len(joint_names),
        joint_offset=(0.0,) * len(joint_names), gripper_closed=0.0, gripper_open=100.0, robot_type=robot_type,
    )
