"""SO101PushButtonElbow-v0: the SO-101 presses a spring-loaded button with its forearm, not the gripper.

Why the button sits where it does
---------------------------------
Turning the shoulder pan moves every point of the arm on a horizontal circle about the pan
axis (vertical, 3.9 cm in front of the base's origin). The button is therefore placed beside
the arm's reach with its press axis tangential to that circle: horizontal, at right angles to
the line from the pan axis to the button, pointing clockwise seen from above. A clockwise
swing of the pan (positive ``shoulder_pan``) drives whatever part of the arm is at the
button's distance and height into it; the gripper hangs 10-20 cm further out, so which part
arrives is decided by the shoulder and elbow, not by the gripper's pose. The button is on the
robot's right, and the arm reaches the start of its swing from home without crossing it.

Randomisation (from ``reset(seed=...)``, uniform, deterministic)
------------------------------------------------------------------
The rest centre of the button's face, in cylindrical coordinates about the pan axis (robot
base frame, metres and degrees):

- distance from the pan axis: ``RADIUS_RANGE`` = [0.10, 0.13] m;
- height above the table: ``HEIGHT_RANGE`` = [0.21, 0.24] m (the forearm's height at home is
  0.23 m: the shoulder and elbow move the forearm's near end up or down to it, tilting the
  forearm by up to about 20 degrees);
- azimuth about the pan axis from +x: ``AZIMUTH_RANGE`` = [-60, -35] deg (front right).

The stand's yaw follows from the azimuth (press axis = azimuth - 90 deg).

Geometry (in the stand frame: origin at the button face's rest centre, x the press axis, z up)
-----------------------------------------------------------------------------------------------
- button: a cylinder of radius ``BUTTON_RADIUS`` (1 cm) along x, on a slide joint along +x
  with range [0, ``BUTTON_TRAVEL_MAX``] (0 to 1.2 cm), a spring of stiffness 100 N/m preloaded
  0.5 N against the outer stop, damping 2 N s/m; it stands ``BUTTON_PROTRUSION`` (2 cm) proud
  of the housing, so a fully pressed button still stands 8 mm proud;
- housing: a 3 cm (x) by 5 cm by 5 cm box behind the button;
- post: a vertical cylinder (radius 8 mm) from the housing down to a 7 cm x 7 cm foot on the
  table; its length follows the button's height.

Every stand part collides with the arm's links and the jaw pads.

Success: the button is pressed at least ``PRESS_THRESHOLD`` (6 mm of its 12 mm travel) while
touching one of ``ELBOW_BODIES``, the upper arm and the forearm, the two links that meet at
the elbow. A press by the wrist, the gripper or the jaw does not count, nor does a touch by
the forearm that stays short of the threshold. Only the button is a manipulated body:
touching the housing, post or foot counts as a scene collision. The interface is LeRobot's
SO-101 convention (degrees, gripper 0-100; see :mod:`gym_kadp.so101_base`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from gym_kadp.scene import TASK_GROUP
from gym_kadp.so101_base import PAD_CONTACT_BIT, SO101TaskEnv

RADIUS_RANGE = (0.10, 0.13)
HEIGHT_RANGE = (0.21, 0.24)
AZIMUTH_RANGE = (np.deg2rad(-60.0), np.deg2rad(-35.0))

BUTTON_RADIUS = 0.01
BUTTON_PROTRUSION = 0.02
BUTTON_INSET = 0.008  # length of the button inside the housing at rest (hidden, no contact)
BUTTON_TRAVEL_MAX = 0.012
PRESS_THRESHOLD = 0.006
BUTTON_STIFFNESS = 100.0
BUTTON_PRELOAD = 0.5  # newtons against the outer stop, so the button rests firmly at 0
BUTTON_DAMPING = 2.0
BUTTON_STOP_TIMECONST = 0.005  # stiff end stops

HOUSING_HALF = np.array([0.015, 0.025, 0.025])
HOUSING_CENTER_X = BUTTON_PROTRUSION + HOUSING_HALF[0]
POST_RADIUS = 0.008
FOOT_HALF = np.array([0.035, 0.035, 0.004])
MAX_FACE_HEIGHT = 0.3  # the post is compiled this long; reset only shortens it

PAN_JOINT = "shoulder_pan"
ELBOW_BODIES = ("upper_arm", "lower_arm")
"""The links whose press counts: the two that meet at the elbow joint."""
STAND_CONTACT_BITS = 1 | PAD_CONTACT_BIT  # the arm's collision hulls (bit 1) and the jaw pads


class SO101PushButtonElbowEnv(SO101TaskEnv):
    task_description = "Press the red button with the forearm."
    max_episode_steps = 60
    manipulated_bodies = ("button",)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        model = self.model
        self._stand = model.body("button_stand").id
        self._button_qpos = int(model.jnt_qposadr[model.joint("button_slide").id])
        self._button_geom = model.geom("button").id
        self._post_geom = model.geom("button_post").id
        self._foot_geom = model.geom("button_foot").id
        self._elbow_geom = np.isin(model.geom_bodyid, [model.body(name).id for name in ELBOW_BODIES])
        mujoco.mj_forward(model, self.data)
        pan = model.joint(PAN_JOINT).id
        self.pan_axis_position = self.data.xanchor[pan].copy()
        """A point on the (vertical) pan axis, base frame; the button's cylindrical coordinates are about it."""

    # ------------------------------------------------------------------ scene
    def _build_objects(self, spec: mujoco.MjSpec) -> None:
        stand = spec.worldbody.add_body(name="button_stand", pos=[0.1, -0.1, 0.2])
        grey = [0.55, 0.57, 0.6, 1.0]
        contact = {"group": TASK_GROUP, "contype": STAND_CONTACT_BITS, "conaffinity": STAND_CONTACT_BITS}
        stand.add_geom(
            name="button_housing", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(HOUSING_HALF),
            pos=[HOUSING_CENTER_X, 0.0, 0.0], rgba=grey, **contact,
        )
        post_half = (MAX_FACE_HEIGHT - HOUSING_HALF[2]) / 2
        stand.add_geom(
            name="button_post", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[POST_RADIUS, post_half, 0.0],
            pos=[HOUSING_CENTER_X, 0.0, -HOUSING_HALF[2] - post_half], rgba=grey, **contact,
        )
        stand.add_geom(
            name="button_foot", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(FOOT_HALF),
            pos=[HOUSING_CENTER_X, 0.0, -MAX_FACE_HEIGHT + FOOT_HALF[2]], rgba=grey, **contact,
        )
        button = stand.add_body(name="button")
        button.add_joint(
            name="button_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1.0, 0.0, 0.0],
            range=[0.0, BUTTON_TRAVEL_MAX], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            stiffness=BUTTON_STIFFNESS, springref=-BUTTON_PRELOAD / BUTTON_STIFFNESS,
            damping=BUTTON_DAMPING, armature=0.001, solref_limit=[BUTTON_STOP_TIMECONST, 1.0],
        )
        half_length = (BUTTON_PROTRUSION + BUTTON_INSET) / 2
        button.add_geom(
            name="button", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[BUTTON_RADIUS, half_length, 0.0],
            pos=[half_length, 0.0, 0.0], quat=[np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0],
            rgba=[0.85, 0.12, 0.12, 1.0], mass=0.01, **contact,
        )
        # The button slides into its housing: that overlap is the mechanism, not a contact.
        spec.add_exclude(bodyname1="button_stand", bodyname2="button")

    def _randomize(self, rng: np.random.Generator) -> None:
        radius = rng.uniform(*RADIUS_RANGE)
        height = rng.uniform(*HEIGHT_RANGE)
        azimuth = rng.uniform(*AZIMUTH_RANGE)
        face = np.array([
            self.pan_axis_position[0] + radius * np.cos(azimuth),
            self.pan_axis_position[1] + radius * np.sin(azimuth),
            height,
        ])
        yaw = azimuth - np.pi / 2
        self.model.body_pos[self._stand] = face
        self.model.body_quat[self._stand] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        # Stretch the post from the housing's underside down to the foot on the table.
        post_half = (face[2] - HOUSING_HALF[2] - 2 * FOOT_HALF[2]) / 2
        self.model.geom_size[self._post_geom, 1] = post_half
        self.model.geom_pos[self._post_geom, 2] = -HOUSING_HALF[2] - post_half
        self.model.geom_pos[self._foot_geom, 2] = -face[2] + FOOT_HALF[2]
        self.data.qpos[self._button_qpos] = 0.0

    # ------------------------------------------------------------------ task state
    @property
    def button_travel(self) -> float:
        """How far the button is pushed into its housing (m): 0 at rest, positive pressed."""
        return float(self.data.qpos[self._button_qpos])

    @property
    def button_face_position(self) -> np.ndarray:
        """The rest centre of the button's face (base frame): where a press starts."""
        return self.data.xpos[self._stand].copy()

    @property
    def button_axis(self) -> np.ndarray:
        """Unit vector the button moves along when pressed (base frame)."""
        return self.data.xmat[self._stand].reshape(3, 3)[:, 0].copy()

    @property
    def button_contact_bodies(self) -> tuple[str, ...]:
        """Names of the robot bodies touching the button now, sorted."""
        names = set()
        for contact in self.data.contact[: self.data.ncon]:
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if self._button_geom not in (g1, g2):
                continue
            other = g2 if g1 == self._button_geom else g1
            if self.robot_geom[other]:
                names.add(self.model.body(int(self.model.geom_bodyid[other])).name)
        return tuple(sorted(names))

    def _elbow_touches_button(self) -> bool:
        for contact in self.data.contact[: self.data.ncon]:
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if (g1 == self._button_geom and self._elbow_geom[g2]) or (g2 == self._button_geom and self._elbow_geom[g1]):
                return True
        return False

    def _is_success(self) -> bool:
        return bool(self.button_travel >= PRESS_THRESHOLD and self._elbow_touches_button())
