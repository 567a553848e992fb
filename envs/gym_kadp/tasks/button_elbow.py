"""PushButtonElbow-v0: press a spring-loaded button with the elbow, not the gripper.

Why the button sits where it does
---------------------------------
The Panda's joints 1-3 have axes that meet in one point, the shoulder (on the base's
vertical axis, 0.333 m above the table). With joints 4-7 held, as in the paper's version of
this task where only the first three joints move, the arm is a rigid body turning about
that point, so every point of the elbow stays on a sphere around the shoulder and can
only move tangentially to it. The button is therefore placed on (about) that sphere for
the outer face of the elbow's joint-4 housing (about 0.33 m), with its press axis
tangential: horizontal, at right angles to the line from the base's axis to the button,
pointing clockwise seen from above. The elbow reaches it "from the side" by swinging
the arm clockwise about the shoulder, leading with the housing's outer cap (link 3).

Randomisation (from ``reset(seed=...)``, uniform, deterministic)
------------------------------------------------------------------
The rest position of the button's face centre, in spherical coordinates about the
shoulder (robot base frame, metres and degrees):

- distance from the shoulder: ``DISTANCE_RANGE`` = [0.32, 0.34] m;
- elevation above the shoulder's horizontal plane: ``ELEVATION_RANGE`` = [15, 40] deg
  (face centre 0.42 m to 0.54 m above the table);
- azimuth about the base's vertical axis from +x: ``AZIMUTH_RANGE`` = [55, 90] deg
  (the robot's left, level with or slightly in front of the base).

The stand's yaw follows from the azimuth (press axis = azimuth - 90 deg).

Geometry (in the stand frame: origin at the button face's rest centre, x the press axis, z up)
-----------------------------------------------------------------------------------------------
- button: a cylinder of radius ``BUTTON_RADIUS`` (1.8 cm) along x, on a slide joint along
  +x with range [0, ``BUTTON_TRAVEL_MAX``] (0 to 1.5 cm), a spring of stiffness 300 N/m
  preloaded 2 N against the outer stop, damping 5 N s/m; it stands ``BUTTON_PROTRUSION``
  (2.5 cm) proud of the housing, so a fully pressed button still stands 1 cm proud and
  whatever presses it need not touch the housing;
- housing: a 4 cm (x) by 6 cm by 6 cm box behind the button;
- post: a vertical cylinder (radius 1.2 cm) from the housing down to a 10 cm x 10 cm foot
  on the table; its length follows the button's height.

Success: the button is pressed at least ``PRESS_THRESHOLD`` (8 mm of its 15 mm travel)
while touching a robot body other than the hand and fingers (``HAND_BODIES``). A press
by the hand does not count, nor does a touch by the elbow that stays short of the
threshold. Only the button is a manipulated body: touching the housing, post or foot
counts as a scene collision.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gym_kadp.base import PandaTaskEnv
from gym_kadp.scene import TASK_GROUP

DISTANCE_RANGE = (0.32, 0.34)
ELEVATION_RANGE = (np.deg2rad(15.0), np.deg2rad(40.0))
AZIMUTH_RANGE = (np.deg2rad(55.0), np.deg2rad(90.0))

BUTTON_RADIUS = 0.018
BUTTON_PROTRUSION = 0.025
BUTTON_INSET = 0.01  # length of the button inside the housing at rest (hidden, no contact)
BUTTON_TRAVEL_MAX = 0.015
PRESS_THRESHOLD = 0.008
BUTTON_STIFFNESS = 300.0
BUTTON_PRELOAD = 2.0  # newtons against the outer stop, so the button rests firmly at 0
BUTTON_DAMPING = 5.0
BUTTON_STOP_TIMECONST = 0.005  # stiff end stops: the preload sinks the button < 0.2 mm past 0

HOUSING_HALF = np.array([0.02, 0.03, 0.03])
HOUSING_CENTER_X = BUTTON_PROTRUSION + HOUSING_HALF[0]
POST_RADIUS = 0.012
FOOT_HALF = np.array([0.05, 0.05, 0.005])
MAX_FACE_HEIGHT = 0.6  # the post is compiled this long; reset only shortens it

SHOULDER_BODY = "panda0_link2"  # its origin is the joint 1-3 intersection


class PushButtonElbowEnv(PandaTaskEnv):
    task_description = "Press the red button with the elbow."
    max_episode_steps = 120
    manipulated_bodies = ("button",)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        model = self.model
        self._stand = model.body("button_stand").id
        self._button_qpos = int(model.jnt_qposadr[model.joint("button_slide").id])
        self._button_geom = model.geom("button").id
        self._post_geom = model.geom("button_post").id
        self._foot_geom = model.geom("button_foot").id
        mujoco.mj_forward(model, self.data)
        self.shoulder_position = self.data.xpos[model.body(SHOULDER_BODY).id].copy()

    # ------------------------------------------------------------------ scene
    def _build_task(self, spec: mujoco.MjSpec) -> None:
        stand = spec.worldbody.add_body(name="button_stand", pos=[0.0, 0.3, 0.5])
        grey = [0.55, 0.57, 0.6, 1.0]
        stand.add_geom(
            name="button_housing", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(HOUSING_HALF),
            pos=[HOUSING_CENTER_X, 0.0, 0.0], rgba=grey, group=TASK_GROUP,
        )
        post_half = (MAX_FACE_HEIGHT - HOUSING_HALF[2]) / 2
        stand.add_geom(
            name="button_post", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[POST_RADIUS, post_half, 0.0],
            pos=[HOUSING_CENTER_X, 0.0, -HOUSING_HALF[2] - post_half], rgba=grey, group=TASK_GROUP,
        )
        stand.add_geom(
            name="button_foot", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(FOOT_HALF),
            pos=[HOUSING_CENTER_X, 0.0, -MAX_FACE_HEIGHT + FOOT_HALF[2]], rgba=grey, group=TASK_GROUP,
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
            rgba=[0.85, 0.12, 0.12, 1.0], group=TASK_GROUP, mass=0.03,
        )
        # The button slides into its housing: that overlap is the mechanism, not a contact.
        spec.add_exclude(bodyname1="button_stand", bodyname2="button")

    def _randomize(self, rng: np.random.Generator) -> None:
        distance = rng.uniform(*DISTANCE_RANGE)
        elevation = rng.uniform(*ELEVATION_RANGE)
        azimuth = rng.uniform(*AZIMUTH_RANGE)
        direction = np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        face = self.shoulder_position + distance * direction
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
        """The rest centre of the button's face (world frame): where a press starts."""
        return self.data.xpos[self._stand].copy()

    @property
    def button_axis(self) -> np.ndarray:
        """Unit vector the button moves along when pressed (world frame)."""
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

    def _arm_touches_button(self) -> bool:
        for contact in self.data.contact[: self.data.ncon]:
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if g1 == self._button_geom and self.arm_geom[g2]:
                return True
            if g2 == self._button_geom and self.arm_geom[g1]:
                return True
        return False

    def _is_success(self) -> bool:
        return bool(self.button_travel >= PRESS_THRESHOLD and self._arm_touches_button())
