"""Expert for SO101PushButtonElbow-v0: bring the forearm to the button, then swing the pan into it.

The press is made by ``FOREARM_CONTACT``, a point on the forearm's leading face (the side
that leads a clockwise swing of the pan) 4 cm from the elbow joint. Its distance from the pan
axis and its height do not change when the pan turns, so the plan is:

- *press posture*: shoulder pan, shoulder lift and elbow flex placing the contact point on
  the button's rest face (a 3x3 Newton solve on the policy's kinematic model); the wrist
  keeps the gripper pointing down, out of the way 10-20 cm beyond the button, and the roll
  stays at home;
- the stroke turns only the pan, which moves the contact point along the button's
  (tangential) press axis: ``APPROACH`` before the face, then ``press_depth`` past it, where
  the forearm holds the press until the plan ends (as the Panda's elbow expert does, the
  demonstration does not back out).

The plan is made in radians and gripper commands, then sent in the env's SO-101 convention
(degrees, gripper 0-100), as the SO-101 pick expert's is.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gym_kadp.experts.base import GRIPPER_OPEN_COMMAND, ScriptedExpert, Segment
from gym_kadp.experts.planner import ArmPlanner
from gym_kadp.experts.so101_pick_cube import SITE
from gym_kadp.experts.timing import minimum_jerk
from gym_kadp.tasks.so101_push_button_elbow import BUTTON_TRAVEL_MAX

FOREARM_BODY = "lower_arm"
FOREARM_CONTACT = np.array([-0.04, 0.0, -0.012])
"""The point of the forearm that meets the button (forearm frame: x from the wrist towards
the elbow, z along the elbow's axis): on the collision hull's -z face, which leads a
clockwise swing, measured once from the mesh."""
SOLVED_JOINTS = 3  # pan, shoulder lift, elbow flex
WRIST_FLEX = 3
GRIPPER_DOWN_PITCH = 1.57
"""Shoulder lift + elbow flex + wrist flex with the gripper pointing straight down (as at home)."""

APPROACH = 0.04  # start of the press stroke, before the button's face (m)
DEFAULT_PRESS_DEPTH = 0.010  # past the face: between the threshold and the end stop
MAX_OVERPRESS = 0.004  # deepest allowed command past the end stop (the housing is 8 mm behind)
REACH_SECONDS = 2.0
PRESS_SECONDS = 1.5
PRESSED_HOLD_STEPS = 10


class SO101PushButtonElbowExpert(ScriptedExpert):
    """Scripted forearm press (see the module docstring).

    Args:
        planner: shared planner (its kinematic model is reused).
        press_depth: how far past the button's rest face the contact point is driven (m).
            Smaller values give touches that must not count (used by the tests).
    """

    def __init__(self, planner: ArmPlanner | None = None, press_depth: float = DEFAULT_PRESS_DEPTH) -> None:
        super().__init__(planner or ArmPlanner("so101", end_effector_site=SITE))
        deepest = BUTTON_TRAVEL_MAX + MAX_OVERPRESS
        if not 0.0 <= press_depth <= deepest:
            raise ValueError(f"press_depth must be in [0, {deepest}] m, got {press_depth}")
        self.press_depth = press_depth
        self._data = mujoco.MjData(self.planner.model)
        self._forearm = self.planner.model.body(FOREARM_BODY).id

    def reset(self, env) -> None:
        super().reset(env)
        self._actions = env.unwrapped.convention_action(self._actions[:, :-1], self._actions[:, -1])

    # ------------------------------------------------------------------ geometry
    def _with_gripper_down(self, q: np.ndarray) -> np.ndarray:
        q = q.copy()
        q[WRIST_FLEX] = GRIPPER_DOWN_PITCH - q[1] - q[2]
        return np.clip(q, self.planner.robot.lower, self.planner.robot.upper)

    def contact_point(self, q: np.ndarray) -> np.ndarray:
        """Where ``FOREARM_CONTACT`` is with the arm at ``q`` (base frame)."""
        model, data = self.planner.model, self._data
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # the Jacobians of solve_contact read it
        return data.xpos[self._forearm] + data.xmat[self._forearm].reshape(3, 3) @ FOREARM_CONTACT

    def solve_contact(self, target: np.ndarray, q_seed: np.ndarray, iterations: int = 50) -> np.ndarray:
        """Joints putting the contact point at ``target`` (pan, lift and elbow solved; gripper down)."""
        model, data = self.planner.model, self._data
        q = self._with_gripper_down(np.asarray(q_seed, float))
        jacobian = np.zeros((3, model.nv))
        for _ in range(iterations):
            error = target - self.contact_point(q)
            if np.linalg.norm(error) < 1e-6:
                break
            mujoco.mj_jac(model, data, jacobian, None, self.contact_point(q), self._forearm)
            step = np.linalg.solve(jacobian[:, :SOLVED_JOINTS] + 1e-6 * np.eye(3), error)
            q[:SOLVED_JOINTS] += np.clip(step, -0.2, 0.2)
            q = self._with_gripper_down(q)
        return q

    # ------------------------------------------------------------------ plan
    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        planner, plan = self.planner, Segment()
        home = env.joint_positions
        face = env.button_face_position
        radius = float(np.linalg.norm((face - env.pan_axis_position)[:2]))
        q_face = self.solve_contact(face, home)
        # Positive pan turns the arm clockwise seen from above, along the press axis.
        q_start, q_press = q_face.copy(), q_face.copy()
        q_start[0] -= APPROACH / radius
        q_press[0] += self.press_depth / radius
        q = plan.add(planner.joint_move(home, q_start, minimum_seconds=REACH_SECONDS), GRIPPER_OPEN_COMMAND)
        steps = max(1, int(np.ceil(PRESS_SECONDS / planner.control_period)))
        q = plan.add(minimum_jerk(q, q_press, steps), GRIPPER_OPEN_COMMAND)
        plan.hold(q, PRESSED_HOLD_STEPS, GRIPPER_OPEN_COMMAND)
        return plan.arrays()
