"""Expert for PushButtonElbow-v0: swing the elbow into the button about the shoulder.

Only joints 1-3 move (joints 4-7 stay at home, as in the paper). Those three axes meet at
the shoulder, so they turn the upper arm like a ball joint and link 3's orientation alone
fixes all three angles. The plan is therefore written as orientations of link 3:

- *press pose*: the elbow's leading point (``ELBOW_CONTACT``, on the outer cap of the
  joint-4 housing) lies on the ray from the shoulder through the button's face, and the
  cap's outward normal is turned as far into the press axis as the arm's geometry allows
  (it stays about 19 degrees off, which is why the contact point is the cap's support
  point in that tilted direction rather than the cap's centre);
- the press itself is a rotation of that pose about the shoulder, about the axis
  perpendicular to both the ray and the press axis, which moves the contact point along
  the press axis: ``APPROACH`` before the face, then ``press_depth`` past it, where the
  elbow holds (``retreat=True`` backs it out again afterwards).

Why the default demonstration does not back out: success is decided at the press, and
the episode ends there. A retreat retraces the approach through the same arm poses in
the opposite direction, so that near the button's face the recorded observations of
"going in" and "coming out" differ only in their direction of motion, and a policy
trained on both learnt to stall short of the face (``docs/results/``,
``push_button_elbow_diagnosis.md``).

Each orientation is solved with mink (FrameTask on link 3, joints 4-7 frozen as an equality
constraint) on the policy's kinematic model, warm-started along the path, and executed
with minimum-jerk timing, so demonstrations are smooth and alike from seed to seed.
"""

from __future__ import annotations

import mink
import numpy as np

from gym_kadp.experts.base import GRIPPER_OPEN_COMMAND, ScriptedExpert, Segment
from gym_kadp.experts.planner import ArmPlanner
from gym_kadp.experts.timing import minimum_jerk
from gym_kadp.tasks.button_elbow import BUTTON_TRAVEL_MAX

ELBOW_BODY = "panda0_link3"
UPPER_ARM_LENGTH = 0.316  # shoulder to link 3's origin, along link 3's z axis
ELBOW_CONTACT = np.array([0.078, 0.108, -0.017])
"""Link-3 point that leads the swing: the support point of the joint-4 housing's outer cap
(Panda collision mesh) in the direction it presses, measured once from the mesh."""
CAP_NORMAL = np.array([0.0, 1.0, 0.0])  # link 3's y axis: the joint-4 axis, out through the cap

APPROACH = 0.05  # start of the press stroke, before the button's face (m)
DEFAULT_PRESS_DEPTH = 0.0125  # past the face: between the threshold and the end stop
MAX_OVERPRESS = 0.005  # deepest allowed command past the end stop (the housing is 10 mm behind)
PRESS_SECONDS = 1.6
HOLD_STEPS = 4
PRESSED_HOLD_STEPS = 12  # without a retreat: how long the demonstration keeps pressing
RETREAT_SECONDS = 1.2
ACTIVE_JOINTS = 3
LEAD_ANGLE = np.deg2rad(25.0)  # IK seed only: joint 1 = button azimuth - 180 deg + this, roughly
SEED_SHOULDER_LEAN = -1.1  # IK seed only: joint 2 leaning the upper arm back


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / np.linalg.norm(vector)


def elbow_frame() -> np.ndarray:
    """Columns (ray, cap normal, their cross product) in link 3's frame.

    ``ray`` points from the shoulder to ``ELBOW_CONTACT``; the cap normal is made
    orthogonal to it, since a point turning about the shoulder can only move at right
    angles to its ray.
    """
    shoulder = np.array([0.0, 0.0, -UPPER_ARM_LENGTH])
    ray = _unit(ELBOW_CONTACT - shoulder)
    normal = _unit(CAP_NORMAL - (CAP_NORMAL @ ray) * ray)
    return np.column_stack([ray, normal, np.cross(ray, normal)])


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation matrix."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * k @ k


class PushButtonElbowExpert(ScriptedExpert):
    """Scripted elbow press.

    Args:
        planner: shared planner (its kinematic model is reused).
        press_depth: how far past the button's rest face the elbow's contact point is
            driven (m). The default presses past ``PRESS_THRESHOLD`` short of the end stop;
            smaller values give touches that must not count (used by the tests).
        retreat: after the press, back the elbow out to the start of the stroke instead
            of holding the press (see the module docstring for why holding is the default).
    """

    def __init__(
        self, planner: ArmPlanner | None = None, press_depth: float = DEFAULT_PRESS_DEPTH, retreat: bool = False
    ) -> None:
        super().__init__(planner)
        deepest = BUTTON_TRAVEL_MAX + MAX_OVERPRESS
        if not 0.0 <= press_depth <= deepest:
            raise ValueError(f"press_depth must be in [0, {deepest}] m, got {press_depth}")
        self.press_depth = press_depth
        self.retreat = retreat
        model = self.planner.model
        self._configuration = mink.Configuration(model)
        self._elbow_task = mink.FrameTask(ELBOW_BODY, "body", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-3)
        self._posture_task = mink.PostureTask(model, cost=1e-4)
        self._freeze = mink.DofFreezingTask(model, dof_indices=list(range(ACTIVE_JOINTS, model.nv)))
        self._limits = [mink.ConfigurationLimit(model)]
        self._elbow_frame = elbow_frame()
        self._contact_distance = float(np.linalg.norm(ELBOW_CONTACT - [0.0, 0.0, -UPPER_ARM_LENGTH]))

    # ------------------------------------------------------------------ geometry
    def elbow_rotation(self, face: np.ndarray, axis: np.ndarray, shoulder: np.ndarray, stroke: float) -> np.ndarray:
        """Link 3's world orientation with its contact point ``stroke`` metres past the face."""
        ray = _unit(face - shoulder)
        press = _unit(axis - (axis @ ray) * ray)
        button_frame = np.column_stack([ray, press, np.cross(ray, press)])
        at_face = button_frame @ self._elbow_frame.T
        turn = _rotation_about(np.cross(ray, press), stroke / self._contact_distance)
        return turn @ at_face

    def solve_elbow(self, rotation: np.ndarray, shoulder: np.ndarray, q_seed: np.ndarray, iterations: int = 200) -> np.ndarray:
        """Joints 1-3 giving link 3 ``rotation`` (joints 4-7 keep ``q_seed``'s values)."""
        configuration = self._configuration
        configuration.update(np.clip(q_seed, self.planner.robot.lower, self.planner.robot.upper))
        position = shoulder + rotation @ np.array([0.0, 0.0, UPPER_ARM_LENGTH])
        self._elbow_task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), position))
        self._posture_task.set_target(np.asarray(q_seed, dtype=float))
        tasks = [self._elbow_task, self._posture_task]
        for _ in range(iterations):
            error = self._elbow_task.compute_error(configuration)
            if np.linalg.norm(error) < 1e-5:
                break
            velocity = mink.solve_ik(
                configuration, tasks, 1.0, "daqp", damping=1e-4, limits=self._limits, constraints=[self._freeze]
            )
            configuration.integrate_inplace(0.5 * velocity, 1.0)
        return np.clip(configuration.q, self.planner.robot.lower, self.planner.robot.upper)

    def stroke_path(self, env, q_from: np.ndarray, stroke_from: float, stroke_to: float, seconds: float) -> np.ndarray:
        """Joint targets moving the contact point from one stroke to another, min-jerk timed."""
        steps = max(1, int(np.ceil(seconds / self.planner.control_period)))
        strokes = minimum_jerk(np.array([stroke_from]), np.array([stroke_to]), steps)[:, 0]
        face, axis, shoulder = env.button_face_position, env.button_axis, env.shoulder_position
        path, q = [], q_from
        for stroke in strokes:
            q = self.solve_elbow(self.elbow_rotation(face, axis, shoulder, stroke), shoulder, q, iterations=50)
            path.append(q)
        return np.asarray(path)

    # ------------------------------------------------------------------ plan
    def initial_guess(self, env) -> np.ndarray:
        """Home, turned so the elbow faces the button: seeds the IK branch with the forearm up.

        Joint 1 points the arm away from the button's azimuth (the elbow is behind the base
        at home), plus ``LEAD_ANGLE`` because the contact cap sits 11 cm to the side of the
        arm's plane; joint 2 leans the upper arm back towards the button's height.
        """
        q = env.joint_positions.copy()
        face = env.button_face_position - env.shoulder_position
        q[0] = np.arctan2(face[1], face[0]) - np.pi + LEAD_ANGLE
        q[1] = SEED_SHOULDER_LEAN
        return q

    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        planner, plan = self.planner, Segment()
        home = env.joint_positions
        face, axis, shoulder = env.button_face_position, env.button_axis, env.shoulder_position
        guess = self.initial_guess(env)
        q_start = self.solve_elbow(self.elbow_rotation(face, axis, shoulder, -APPROACH), shoulder, guess)
        q = plan.add(planner.joint_move(home, q_start, minimum_seconds=2.0), GRIPPER_OPEN_COMMAND)
        q = plan.add(self.stroke_path(env, q, -APPROACH, self.press_depth, PRESS_SECONDS), GRIPPER_OPEN_COMMAND)
        if not self.retreat:
            plan.hold(q, PRESSED_HOLD_STEPS, GRIPPER_OPEN_COMMAND)
            return plan.arrays()
        q = plan.hold(q, HOLD_STEPS, GRIPPER_OPEN_COMMAND)
        q = plan.add(self.stroke_path(env, q, self.press_depth, -APPROACH, RETREAT_SECONDS), GRIPPER_OPEN_COMMAND)
        plan.hold(q, 3, GRIPPER_OPEN_COMMAND)
        return plan.arrays()

