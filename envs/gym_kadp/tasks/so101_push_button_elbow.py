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
from gym_kadp.tasks.button_stand import ButtonPressTask, ButtonStand, ButtonStandDesign, build_button_stand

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

STAND = ButtonStandDesign(
    radius=BUTTON_RADIUS, protrusion=BUTTON_PROTRUSION, inset=BUTTON_INSET, travel_max=BUTTON_TRAVEL_MAX,
    stiffness=BUTTON_STIFFNESS, preload=BUTTON_PRELOAD, damping=BUTTON_DAMPING, stop_timeconst=BUTTON_STOP_TIMECONST,
    housing_half=(0.015, 0.025, 0.025), post_radius=0.008, foot_half=(0.035, 0.035, 0.004), max_face_height=0.3,
    button_mass=0.01,
)

PAN_JOINT = "shoulder_pan"
ELBOW_BODIES = ("upper_arm", "lower_arm")
"""The links whose press counts: the two that meet at the elbow joint."""
STAND_CONTACT_BITS = 1 | PAD_CONTACT_BIT  # the arm's collision hulls (bit 1) and the jaw pads


class SO101PushButtonElbowEnv(ButtonPressTask, SO101TaskEnv):
    task_description = "Press the red button with the forearm."
    max_episode_steps = 60
    manipulated_bodies = ("button",)
    press_threshold = PRESS_THRESHOLD

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        model = self.model
        self.button_stand = ButtonStand(model, self.data, STAND)
        self._elbow_geom = np.isin(model.geom_bodyid, [model.body(name).id for name in ELBOW_BODIES])
        mujoco.mj_forward(model, self.data)
        pan = model.joint(PAN_JOINT).id
        self.pan_axis_position = self.data.xanchor[pan].copy()
        """A point on the (vertical) pan axis, base frame; the button's cylindrical coordinates are about it."""

    # ------------------------------------------------------------------ scene
    def _build_objects(self, spec: mujoco.MjSpec) -> None:
        build_button_stand(spec, STAND, [0.1, -0.1, 0.2], group=TASK_GROUP, contype=STAND_CONTACT_BITS,
                           conaffinity=STAND_CONTACT_BITS)

    def _randomize(self, rng: np.random.Generator) -> None:
        radius = rng.uniform(*RADIUS_RANGE)
        height = rng.uniform(*HEIGHT_RANGE)
        azimuth = rng.uniform(*AZIMUTH_RANGE)
        face = np.array([
            self.pan_axis_position[0] + radius * np.cos(azimuth),
            self.pan_axis_position[1] + radius * np.sin(azimuth),
            height,
        ])
        self.button_stand.place(face, yaw=azimuth - np.pi / 2)

    # ------------------------------------------------------------------ task state
    def _pressing_geoms(self) -> np.ndarray:
        return self._elbow_geom
