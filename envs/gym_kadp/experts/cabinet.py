"""Expert for PutCubeInCabinet-v0: grasp from above, then slide in level and low.

The plan has two arm configurations on purpose. The grasp uses the usual wrist (joint 5
near zero) because only it can point the gripper down over the cube. A Panda cannot
point its gripper forward a few centimetres above the table with that wrist (joint 6
runs out of range), so after lifting, the expert swings to the "flipped" wrist (joint 5
near its upper limit) above the cube area, in front of the cabinet, where the swing
cannot hit anything (the held cube stays over 10 cm above the table), and only then
comes down in front of the opening. From there every motion is a straight line with
the gripper level: in, release, out. The posture that seeds those solves raises the
elbow and slopes the forearm down to a wrist that stays in front of the opening, so
that only the hand goes under the cabinet's top.

A forearm that is itself level is out of reach here: with the shoulder 0.33 m above
the table and joint 2 limited to 1.76 rad, the elbow cannot come down to the wrist's
height, so the expert keeps the forearm's slope outside the cabinet instead.
"""

from __future__ import annotations

import numpy as np

from gym_kadp.experts.base import GRIPPER_CLOSE_COMMAND, GRIPPER_OPEN_COMMAND, ScriptedExpert, Segment
from gym_kadp.experts.pick_cube import SITE_ABOVE_GRASP
from gym_kadp.experts.planner import forward_rotation, retime_without_stops, top_down_rotation
from gym_kadp.tasks.pick_cube import CUBE_HALF_SIZE

PREGRASP_HEIGHT = 0.15
LIFT_TO = 0.25
"""Lift height of the cube before the wrist swing."""
SWING_TO = np.array([0.45, 0.15])
"""(x, z) of the level gripper after the swing: at the top's height, in front of the opening."""
INSERT_POSTURE = np.array([0.0, 0.76, 0.0, -2.14, 2.85, 0.25, 0.0])
"""Flipped wrist, elbow up and back: a level gripper just above the table, wrist outside."""
APPROACH_X = 0.43
"""Where the level gripper's site waits before going in: fingertips well clear of the opening."""
RELEASE_DROP = 0.022
"""How far above the cabinet floor the cube is let go: the palm then clears the floor."""
BACK_MARGIN = 0.025
"""Gap left between the cube and the cabinet's back wall."""
FINGER_CLOSING_STEPS = 4
"""Steps the arm waits with the gripper commanded closed: the measured opening settles on the
cube after 3, so the arm is never still with an unchanging observation before the lift."""


def grasp_yaw(cube_yaw: float) -> float:
    """The cube's yaw folded into [-pi/4, pi/4): it has four equivalent grasp yaws."""
    quarter = np.pi / 2
    return float((cube_yaw + quarter / 2) % quarter - quarter / 2)


class PutCubeInCabinetExpert(ScriptedExpert):
    """Top-down grasp, lift, swing to a level gripper, straight in, release, straight out."""

    revision = 2  # 2: no rest before the grasp or at the lift's end

    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        planner, plan = self.planner, Segment()
        cabinet, cube = env.cabinet, env.cube_position
        down = top_down_rotation(grasp_yaw(env.cube_yaw))
        level = forward_rotation(0.0)
        home = env.joint_positions

        # Grasp from above, with the ordinary wrist: over the cube and straight down, in one
        # motion; the fingers close as soon as the arm is still, and the lift starts as soon
        # as they have closed. Wherever the arm stands still while nothing else in the
        # observation changes, a policy cannot tell when to go on, and it stalled there.
        q_above = planner.solve_pose(cube + [0.0, 0.0, PREGRASP_HEIGHT], down, home, posture=home)
        approach = planner.joint_move(home, q_above, minimum_seconds=1.5)
        grasp = np.array([cube[0], cube[1], CUBE_HALF_SIZE + SITE_ABOVE_GRASP])
        descent_to_cube = planner.linear_move(q_above, grasp, down, seconds=1.2, posture=q_above)
        q = plan.add(retime_without_stops(home, [approach, descent_to_cube]), GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, 1, GRIPPER_OPEN_COMMAND)
        q = plan.hold(q, FINGER_CLOSING_STEPS, GRIPPER_CLOSE_COMMAND)
        lift = planner.linear_move(q, np.array([cube[0], cube[1], LIFT_TO]), down, seconds=1.2, posture=q_above)

        # Swing to the flipped wrist, high up, then come down in front of the opening.
        # The held cube's centre is SITE_ABOVE_GRASP ahead of the site once level.
        carry_z = cabinet.floor_z + CUBE_HALF_SIZE + RELEASE_DROP
        high = np.array([SWING_TO[0], cabinet.center_y, SWING_TO[1]])
        q_high = planner.solve_pose(high, level, INSERT_POSTURE, posture=INSERT_POSTURE)
        swing = planner.joint_move(lift[-1], q_high, minimum_seconds=3.0)
        front = np.array([APPROACH_X, cabinet.center_y, carry_z])
        descent = planner.linear_move(q_high, front, level, seconds=1.5, posture=INSERT_POSTURE)
        q_front = descent[-1]

        # In, level and straight; let go; straight out again.
        place_x = cabinet.back_x - CUBE_HALF_SIZE - BACK_MARGIN - SITE_ABOVE_GRASP
        inside = np.array([place_x, cabinet.center_y, carry_z])
        insertion = planner.linear_move(q_front, inside, level, seconds=2.0, posture=INSERT_POSTURE)
        # Lift, swing, descent and insertion as ONE motion: a policy that saw the arm stand
        # still between two of them (the arm at rest looks the same arriving and leaving)
        # stalled there, the cube in the air.
        q = plan.add(retime_without_stops(q, [lift, swing, descent, insertion]), GRIPPER_CLOSE_COMMAND)
        q = plan.hold(q, 2, GRIPPER_CLOSE_COMMAND)
        q = plan.hold(q, 6, GRIPPER_OPEN_COMMAND)
        q = plan.add(planner.linear_move(q, front, level, seconds=1.5, posture=q_front), GRIPPER_OPEN_COMMAND)
        plan.hold(q, 5, GRIPPER_OPEN_COMMAND)
        return plan.arrays()
