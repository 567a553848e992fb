"""Expert for OpenDoor-v0: grasp the handle bar from the front, then pull it round its arc.

The grasp is fixed in the door's frame: the gripper points at the bar along the panel's
inward normal, tilted down by ``APPROACH_PITCH``, with the fingers closing horizontally
around the vertical bar. (Perfectly level, a Panda reaching a bar this low and this close
runs joint 6 into its limit and its IK wanders between elbow twists; tilted by 45 degrees
the same grasp is comfortably inside the workspace for every door pose and angle.) Opening the door is then the same grasp pose rotated about the hinge axis,
sampled at hinge angles on a minimum-jerk schedule, so the hand turns with the door and
the grasp never has to slip. Every episode uses the same posture and timings, so
demonstrations differ only where the door does.
"""

from __future__ import annotations

import numpy as np

from gym_kadp.experts.base import GRIPPER_CLOSE_COMMAND, GRIPPER_OPEN_COMMAND, ScriptedExpert, Segment
from gym_kadp.experts.timing import minimum_jerk
from gym_kadp.tasks.open_door import SUCCESS_ANGLE, OpenDoorEnv

APPROACH_PITCH = np.deg2rad(45.0)
# The end_effector site is ~5 cm behind the fingertips: 3 cm short of the bar's axis puts
# the bar between the finger pads with the tips 2 cm past it, well clear of the panel.
GRASP_DEPTH = 0.03
PREGRASP_DISTANCE = 0.10
OPEN_TO = SUCCESS_ANGLE + np.deg2rad(15.0)
"""Planned opening: past the success threshold so that tracking lag cannot leave it short."""
ARC_SECONDS = 3.0
NOMINAL_POSTURE = np.array([0.05, -0.52, 0.08, -2.68, -0.72, 1.26, 0.97])
"""IK solution for the pre-grasp of the mid-range door. Every episode's pre-grasp is
solved from and near it, so that all demonstrations share one arm configuration (the
Panda's redundancy would otherwise pick a different elbow twist per door)."""


def grasp_rotation(yaw: float, pitch: float) -> np.ndarray:
    """Gripper pointing along ``yaw`` tilted down by ``pitch``, fingers closing horizontally."""
    z = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)])
    y = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    return np.column_stack([np.cross(y, z), y, z])


class OpenDoorExpert(ScriptedExpert):
    """Approach, grasp, pull along the arc, hold: about 6 s per episode."""

    def grasp_pose(self, env: OpenDoorEnv, angle: float) -> tuple[np.ndarray, np.ndarray]:
        """Site position and rotation that hold the bar when the door is open by ``angle``."""
        rotation = grasp_rotation(env.pull_yaw_at(angle), APPROACH_PITCH)
        return env.handle_position_at(angle) - GRASP_DEPTH * rotation[:, 2], rotation

    def arc(self, env: OpenDoorEnv, q_grasp: np.ndarray) -> np.ndarray:
        """Joint path following the handle from closed to ``OPEN_TO``, within the speed budget.

        The path is solved at the nominal duration; if some joint would outrun its
        speed budget it is solved once more, stretched by the excess.
        """
        steps = max(1, int(np.ceil(ARC_SECONDS / self.planner.control_period)))
        path = self._arc_path(env, q_grasp, steps)
        speed = np.abs(np.diff(np.vstack([q_grasp, path]), axis=0)) / self.planner.control_period
        overshoot = float(np.max(speed / self.planner.max_speed))
        if overshoot > 1.0:
            path = self._arc_path(env, q_grasp, int(np.ceil(steps * overshoot)))
        return path

    def _arc_path(self, env: OpenDoorEnv, q_grasp: np.ndarray, steps: int) -> np.ndarray:
        angles = minimum_jerk(np.zeros(1), np.array([OPEN_TO]), steps)[:, 0]
        path, q = [], q_grasp
        for angle in angles:
            position, rotation = self.grasp_pose(env, angle)
            q = self.planner.solve_pose(position, rotation, q, posture=q_grasp, iterations=60)
            path.append(q)
        return np.asarray(path)

    def plan(self, env: OpenDoorEnv) -> tuple[np.ndarray, np.ndarray]:
        planner, plan = self.planner, Segment()
        home = env.joint_positions
        grasp, rotation = self.grasp_pose(env, 0.0)
        pregrasp = grasp - PREGRASP_DISTANCE * rotation[:, 2]
        q_pre = planner.solve_pose(pregrasp, rotation, NOMINAL_POSTURE, posture=NOMINAL_POSTURE, iterations=500)
        q = plan.add(planner.joint_move(home, q_pre, minimum_seconds=2.0), GRIPPER_OPEN_COMMAND)
        q = plan.add(planner.linear_move(q, grasp, rotation, seconds=1.2, posture=q_pre), GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 2, GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 5, GRIPPER_CLOSE_COMMAND)
        q = plan.add(self.arc(env, q), GRIPPER_CLOSE_COMMAND)
        plan.hold(q, 5, GRIPPER_CLOSE_COMMAND)
        return plan.arrays()
