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
from gym_kadp.tasks.button_stand import ButtonPressTask, ButtonStand, ButtonStandDesign, build_button_stand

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

STAND = ButtonStandDesign(
    radius=BUTTON_RADIUS, protrusion=BUTTON_PROTRUSION, inset=BUTTON_INSET, travel_max=BUTTON_TRAVEL_MAX,
    stiffness=BUTTON_STIFFNESS, preload=BUTTON_PRELOAD, damping=BUTTON_DAMPING, stop_timeconst=BUTTON_STOP_TIMECONST,
    housing_half=(0.02, 0.03, 0.03), post_radius=0.012, foot_half=(0.05, 0.05, 0.005), max_face_height=0.6,
    button_mass=0.03,
)

SHOULDER_BODY = "panda0_link2"  # its origin is the joint 1-3 intersection


class PushButtonElbowEnv(ButtonPressTask, PandaTaskEnv):
    task_description = "Press the red button with the elbow."
    max_episode_steps = 120
    manipulated_bodies = ("button",)
    press_threshold = PRESS_THRESHOLD

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        model = self.model
        self.button_stand = ButtonStand(model, self.data, STAND)
        mujoco.mj_forward(model, self.data)
        self.shoulder_position = self.data.xpos[model.body(SHOULDER_BODY).id].copy()

    # ------------------------------------------------------------------ scene
    def _build_task(self, spec: mujoco.MjSpec) -> None:
        build_button_stand(spec, STAND, [0.0, 0.3, 0.5], group=TASK_GROUP)

    def _randomize(self, rng: np.random.Generator) -> None:
        distance = rng.uniform(*DISTANCE_RANGE)
        elevation = rng.uniform(*ELEVATION_RANGE)
        azimuth = rng.uniform(*AZIMUTH_RANGE)
        direction = np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        face = self.shoulder_position + distance * direction
        self.button_stand.place(face, yaw=azimuth - np.pi / 2)

    # ------------------------------------------------------------------ task state
    def _pressing_geoms(self) -> np.ndarray:
        return self.arm_geom
