"""Experts for the kitchen tasks: grasp the handle, then carry it along the joint's path.

The kitchen's Panda is built from the same MJCF as our kinematic model, so our
:class:`ArmPlanner` plans for it once every target is expressed in the robot's base
frame (the env gives handle poses and joint axes in that frame). The gripper closes its
fingers around the handle bar and then follows the handle's own path: an arc about the
hinge axis or a straight line along the slide.

Hinged doors are not pulled along the gripper's axis: there only the fingers' friction
would hold the bar, and it slips out. The gripper is instead turned about the vertical
bar towards the hinge (``yaw_offsets``), so that the pull along the door's arc presses
the bar into the outer finger pad. The approach then comes in along that turned axis,
beside the door rather than into it, with the arm held in the grasp's posture.

Every candidate grasp (roll, pitch, yaw offset, arm posture) is planned through the
whole opening path and checked against the kitchen's own collision geometry (the door
set to where the plan has moved it); the one that stays reachable and collision-free
with the least joint travel is executed. An expert may also ask for clearance: a plan
that keeps ``required_clearance`` from every part of the kitchen but the door it opens
then wins over one that only just misses it, so that a policy imitating it has room to
err (the hinged cabinet's left door stands 2.4 cm from the wrist of its tightest plan).

The kitchen's scene is fixed and each seed only perturbs the arm's start, so everything
from the pre-grasp on is planned once per scene from FrankaKitchen's nominal start and
cached; an episode only adds the joint move from its own start to the pre-grasp.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import mink
import mujoco
import numpy as np

from gym_kadp.experts.timing import MINIMUM_JERK_PEAK_SPEED, minimum_jerk_fractions, ramped_fractions

from gym_kadp.experts.base import GRIPPER_CLOSE_COMMAND, GRIPPER_OPEN_COMMAND, ScriptedExpert, Segment
from gym_kadp.experts.planner import DEFAULT_ORIENTATION_COST, ArmPlanner
from gym_kadp.interface import subtree_bodies

# The end_effector site sits about 3 cm short of the finger pads' centre along the
# gripper's axis: holding it this far in front of the bar centres the pads on it.
SITE_BEFORE_BAR = 0.03
PREGRASP_DISTANCE = 0.12
APPROACH_SECONDS = 1.5
OPEN_FINGER = 0.04
"""Finger joint (m) while approaching: fully open."""
CLOSED_FINGER = 0.021
"""Finger joint (m) closed on a handle bar (bars are ~2 cm in radius)."""
ALLOWED_PENETRATION = 3e-3
"""Deepest robot-scene penetration (m) a candidate may have anywhere along its plan."""
CLEARANCE_HORIZON = 0.1
"""Distances (m) beyond this count as this far. MuJoCo 3's ``mj_geomDistance`` returns 0 for
some mesh-box pairs 20 cm or more apart; up to 10 cm it agrees with the meshes' vertices."""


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


class SceneCollisionChecker:
    """Robot-scene penetration of planned configurations, on a scratch copy of the kitchen.

    Contacts between the fingers and the grasped bar are ignored while the gripper is
    closed (it is meant to hold it); every other contact of the robot with the kitchen
    counts, the manipulated door included.
    """

    def __init__(self, env, joint: str, bar_site: str) -> None:
        self.env, self.model = env, env.model
        self.data = mujoco.MjData(self.model)
        self.qpos = env.data.qpos.copy()
        self.joint_address = int(self.model.jnt_qposadr[self.model.joint(joint).id])
        bar_position = env.data.site_xpos[self.model.site(bar_site).id]
        solid = [g for g in range(self.model.ngeom) if self.model.geom_contype[g] | self.model.geom_conaffinity[g]]
        self.bar_geom = min(solid, key=lambda g: np.linalg.norm(env.data.geom_xpos[g] - bar_position))
        door = subtree_bodies(self.model, int(self.model.jnt_bodyid[self.model.joint(joint).id]))
        # The robot's base is welded to the kitchen (and rests on its mount): only moving links count.
        self.robot_geoms = np.array([g for g in solid if env.robot_geom[g] and self.model.body_weldid[self.model.geom_bodyid[g]]])
        self.scene_geoms = np.array([g for g in solid if not env.robot_geom[g] and self.model.geom_bodyid[g] not in door])

    def _pose(self, q: np.ndarray, joint_value: float, finger: float) -> None:
        data = self.data
        data.qpos[:] = self.qpos
        data.qpos[:7] = q
        data.qpos[7:9] = finger
        data.qpos[self.joint_address] = joint_value
        mujoco.mj_kinematics(self.model, data)

    def clearance(self, q: np.ndarray, joint_value: float, finger: float) -> float:
        """Smallest distance (m, at most :data:`CLEARANCE_HORIZON`) from the robot to the
        kitchen with the arm at ``q``, the door at ``joint_value``; the door being opened
        (handle included) does not count, since the gripper holds it."""
        model, data = self.model, self.data
        self._pose(q, joint_value, finger)
        robot, scene = self.robot_geoms, self.scene_geoms
        gap = (np.linalg.norm(data.geom_xpos[robot][:, None] - data.geom_xpos[scene][None], axis=-1)
               - model.geom_rbound[robot][:, None] - model.geom_rbound[scene][None])
        nearest = CLEARANCE_HORIZON
        for i, j in zip(*np.nonzero(gap < nearest)):
            distance = mujoco.mj_geomDistance(model, data, int(robot[i]), int(scene[j]), CLEARANCE_HORIZON, None)
            nearest = min(nearest, distance)
        return float(nearest)

    def penetration(self, q: np.ndarray, joint_value: float, finger: float) -> float:
        """Deepest penetration (m) with the arm at ``q``, the door at ``joint_value``."""
        model, data, env = self.model, self.data, self.env
        self._pose(q, joint_value, finger)
        mujoco.mj_collision(model, data)
        holding = finger < OPEN_FINGER
        worst = 0.0
        for contact in data.contact[: data.ncon]:
            g1, g2 = contact.geom1, contact.geom2
            if env.robot_geom[g1] == env.robot_geom[g2]:
                continue
            robot, other = (g1, g2) if env.robot_geom[g1] else (g2, g1)
            if holding and other == self.bar_geom and not env.arm_geom[robot]:
                continue
            worst = max(worst, -float(contact.dist))
        return worst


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
    ``yaw_offset`` turns the gripper about the vertical bar (counter-clockwise seen from
    above), so that pulling the door presses the bar onto a finger pad instead of relying
    on friction alone.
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
    approach: np.ndarray | None = None
    penetration: float = 0.0
    clearance: float = CLEARANCE_HORIZON
    required_clearance: float = 0.0

    @property
    def travel(self) -> float:
        """Total joint motion along the path (rad): less means no arm swing through null space."""
        return float(np.abs(np.diff(self.path, axis=0)).sum())

    def key(self) -> tuple[bool, bool, bool, float]:
        """Reaching the whole path first, then without collision, then with the clearance
        asked for; then the smaller miss, the shallower penetration, the larger clearance
        or the less joint travel."""
        missed = self.worst_error > REACHED
        colliding = self.penetration > ALLOWED_PENETRATION
        if missed:
            return True, colliding, True, self.worst_error
        if colliding:
            return False, True, True, self.penetration
        cramped = self.clearance < self.required_clearance
        return False, False, cramped, -self.clearance if cramped else self.travel


class KitchenExpert(ScriptedExpert):
    """Grasp ``handle_site`` and move it along ``joint`` until it reaches ``open_to``.

    Subclasses set the handle, the joint, how far to open (past FrankaKitchen's
    completion threshold: the episode ends as soon as FrankaKitchen counts the task
    complete), how long the opening motion takes and the gripper pitches and yaw offsets
    worth trying for this handle (yaw offsets turn the fingertips towards the hinge).
    """

    handle_site: str = ""
    joint: str = ""
    open_to: float = 0.0
    open_seconds: float = 4.0
    pitches: tuple[float, ...] = (0.0,)
    yaw_offsets: tuple[float, ...] = (0.0,)
    orientation_cost: tuple[float, float, float] | None = None
    """Per-axis orientation cost along the opening path (None: the planner's default)."""
    required_clearance: float = 0.0
    """Distance (m) a plan should keep from the kitchen, the opened door aside (0: none asked)."""
    closed_hold_steps: int = 6
    """Control steps the arm waits with the gripper closed on the bar before it pulls."""
    pull_ramp_steps: int | None = None
    """If set, the pull speeds up over this many steps and then keeps its pace (see
    :func:`ramped_fractions`) instead of starting on a minimum-jerk profile's slow tail."""

    _plans: ClassVar[dict[tuple, GraspCandidate]] = {}
    """Opening plans per scene: the kitchen is fixed, only the arm's start varies."""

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

    def hinge_sign(self, env) -> float:
        """+1 if a positive yaw offset turns the fingertips towards the hinge (or for a slide)."""
        return 1.0

    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        planner, plan = self.planner, Segment()
        best = self.opening_plan(env)
        to_pregrasp = planner.joint_move(env.joint_positions, best.approach[0], minimum_seconds=2.0)
        q = plan.add(to_pregrasp, GRIPPER_OPEN_COMMAND)
        q = plan.add(best.approach[1:], GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 3, GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, self.closed_hold_steps, GRIPPER_CLOSE_COMMAND)
        q = plan.add(best.path[1:], GRIPPER_CLOSE_COMMAND)
        plan.hold(q, 10, GRIPPER_CLOSE_COMMAND)
        return plan.arrays()

    def opening_plan(self, env) -> GraspCandidate:
        """The approach and opening path for this scene, planned once and then cached."""
        handle, door_rotation = env.site_pose(self.handle_site)
        key = (
            type(self).__name__, self.open_to, self.open_seconds, self.pitches, self.yaw_offsets,
            self.required_clearance, self.pull_ramp_steps,
            tuple(np.round(handle, 4)), round(self.joint_value(env), 4),
            tuple(np.round(self.planner.robot.lower, 4)), tuple(np.round(self.planner.robot.upper, 4)),
        )
        if key not in self._plans:
            self._plans[key] = self._search(env, handle, door_rotation)
        return self._plans[key]

    def _search(self, env, handle: np.ndarray, door_rotation: np.ndarray) -> GraspCandidate:
        # Postures from FrankaKitchen's nominal start (not this episode's perturbed one), so
        # that the cached plan does not depend on the seed that built it.
        nominal = np.clip(env.kitchen.robot_env.init_qpos[:7], self.planner.robot.lower, self.planner.robot.upper)
        checker = SceneCollisionChecker(env, self.joint, self.handle_site)
        sign = self.hinge_sign(env)
        candidates = []
        for roll in (0.0, np.pi):
            for pitch in self.pitches:
                for yaw in self.yaw_offsets:
                    rotation = approach_rotation(door_rotation, roll, pitch, sign * yaw)
                    for posture in (nominal, facing_posture(handle)):
                        candidates.append(self._checked(env, rotation, posture, SELECTION_WAYPOINTS, checker))
        best = min(candidates, key=GraspCandidate.key)
        return self._checked(env, best.rotation, best.path[0], self._opening_steps(best), checker)

    def _checked(self, env, rotation: np.ndarray, posture: np.ndarray, steps: int, checker) -> GraspCandidate:
        """A candidate with its approach, scored by its deepest penetration into the scene."""
        candidate = self._candidate(env, rotation, posture, steps)
        candidate.approach = self._approach(candidate)
        start = self.joint_value(env)
        fractions = np.concatenate([[0.0], self.opening_fractions(len(candidate.path) - 1)])
        depths = [checker.penetration(q, start, OPEN_FINGER) for q in candidate.approach]
        depths += [
            checker.penetration(q, start + f * (self.open_to - start), CLOSED_FINGER)
            for q, f in zip(candidate.path, fractions)
        ]
        candidate.penetration = float(max(depths))
        candidate.required_clearance = self.required_clearance
        if self.required_clearance > 0:
            gaps = [checker.clearance(q, start, OPEN_FINGER) for q in candidate.approach]
            gaps += [
                checker.clearance(q, start + f * (self.open_to - start), CLOSED_FINGER)
                for q, f in zip(candidate.path, fractions)
            ]
            candidate.clearance = float(min(gaps))
        return candidate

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

    def opening_fractions(self, steps: int) -> np.ndarray:
        """Progress of the opening over its ``steps`` control steps (0 exclusive, 1 inclusive)."""
        if self.pull_ramp_steps is None:
            return minimum_jerk_fractions(steps)
        return ramped_fractions(steps, self.pull_ramp_steps)

    def _opening_steps(self, candidate: GraspCandidate) -> int:
        """Control steps for the opening: ``open_seconds``, stretched to keep joint steps small."""
        period = self.planner.control_period
        peak_step = MINIMUM_JERK_PEAK_SPEED * np.abs(np.diff(candidate.path, axis=0)).sum(axis=0).max()
        seconds = min(MAX_OPEN_SECONDS, max(self.open_seconds, peak_step / MAX_JOINT_STEP * period))
        return int(np.ceil(seconds / period))

    def _candidate(self, env, rotation: np.ndarray, posture: np.ndarray, steps: int) -> GraspCandidate:
        """Joints for the grasp and along ``steps`` waypoints of the opening path."""
        planner = self.planner
        handle, _ = env.site_pose(self.handle_site)
        grasp = handle - SITE_BEFORE_BAR * rotation[:, 2]
        q = planner.solve_pose(grasp, rotation, posture, posture=posture)
        path, errors = [q], [np.linalg.norm(planner.gripper_position(q) - grasp)]
        extra = {} if self.orientation_cost is None else {"orientation_cost": np.asarray(self.orientation_cost)}
        for position, pose_rotation in self.handle_path(env, grasp, rotation, self.opening_fractions(steps)):
            q = planner.solve_pose(position, pose_rotation, q, posture=path[0], iterations=60, **extra)
            path.append(q)
            errors.append(np.linalg.norm(planner.gripper_position(q) - position))
        return GraspCandidate(rotation, grasp, np.asarray(path), float(max(errors)))


def facing_posture(target: np.ndarray) -> np.ndarray:
    """An elbow-up arm turned towards ``target``: a natural seed for reaching forward."""
    return np.array([np.arctan2(target[1], target[0]), 0.0, 0.0, -1.6, 0.0, 0.8, 0.785])


class HingeDoorExpert(KitchenExpert):
    """Carries the handle along the arc about the door's hinge, turning the gripper with it
    (``turn_fraction`` of the door's turn)."""

    turn_fraction: float = 1.0

    def hinge_sign(self, env) -> float:
        handle, door_rotation = env.site_pose(self.handle_site)
        anchor, _ = env.joint_axis(self.joint)
        towards = approach_rotation(door_rotation, yaw_offset=np.pi / 2)[:, 2]
        return 1.0 if float(np.dot(towards, anchor - handle)) > 0 else -1.0

    def handle_path(
        self, env, grasp: np.ndarray, rotation: np.ndarray, fractions: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        anchor, axis = env.joint_axis(self.joint)
        start = self.joint_value(env)
        path = []
        for fraction in fractions:
            angle = fraction * (self.open_to - start)
            turn = rotation_about(axis, angle)
            path.append((anchor + turn @ (grasp - anchor), rotation_about(axis, self.turn_fraction * angle) @ rotation))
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
    open_to = -0.55  # complete once past -0.45 (goal -0.75); the arm cannot follow much further
    pitches = (0.6,)  # the handle is level with the robot's base: reach it from above
    yaw_offsets = (np.radians(60), np.radians(45))


class KitchenHingeCabinetExpert(HingeDoorExpert):
    handle_site = "hinge_site2"
    joint = "right_hinge_cabinet"
    open_to = 1.25  # complete once past 1.15 (goal 1.45)
    pitches = (-0.5, 0.0)  # the handle is 0.8 m above the base: reach it from below
    yaw_offsets = (np.radians(10), np.radians(20), np.radians(30))
    # The turned gripper puts the wrist beside the LEFT door's handle bar: 2.4 cm from it at
    # 20 deg, 4.0 cm at 10 deg (the bar slips out of an unturned grip). A policy's wrist that
    # strays by more hooks that bar and stalls the pull.
    required_clearance = 0.035
    # The fingers close on the bar in 2 steps; the arm then stood still for 10 steps (4 more
    # of waiting, 6 of the minimum-jerk start), and a policy trained on that waited there
    # until the episode ended (5 of 6 probed failures): close, then pull at once.
    closed_hold_steps = 3
    pull_ramp_steps = 4
    # The door turns 66 deg: the gripper keeps its heading (the bar turns between the
    # pads), so the pull swings from 20 deg to ~85 deg off the fingers' axis, ever more
    # into a pad; its pitch is left free (turning about the closing axis keeps the bar
    # between the pads), which keeps the whole arc within the arm's reach.
    turn_fraction = 0.0
    orientation_cost = (DEFAULT_ORIENTATION_COST, 0.0, DEFAULT_ORIENTATION_COST)


class KitchenSlideCabinetExpert(SlideDoorExpert):
    handle_site = "slide_site"
    joint = "slide_cabinet"
    open_to = 0.3  # goal 0.37; complete once past 0.07
    open_seconds = 3.0
