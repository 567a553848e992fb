"""The action interface: absolute joint targets + a gripper command, made safe.

Every action is checked (shape, finiteness) before anything moves; arm targets are then
rate-limited to the arm's velocity limits relative to the previous command and clamped to
the joint limits, by the same rule the policy and its output safety step apply
(:func:`lerobot_kadp.kinematics.command_limits.safe_joint_chunk`), so that whatever a policy outputs,
what reaches the actuators is finite, inside the limits and reachable in one control period.
"""

from __future__ import annotations

import numpy as np
import torch

from lerobot_kadp.kinematics.command_limits import GRIPPER_CLOSE_THRESHOLD, safe_joint_chunk


class JointTargetController:
    """Turns policy actions into actuator targets.

    Args:
        lower, upper: arm joint limits (rad).
        velocity_limits: maximum joint speeds (rad/s).
        control_period: seconds between actions.
        gripper_open, gripper_closed: finger actuator targets for the two gripper states.
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        velocity_limits: np.ndarray,
        control_period: float,
        gripper_open: float,
        gripper_closed: float,
    ) -> None:
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.max_step = np.asarray(velocity_limits, dtype=np.float64) * control_period
        self._lower_t, self._upper_t, self._max_step_t = (
            torch.from_numpy(self.lower), torch.from_numpy(self.upper), torch.from_numpy(self.max_step)
        )
        self.num_joints = len(self.lower)
        self.gripper_open = gripper_open
        self.gripper_closed = gripper_closed
        self._previous = None

    @property
    def action_size(self) -> int:
        return self.num_joints + 1

    def reset(self, joints: np.ndarray) -> None:
        """Start rate limiting from the robot's current joints."""
        self._previous = np.clip(np.asarray(joints, dtype=np.float64), self.lower, self.upper)

    def validate(self, action: np.ndarray) -> np.ndarray:
        """The action as float64 (action_size,), or ValueError naming what was expected."""
        array = np.asarray(action, dtype=np.float64)
        if array.shape != (self.action_size,):
            raise ValueError(
                f"Action must have shape ({self.action_size},) = {self.num_joints} joint targets + 1 gripper "
                f"command, got {array.shape}"
            )
        if not np.all(np.isfinite(array)):
            raise ValueError(f"Action must be finite, got {array.tolist()}")
        return array

    def __call__(self, action: np.ndarray) -> tuple[np.ndarray, float]:
        """(arm targets, finger target) for a validated action."""
        if self._previous is None:
            raise RuntimeError("JointTargetController.reset() must be called before the first action")
        action = self.validate(action)
        target = safe_joint_chunk(
            torch.from_numpy(action[None, None, : self.num_joints]), self._lower_t, self._upper_t, self._max_step_t,
            reference=torch.from_numpy(self._previous[None]),
        )[0, 0].numpy()
        self._previous = target
        closed = action[self.num_joints] >= GRIPPER_CLOSE_THRESHOLD
        return target.copy(), self.gripper_closed if closed else self.gripper_open
