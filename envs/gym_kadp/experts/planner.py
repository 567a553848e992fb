"""Whole-arm motion planning for the scripted experts, with mink.

Experts think in poses of the gripper (the ``end_effector`` site of the Panda model)
plus a posture (a preferred joint configuration that decides what the elbow and the
rest of the arm do), solve them with mink on the same kinematic model the policy
uses, and execute joint paths with minimum-jerk timing, so that demonstrations are
smooth and consistent from episode to episode.
"""

from __future__ import annotations

import mink
import numpy as np

from gym_kadp.experts.timing import MINIMUM_JERK_PEAK_SPEED, minimum_jerk, smooth_trapezoid

from lerobot_kadp.kinematics import load_robot

END_EFFECTOR_SITE = "end_effector"
DEFAULT_ORIENTATION_COST = 0.3


def top_down_rotation(yaw: float) -> np.ndarray:
    """Gripper pointing down, fingers closing along the horizontal direction yaw + 90 deg."""
    x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.column_stack([x, np.cross(z, x), z])


def forward_rotation(yaw: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """Gripper pointing horizontally along ``yaw``; fingers horizontal when roll = 0."""
    z = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    x = np.array([0.0, 0.0, -1.0])
    y = np.cross(z, x)
    if roll:
        c, s = np.cos(roll), np.sin(roll)
        x, y = c * x + s * y, -s * x + c * y
    return np.column_stack([x, y, z])


def retime_without_stops(q_from: np.ndarray, paths: list[np.ndarray], ramp_steps: int = 6) -> np.ndarray:
    """The joint paths one after another, re-timed as ONE motion along their joint-space length.

    Each planned move starts and ends at rest. Where two of them meet the arm is still for
    a few control steps, and a policy that sees the arm standing there cannot tell arriving
    from leaving: it can stay put for good. Re-timing the joined path keeps its geometry
    (it passes the same waypoints, interpolated along the polyline) and its duration, but
    the arm is at rest only at the two ends, and it speeds up and slows down within
    ``ramp_steps`` of them (:func:`smooth_trapezoid`). Its cruising speed is the
    length-weighted average of the separate moves' speeds, about 1.1x at most, so it is
    slower than the fastest move's min-jerk peak (1.875x its average).
    """
    waypoints = np.concatenate([np.asarray(q_from, dtype=float)[None], *[np.atleast_2d(p) for p in paths]])
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])
    arc = lengths[-1] * smooth_trapezoid(len(waypoints) - 1, ramp_steps)
    return np.column_stack([np.interp(arc, lengths, waypoints[:, j]) for j in range(waypoints.shape[1])])


class ArmPlanner:
    """Pose IK (mink FrameTask + PostureTask under joint limits) and joint paths."""

    def __init__(
        self,
        robot: str = "panda",
        control_period: float = 0.1,
        speed_fraction: float = 0.35,
        end_effector_site: str = END_EFFECTOR_SITE,
    ) -> None:
        self.robot = load_robot(robot)
        model = self.robot.kinematic_model.model
        self.model = model
        self.end_effector_site = end_effector_site
        self.configuration = mink.Configuration(model)
        self.ee_task = mink.FrameTask(
            end_effector_site, "site", position_cost=1.0, orientation_cost=DEFAULT_ORIENTATION_COST, lm_damping=1e-3
        )
        self.posture_task = mink.PostureTask(model, cost=1e-3)
        self.limits = [mink.ConfigurationLimit(model)]
        self.control_period = control_period
        self.max_speed = self.robot.velocity_limits * speed_fraction

    def solve_pose(
        self,
        position: np.ndarray,
        rotation: np.ndarray,
        q_seed: np.ndarray,
        posture: np.ndarray | None = None,
        iterations: int = 300,
        tolerance: float = 5e-4,
        orientation_cost: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joints placing the gripper at (position, rotation), near ``posture``.

        ``orientation_cost`` (3,) weighs rotation errors about the gripper's own axes for
        this solve; a zero leaves that rotation free (e.g. about a handle bar held between
        the fingers). None keeps the default weight on all three.
        """
        cost = np.full(3, DEFAULT_ORIENTATION_COST) if orientation_cost is None else np.asarray(orientation_cost, float)
        held = cost > 0
        configuration = self.configuration
        configuration.update(np.clip(q_seed, self.robot.lower, self.robot.upper))
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), np.asarray(position))
        self.ee_task.set_orientation_cost(cost)
        self.ee_task.set_target(target)
        self.posture_task.set_target(np.asarray(q_seed if posture is None else posture, dtype=float))
        tasks = [self.ee_task, self.posture_task]
        for _ in range(iterations):
            error = self.ee_task.compute_error(configuration)
            if np.linalg.norm(error[:3]) < tolerance and np.linalg.norm(error[3:][held]) < 10 * tolerance:
                break
            velocity = mink.solve_ik(configuration, tasks, 1.0, "daqp", damping=1e-4, limits=self.limits)
            configuration.integrate_inplace(0.5 * velocity, 1.0)
        return np.clip(configuration.q, self.robot.lower, self.robot.upper)

    def gripper_position(self, q: np.ndarray) -> np.ndarray:
        self.configuration.update(q)
        return self.configuration.get_transform_frame_to_world(self.end_effector_site, "site").translation()

    def steps_for(self, q_from: np.ndarray, q_to: np.ndarray, minimum_seconds: float = 0.5) -> int:
        """Control steps for a min-jerk move that keeps every joint under its speed budget."""
        seconds = max(minimum_seconds, float(np.max(MINIMUM_JERK_PEAK_SPEED * np.abs(q_to - q_from) / self.max_speed)))
        return max(1, int(np.ceil(seconds / self.control_period)))

    def joint_move(self, q_from: np.ndarray, q_to: np.ndarray, minimum_seconds: float = 0.5) -> np.ndarray:
        return minimum_jerk(q_from, q_to, self.steps_for(q_from, q_to, minimum_seconds))

    def linear_move(
        self,
        q_from: np.ndarray,
        position_to: np.ndarray,
        rotation: np.ndarray,
        seconds: float,
        posture: np.ndarray | None = None,
    ) -> np.ndarray:
        """Straight-line gripper motion, solved waypoint by waypoint (warm-started)."""
        steps = max(1, int(np.ceil(seconds / self.control_period)))
        start = self.gripper_position(q_from)
        t = np.arange(1, steps + 1) / steps
        s = 10 * t**3 - 15 * t**4 + 6 * t**5
        path, q = [], q_from
        for fraction in s:
            q = self.solve_pose(start + fraction * (position_to - start), rotation, q, posture, iterations=60)
            path.append(q)
        return np.asarray(path)
