"""The spring-loaded button on a stand that the button tasks press (Panda and SO-101 alike).

Geometry, in the stand frame (origin at the button face's rest centre, x the press axis, z up):
a cylinder button on a slide joint along +x, standing ``protrusion`` proud of a box housing
behind it; a vertical post from the housing down to a foot on the table, its length set at
reset from the face's height. Each task gives its sizes and spring in a
:class:`ButtonStandDesign`, builds the stand with :func:`build_button_stand` and reads and
places it through a :class:`ButtonStand`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

STAND_BODY = "button_stand"
BUTTON_BODY = "button"
BUTTON_JOINT = "button_slide"
STAND_GREY = [0.55, 0.57, 0.6, 1.0]
BUTTON_RED = [0.85, 0.12, 0.12, 1.0]


@dataclass(frozen=True)
class ButtonStandDesign:
    """Sizes (metres), spring and mass of one task's button and stand.

    Attributes:
        radius: the button cylinder's radius.
        protrusion: how far the button stands proud of the housing at rest.
        inset: the button's length inside the housing at rest (hidden, no contact).
        travel_max: the slide's range, 0 (rest) to fully pressed.
        stiffness, preload, damping: the spring (N/m), its force against the outer stop (N)
            so that the button rests firmly at 0, and damping (N s/m).
        stop_timeconst: time constant of the end stops (s).
        housing_half, post_radius, foot_half: the stand's half sizes and the post's radius.
        max_face_height: the post is compiled this long; reset only shortens it.
        button_mass: kg.
    """

    radius: float
    protrusion: float
    inset: float
    travel_max: float
    stiffness: float
    preload: float
    damping: float
    stop_timeconst: float
    housing_half: tuple[float, float, float]
    post_radius: float
    foot_half: tuple[float, float, float]
    max_face_height: float
    button_mass: float

    @property
    def housing_center_x(self) -> float:
        return self.protrusion + self.housing_half[0]


def build_button_stand(spec: mujoco.MjSpec, design: ButtonStandDesign, position: list[float],
                       **contact: Any) -> None:
    """Add the stand at ``position`` (moved at reset) with its button; ``contact``: geom
    options every part gets (its group, collision bits)."""
    housing_half, foot_half = list(design.housing_half), list(design.foot_half)
    center_x = design.housing_center_x
    stand = spec.worldbody.add_body(name=STAND_BODY, pos=position)
    stand.add_geom(
        name="button_housing", type=mujoco.mjtGeom.mjGEOM_BOX, size=housing_half,
        pos=[center_x, 0.0, 0.0], rgba=STAND_GREY, **contact,
    )
    post_half = (design.max_face_height - housing_half[2]) / 2
    stand.add_geom(
        name="button_post", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[design.post_radius, post_half, 0.0],
        pos=[center_x, 0.0, -housing_half[2] - post_half], rgba=STAND_GREY, **contact,
    )
    stand.add_geom(
        name="button_foot", type=mujoco.mjtGeom.mjGEOM_BOX, size=foot_half,
        pos=[center_x, 0.0, -design.max_face_height + foot_half[2]], rgba=STAND_GREY, **contact,
    )
    button = stand.add_body(name=BUTTON_BODY)
    button.add_joint(
        name=BUTTON_JOINT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1.0, 0.0, 0.0],
        range=[0.0, design.travel_max], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        stiffness=design.stiffness, springref=-design.preload / design.stiffness,
        damping=design.damping, armature=0.001, solref_limit=[design.stop_timeconst, 1.0],
    )
    half_length = (design.protrusion + design.inset) / 2
    button.add_geom(
        name=BUTTON_BODY, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[design.radius, half_length, 0.0],
        pos=[half_length, 0.0, 0.0], quat=[np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0],
        rgba=BUTTON_RED, mass=design.button_mass, **contact,
    )
    # The button slides into its housing: that overlap is the mechanism, not a contact.
    spec.add_exclude(bodyname1=STAND_BODY, bodyname2=BUTTON_BODY)


class ButtonStand:
    """The built stand of a compiled model: placing it and reading the button's state."""

    def __init__(self, model: Any, data: Any, design: ButtonStandDesign) -> None:
        self.model, self.data, self.design = model, data, design
        self.stand = model.body(STAND_BODY).id
        self.button_qpos = int(model.jnt_qposadr[model.joint(BUTTON_JOINT).id])
        self.button_geom = model.geom(BUTTON_BODY).id
        self._post_geom = model.geom("button_post").id
        self._foot_geom = model.geom("button_foot").id

    def place(self, face: np.ndarray, yaw: float) -> None:
        """Put the button's face rest centre at ``face`` (base frame), press axis at ``yaw``
        (rad about z), the post stretched down to the foot on the table, the button at rest."""
        model, housing_half, foot_half = self.model, self.design.housing_half, self.design.foot_half
        model.body_pos[self.stand] = face
        model.body_quat[self.stand] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        post_half = (face[2] - housing_half[2] - 2 * foot_half[2]) / 2
        model.geom_size[self._post_geom, 1] = post_half
        model.geom_pos[self._post_geom, 2] = -housing_half[2] - post_half
        model.geom_pos[self._foot_geom, 2] = -face[2] + foot_half[2]
        self.data.qpos[self.button_qpos] = 0.0

    @property
    def travel(self) -> float:
        """How far the button is pushed into its housing (m): 0 at rest, positive pressed."""
        return float(self.data.qpos[self.button_qpos])

    @property
    def face_position(self) -> np.ndarray:
        """The rest centre of the button's face (base frame): where a press starts."""
        return self.data.xpos[self.stand].copy()

    @property
    def axis(self) -> np.ndarray:
        """Unit vector the button moves along when pressed (base frame)."""
        return self.data.xmat[self.stand].reshape(3, 3)[:, 0].copy()

    def touching_geoms(self) -> list[int]:
        """Ids of the geoms in contact with the button now."""
        touching = []
        for contact in self.data.contact[: self.data.ncon]:
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if self.button_geom in (g1, g2):
                touching.append(g2 if g1 == self.button_geom else g1)
        return touching

    def touched_by(self, geom_mask: np.ndarray) -> bool:
        """Whether a geom selected by ``geom_mask`` (one bool per geom) touches the button now."""
        return any(geom_mask[geom] for geom in self.touching_geoms())

    def bodies_touching(self, geom_mask: np.ndarray) -> tuple[str, ...]:
        """Names of the bodies of the ``geom_mask`` geoms touching the button now, sorted."""
        model = self.model
        return tuple(sorted({model.body(int(model.geom_bodyid[g])).name for g in self.touching_geoms() if geom_mask[g]}))


class ButtonPressTask:
    """Mixin of the button tasks' state and success: set :attr:`button_stand` in ``__init__``,
    :attr:`press_threshold`, and :meth:`_pressing_geoms` (the geoms whose press counts)."""

    button_stand: ButtonStand
    press_threshold: float
    robot_geom: np.ndarray

    def _pressing_geoms(self) -> np.ndarray:
        """(ngeom,) bool: the robot geoms whose touch, with the button pressed far enough, succeeds."""
        raise NotImplementedError

    @property
    def button_travel(self) -> float:
        """How far the button is pushed into its housing (m): 0 at rest, positive pressed."""
        return self.button_stand.travel

    @property
    def button_face_position(self) -> np.ndarray:
        """The rest centre of the button's face (base frame): where a press starts."""
        return self.button_stand.face_position

    @property
    def button_axis(self) -> np.ndarray:
        """Unit vector the button moves along when pressed (base frame)."""
        return self.button_stand.axis

    @property
    def button_contact_bodies(self) -> tuple[str, ...]:
        """Names of the robot bodies touching the button now, sorted."""
        return self.button_stand.bodies_touching(self.robot_geom)

    def _is_success(self) -> bool:
        return bool(self.button_travel >= self.press_threshold and self.button_stand.touched_by(self._pressing_geoms()))
