"""Experts for the kitchen tasks: grasp the handle, then carry it along the joint's path.

The kitchen's Panda is built from the same MJCF as our kinematic model, so our
:class:`ArmPlanner` plans for it once every target is expressed in the robot's base
frame (the env gives handle poses and joint axes in that frame). The gripper approaches
the handle bar square to the door with its fingers horizontal, closes on it, and then
follows the handle's own path: an arc about the hinge axis (the gripper turning with the
door, so the grasp does not wrench it) or a straight line along the slide.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mink
import numpy as np

from gym_kadp.experts.base import GRIPPER_CLOSE_COMMAND, GRIPPER_OPEN_COMMAND, ScriptedExpert, Segment
from gym_kadp.experts.planner import ArmPlanner

# The end_effector site sits about 3 cm short of the finger pads' centre along the
# gripper's axis: holding it this far in front of the bar centres the pads on it.
SITE_BEFORE_BAR = 0.03
PREGRASP_DISTANCE = 0.12
APPROACH_SECONDS = 1.5


class KitchenArmPlanner(ArmPlanner):
    """ArmPlanner held inside the kitchen env's joint limits (FrankaKitchen clips joint 6 at 0)."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.robot.lower = np.maximum(self.robot.lower, lower)
        self.robot.upper = np.minimum(self.robot.upper, upper)
        limit = mink.ConfigurationLimit(self.model)
        limit.lower = np.maximum(limit.lower, self.robot.lower)
        limit.upper = np.minimum(limit.upper, self.robot.upper)
        self.limits = [limit]


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def approach_rotation(
    door_rotation: np.ndarray, roll: float = 0.0, pitch: float = 0.0, yaw_offset: float = 0.0
) -> np.ndarray:
    """Gripper pointing into the door (the door body's +y), fingers closing horizontally.

    ``pitch`` tilts the gripper's axis down (rad) about the horizontal finger axis, so the
    wrist rides above a low handle; ``roll`` = pi holds the bar the other way up;
    ``yaw_offset`` turns the gripper about the vertical bar, so that pulling the door
    presses the bar onto a finger pad instead of relying on friction alone.
    """
    into_door = door_rotation[:, 1]
    yaw = float(np.arctan2(into_door[1], into_door[0])) + yaw_offset
    z = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)])
    y = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    x = np.cross(y, z)
    if roll:
        c, s = np.cos(roll), np.sin(roll)
        x, y = c * x + s * y, -s * x + c * y
    return np.column_stack([x, y, z])


REACHED = 5e-3
"""Position error (m) under which an IK solution counts as reaching its target."""


SELECTION_WAYPOINTS = 10
"""Waypoints along the opening path when comparing candidates (the winner is refined)."""
MAX_JOINT_STEP = 0.1
"""Largest joint change (rad) per control step along the opening path; slower is retimed."""
MAX_OPEN_SECONDS = 8.0


@dataclass
class GraspCandidate:
    """One way of holding the handle (gripper rotation, arm posture) and its opening path."""

    rotation: np.ndarray
    grasp: np.ndarray
    path: np.ndarray
    worst_error: float

    @property
    def travel(self) -> float:
        """Total joint motion along the path (rad): less means no arm swing through null space."""
        return float(np.abs(np.diff(self.path, axis=0)).sum())

    def key(self) -> tuple[bool, float]:
        """Reaching the whole path first; then the smaller miss, or the less joint travel."""
        missed = self.worst_error > REACHED
        return missed, self.worst_error if missed else self.travel


class KitchenExpert(ScriptedExpert):
    """Grasp ``handle_site`` and move it along ``joint`` until it reaches ``open_to``.

    Subclasses set the handle, the joint, how far to open (FrankaKitchen's goal plus a
    margin: the episode ends as soon as FrankaKitchen counts the task complete), how
    long the opening motion takes and the gripper pitches worth trying for this handle.
    Every (roll, pitch) candidate is planned through the whole opening path and the one
    that stays reachable, with the most room to the joint limits, is executed.
    """

    handle_site: str = ""
    joint: str = ""
    open_to: float = 0.0
    open_seconds: float = 4.0
    pitches: tuple[float, ...] = (0.0,)
    yaw_offsets: tuple[float, ...] = (0.0,)

    def __init__(self, planner: ArmPlanner | None = None) -> None:
        """``planner`` defaults to one held inside the env's joint limits, built at the first reset."""
        self.planner = planner
        self._actions = np.zeros((0, 8), dtype=np.float32)
        self._step = 0

    def reset(self, env) -> None:
        if self.planner is None:
            base = env.unwrapped
            self.planner = KitchenArmPlanner(base.joint_lower, base.joint_upper)
        super().reset(env)

    def handle_path(
        self, env, grasp: np.ndarray, rotation: np.ndarray, fractions: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Gripper poses carrying the grasped handle ``fractions`` of the way to ``open_to``."""
        raise NotImplementedError

    def joint_value(self, env) -> float:
        return float(env.data.qpos[env.model.jnt_qposadr[env.model.joint(self.joint).id]])

    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        planner, plan = self.planner, Segment()
        home = env.joint_positions
        handle, door_rotation = env.site_pose(self.handle_site)
        candidates = [
            self._candidate(env, approach_rotation(door_rotation, roll, pitch, yaw), posture, SELECTION_WAYPOINTS)
            for roll in (0.0, np.pi) for pitch in self.pitches for yaw in self.yaw_offsets
            for posture in (home, facing_posture(handle))
        ]
        best = min(candidates, key=GraspCandidate.key)
        best = self._candidate(env, best.rotation, best.path[0], self._opening_steps(best))
        approach = self._approach(best)
        q = plan.add(planner.joint_move(home, approach[0], minimum_seconds=2.0), GRIPPER_OPEN_COMMAND)
        q = plan.add(approach[1:], GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 3, GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 6, GRIPPER_CLOSE_COMMAND)
        q = plan.add(best.path[1:], GRIPPER_CLOSE_COMMAND)
        plan.hold(q, 10, GRIPPER_CLOSE_COMMAND)
        return plan.arrays()

    def _approach(self, candidate: GraspCandidate) -> np.ndarray:
        """Joints moving the open gripper straight onto the bar, ending at the path's start.

        Solved backwards from the grasp with the grasp's posture, so that the arm reaches
        the bar in the very configuration the opening path starts from (no swing between).
        """
        planner, direction = self.planner, candidate.rotation[:, 2]
        steps = int(np.ceil(APPROACH_SECONDS / planner.control_period))
        q_grasp = candidate.path[0]
        path, q = [q_grasp], q_grasp
        for fraction in minimum_jerk_fractions(steps):
            position = candidate.grasp - fraction * PREGRASP_DISTANCE * direction
            q = planner.solve_pose(position, candidate.rotation, q, posture=q_grasp, iterations=60)
            path.append(q)
        return np.asarray(path[::-1])

    def _opening_steps(self, candidate: GraspCandidate) -> int:
        """Control steps for the opening: ``open_seconds``, stretched to keep joint steps small."""
        period = self.planner.control_period
        # A min-jerk profile peaks at 1.875x its average speed.
        peak_step = 1.875 * np.abs(np.diff(candidate.path, axis=0)).sum(axis=0).max()
        seconds = min(MAX_OPEN_SECONDS, max(self.open_seconds, peak_step / MAX_JOINT_STEP * period))
        return int(np.ceil(seconds / period))

    def _candidate(self, env, rotation: np.ndarray, posture: np.ndarray, steps: int) -> GraspCandidate:
        """Joints for the grasp and along ``steps`` waypoints of the opening path."""
        planner = self.planner
        handle, _ = env.site_pose(self.handle_site)
        grasp = handle - SITE_BEFORE_BAR * rotation[:, 2]
        q = planner.solve_pose(grasp, rotation, posture, posture=posture)
        path, errors = [q], [np.linalg.norm(planner.gripper_position(q) - grasp)]
        for position, pose_rotation in self.handle_path(env, grasp, rotation, minimum_jerk_fractions(steps)):
            q = planner.solve_pose(position, pose_rotation, q, posture=path[0], iterations=60)
            path.append(q)
            errors.append(np.linalg.norm(planner.gripper_position(q) - position))
        return GraspCandidate(rotation, grasp, np.asarray(path), float(max(errors)))


def minimum_jerk_fractions(steps: int) -> np.ndarray:
    """Minimum-jerk progress from 0 (exclusive) to 1 (inclusive) in ``steps`` steps."""
    t = np.arange(1, steps + 1) / steps
    return 10 * t**3 - 15 * t**4 + 6 * t**5


def facing_posture(target: np.ndarray) -> np.ndarray:
    """An elbow-up arm turned towards ``target``: a natural seed for reaching forward."""
    return np.array([np.arctan2(target[1], target[0]), 0.0, 0.0, -1.6, 0.0, 0.8, 0.785])


class HingeDoorExpert(KitchenExpert):
    """Carries the handle along the arc about the door's hinge, turning the gripper with it."""

    def handle_path(
        self, env, grasp: np.ndarray, rotation: np.ndarray, fractions: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        anchor, axis = env.joint_axis(self.joint)
        start = self.joint_value(env)
        path = []
        for fraction in fractions:
            turn = rotation_about(axis, fraction * (self.open_to - start))
            path.append((anchor + turn @ (grasp - anchor), turn @ rotation))
        return path


class SlideDoorExpert(KitchenExpert):
    """Carries the handle in a straight line along the slide, the gripper's pose fixed."""

    def handle_path(
        self, env, grasp: np.ndarray, rotation: np.ndarray, fractions: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        _, axis = env.joint_axis(self.joint)
        start = self.joint_value(env)
        return [(grasp + fraction * (self.open_to - start) * axis, rotation) for fraction in fractions]


class KitchenMicrowaveExpert(HingeDoorExpert):
    handle_site = "microhandle_site"
    joint = "microwave"
    open_to = -0.75  # FrankaKitchen's goal; complete once past -0.45
    pitches = (1.0, 1.1)  # the handle is level with the robot's base: reach it from above


class KitchenHingeCabinetExpert(HingeDoorExpert):
    handle_site = "hinge_site2"
    joint = "right_hinge_cabinet"
    open_to = 1.4  # goal 1.45; complete once past 1.15


class KitchenSlideCabinetExpert(SlideDoorExpert):
    handle_site = "slide_site"
    joint = "slide_cabinet"
    open_to = 0.3  # goal 0.37; complete once past 0.07
    open_seconds = 3.0
