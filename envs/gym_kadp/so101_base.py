"""The shared base of gym_kadp's SO-101 tasks: the Panda base with the SO-101's data.

Everything an episode does (10 Hz control, the safe joint-target controller, ray-cast
point clouds, contact accounting) is :class:`~gym_kadp.base.PandaTaskEnv`'s, which takes
its robot-specific parts from class attributes; this class sets them for the SO-101 and
adds what differs:

- The interface speaks LeRobot's SO-101 convention, as the real follower arm does:
  ``agent_pos`` and actions are ``shoulder_pan.pos`` ... in degrees and ``gripper.pos``
  from 0 (closed) to 100 (open), converted by the description's
  :class:`~lerobot_kadp.kinematics.convention.JointConvention`. Datasets recorded here and
  on a real SO-101 read the same, and a policy trained on one runs on the other.
  The simulated jaw is driven open or closed (past half-way to closed closes it), as
  KADP's binary gripper channel commands it.
- Cameras sized to the SO-101's 30 cm reach.
- The model's visual meshes share geom group 2 with gym_kadp's task objects; they are
  moved to the robot's visual group so that point clouds hold no robot unless asked.
- The jaw's servo pushes with the torque LeRobot's follower leaves it while it holds an
  object (:data:`GRIPPER_HOLDING_TORQUE`), not the servo's full torque.
- Grasping goes through the jaw pads: the model's collision meshes are convex hulls of
  whole links (the fixed jaw's hull covers the wrist), so task objects collide only with
  the two pad boxes (collision bit 2, as the model ships them) and the table.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import torch

from gym_kadp.base import PandaTaskEnv
from gym_kadp.interface import action_space
from gym_kadp.scene import ROBOT_VISUAL_GROUP, TASK_GROUP, CameraSpec
from lerobot_kadp.kinematics.so101 import SO101, SO101_JAW_BODY

SO101_CAMERAS: tuple[CameraSpec, ...] = (
    CameraSpec("front", (0.65, 0.0, 0.35), (0.2, 0.0, 0.02)),
    CameraSpec("left", (0.25, 0.5, 0.35), (0.2, 0.0, 0.02)),
    CameraSpec("right", (0.25, -0.5, 0.35), (0.2, 0.0, 0.02)),
    CameraSpec("top", (0.2, 0.0, 0.7), (0.2, 0.0, 0.0), 50.0),
    CameraSpec("back", (-0.25, 0.0, 0.5), (0.2, 0.0, 0.02)),
    CameraSpec("overview", (0.55, 0.45, 0.4), (0.12, 0.0, 0.12), 55.0),
    CameraSpec("workspace", (0.50, -0.12, 0.36), (0.13, 0.03, 0.06), 48.0),
)
"""The Panda's five workspace views and overview, at the SO-101's scale, and ``workspace``: a
fixed RGB camera framing the arm and the table it reaches from the front right, as a desk webcam
would be set up, which shows the cube larger than ``front`` and the button's stand unhidden by
the arm (``docs/tasks.md``). The SO-101 tasks' camera recipes record it; ``front`` keeps its
place among the depth cameras."""

PAD_CONTACT_BIT = 2
"""Collision bit of the jaw pads in the shipped model (and of objects meant to be grasped)."""

SERVO_MAX_TORQUE = 3.35
"""N m: the STS3215's torque, the force range of every actuator in the shipped model."""

GRIPPER_HOLDING_TORQUE = 0.84
"""N m: the jaw actuator's default force range, 25% of the servo's. LeRobot's ``so_follower``
limits the gripper's STS3215 to 50% of its torque, and to 25% once overloaded, as it is while
it squeezes an object. Why the SO-101 tasks need it: ``docs/results/so101.md``."""

_JAW_RANGE = (-0.17453297762778586, 1.7453291995659765)
"""The jaw joint's range in the shipped model (rad): closed to fully open."""


class SO101TaskEnv(PandaTaskEnv):
    """A gym_kadp task on the SO-101 (see the module docstring). Subclasses add objects in
    :meth:`_build_objects` and implement ``_randomize`` and ``_is_success`` as Panda tasks do."""

    robot_name = SO101.name
    hand_bodies = ("gripper", SO101_JAW_BODY)
    gripper_open_target = _JAW_RANGE[1]
    gripper_closed_target = _JAW_RANGE[0]

    def __init__(self, jaw_torque: float = GRIPPER_HOLDING_TORQUE, **kwargs: Any) -> None:
        """``jaw_torque``: the jaw actuator's force range, N m (the servo's full 3.35 to see what it did before)."""
        if not 0 < jaw_torque <= SERVO_MAX_TORQUE:
            raise ValueError(f"jaw_torque must be in (0, {SERVO_MAX_TORQUE}] N m (the STS3215's), got {jaw_torque}")
        self.jaw_torque = float(jaw_torque)
        kwargs.setdefault("cameras", SO101_CAMERAS)
        super().__init__(**kwargs)
        self.convention = self.robot_description.convention
        scale, offset = np.asarray(self.convention.joint_scale), np.asarray(self.convention.joint_offset)
        low, high = scale * self.joint_lower + offset, scale * self.joint_upper + offset
        gripper = sorted((self.convention.gripper_closed, self.convention.gripper_open))
        self.action_space = action_space(np.minimum(low, high), np.maximum(low, high), *gripper)

    # ------------------------------------------------------------------ scene
    def _build_task(self, spec: mujoco.MjSpec) -> None:
        for geom in spec.geoms:
            if geom.group == TASK_GROUP:  # the shipped model's visual meshes
                geom.group = ROBOT_VISUAL_GROUP
        spec.actuator("gripper").forcerange = [-self.jaw_torque, self.jaw_torque]
        table = spec.geom("table")
        table.contype = table.conaffinity = 1 | PAD_CONTACT_BIT
        self._build_objects(spec)

    def _build_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the task's objects (geoms in TASK_GROUP, collision bit PAD_CONTACT_BIT to be graspable)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ interface
    @property
    def gripper_opening(self) -> float:
        """How far the jaw is open, 0 (closed) to ``gripper_max_opening`` (fully open)."""
        low, high = _JAW_RANGE
        fraction = (float(np.sum(self.data.qpos[self.finger_qpos])) - low) / (high - low)
        return float(np.clip(fraction, 0.0, 1.0)) * self.robot_description.gripper_max_opening

    def internal_action(self, action: np.ndarray) -> np.ndarray:
        """An action in the SO-101 convention -> radians and gripper command, validated first."""
        array = np.asarray(action, dtype=np.float64)
        if array.shape != (self.controller.action_size,) or not np.all(np.isfinite(array)):
            names = list(self.convention.action_names)
            raise ValueError(f"Action must be {len(names)} finite values {names}, got {array.tolist()}")
        return self.convention.action_to_internal(torch.from_numpy(array)).numpy()

    def convention_action(self, joints: np.ndarray, gripper_command: np.ndarray) -> np.ndarray:
        """Radians (..., J) and gripper commands (...) -> actions in the SO-101 convention (what experts send)."""
        internal = np.concatenate([np.asarray(joints, float), np.asarray(gripper_command, float)[..., None]], axis=-1)
        return self.convention.action_from_internal(torch.from_numpy(internal)).numpy().astype(np.float32)

    def step(self, action: np.ndarray):
        return super().step(self.internal_action(action))

    def _observation(self) -> dict[str, Any]:
        observation = super()._observation()
        internal = torch.from_numpy(observation["agent_pos"].astype(np.float64))
        max_opening = self.robot_description.gripper_max_opening
        observation["agent_pos"] = self.convention.state_from_internal(internal, max_opening).numpy().astype(np.float32)
        return observation

