"""OpenDoor-v0: grasp a door's narrow handle and pull the door open about its hinge.

The door stands on the table facing the robot: a fixed hinge post, a panel hinged on a
vertical axis at its left edge (as the robot sees it, +y) and a narrow vertical handle
bar standing off the panel's front near its free edge. The door opens towards the
robot, so the gripper has to hold the bar and follow its arc about the hinge axis;
pushing is stopped by the hinge's lower limit (0 rad, closed).

Door frame: the origin is the bottom centre of the closed panel's mid-plane, on the
table; local +x points from the robot into the door, so the handle is on the local -x
side. Randomisation (uniform, robot base frame, from ``reset(seed=...)``):

* door origin x in [0.60, 0.70] m, y in [0.05, 0.20] m (the handle, near the free
  edge, then lies within x in [0.50, 0.63] m, y in [-0.04, 0.15] m, 0.30 m up);
* door yaw in [-25, 0] degrees about the vertical (0: the panel faces the robot
  squarely; negative turns its front towards +y).

The ranges keep the whole arc inside the arm's comfortable workspace: a Panda holding a
vertical bar this low reaches it best when its gripper points to the right of the line
from its base to the bar; these door poses start there and opening only adds to it.

The fingers grip harder than the Panda model's default (:data:`FINGER_STIFFNESS`), as a
real gripper closing on a handle would.

Success: the hinge angle exceeds ``SUCCESS_ANGLE`` = 30 degrees (0 is closed). The hinge
is damped, so a door swings only while it is pulled and a near miss stays a miss.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gym_kadp.base import PandaTaskEnv
from gym_kadp.scene import TASK_GROUP

DOOR_X_RANGE = (0.60, 0.70)
DOOR_Y_RANGE = (0.05, 0.20)
DOOR_YAW_RANGE = (np.deg2rad(-25.0), 0.0)
SUCCESS_ANGLE = np.deg2rad(30.0)

FINGER_STIFFNESS = 2000.0
"""N/m: about 22 N per finger on the bar (the model's default gives 5 N). With 5 N, a
policy whose pull strayed a few millimetres off the door's arc drew the bar out of the
fingers mid-swing (``docs/notes/open_door_diagnosis.md``)."""

PANEL_WIDTH = 0.26
PANEL_HEIGHT = 0.50
PANEL_THICKNESS = 0.02
PANEL_LIFT = 0.01  # clearance between the panel's bottom edge and the table
HINGE_Y = PANEL_WIDTH / 2  # hinge axis on the panel's left edge (door frame)
HINGE_DAMPING = 1.5  # N m s / rad: the door moves only while pulled
HINGE_FRICTION = 0.05  # N m: and stays where it is left

HANDLE_RADIUS = 0.01
HANDLE_HALF_LENGTH = 0.07
HANDLE_STANDOFF = 0.06  # bar axis to the panel's front face
HANDLE_FROM_FREE_EDGE = 0.04
HANDLE_HEIGHT = 0.30  # bar centre above the table
HANDLE_LOCAL = np.array(
    [-(PANEL_THICKNESS / 2 + HANDLE_STANDOFF), -PANEL_WIDTH / 2 + HANDLE_FROM_FREE_EDGE, HANDLE_HEIGHT]
)
"""The bar's centre in the door frame when the door is closed."""

POST_HALF_SIZE = (0.02, 0.015, PANEL_HEIGHT / 2 + 0.03)
POST_GAP = 0.006  # between the panel's hinge edge and the post

PANEL_RGBA = [0.55, 0.38, 0.22, 1.0]
HANDLE_RGBA = [0.8, 0.8, 0.85, 1.0]
POST_RGBA = [0.3, 0.3, 0.32, 1.0]


def yaw_quat(yaw: float) -> np.ndarray:
    """Rotation about the world z axis as a wxyz quaternion."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def rotate_z(vector: np.ndarray, angle: float) -> np.ndarray:
    """``vector`` rotated by ``angle`` about the vertical axis."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = vector
    return np.array([c * x - s * y, s * x + c * y, z])


class OpenDoorEnv(PandaTaskEnv):
    task_description = "Grasp the door handle and pull the door open."
    max_episode_steps = 150
    manipulated_bodies = ("door_panel", "door_handle")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.set_finger_stiffness(FINGER_STIFFNESS)
        self._door_body = self.model.body("door").id
        hinge = self.model.joint("door_hinge")
        self._hinge_qpos = int(self.model.jnt_qposadr[hinge.id])
        self._hinge_dof = int(self.model.jnt_dofadr[hinge.id])
        self._handle_geom = self.model.geom("door_handle_bar").id

    # ------------------------------------------------------------------ task hooks
    def _build_task(self, spec: mujoco.MjSpec) -> None:
        door = spec.worldbody.add_body(name="door", pos=[np.mean(DOOR_X_RANGE), 0.0, 0.0])
        post_y = HINGE_Y + POST_GAP + POST_HALF_SIZE[1]
        door.add_geom(
            name="door_post", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(POST_HALF_SIZE),
            pos=[0.0, post_y, POST_HALF_SIZE[2]], rgba=POST_RGBA, group=TASK_GROUP,
        )
        # The panel's body frame sits on the hinge axis so that its joint is a plain
        # rotation there; -z as the axis makes positive angles open towards the robot.
        panel = door.add_body(name="door_panel", pos=[0.0, HINGE_Y, 0.0])
        panel.add_joint(
            name="door_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, -1.0],
            range=[0.0, np.deg2rad(100.0)], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=HINGE_DAMPING, frictionloss=HINGE_FRICTION, armature=0.01,
        )
        panel.add_geom(
            name="door_panel", type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[PANEL_THICKNESS / 2, PANEL_WIDTH / 2, PANEL_HEIGHT / 2],
            pos=[0.0, -PANEL_WIDTH / 2, PANEL_LIFT + PANEL_HEIGHT / 2], mass=1.0,
            rgba=PANEL_RGBA, group=TASK_GROUP,
        )
        bar = HANDLE_LOCAL - [0.0, HINGE_Y, 0.0]
        handle = panel.add_body(name="door_handle", pos=list(bar))
        handle.add_geom(
            name="door_handle_bar", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[HANDLE_RADIUS, HANDLE_HALF_LENGTH], mass=0.05, rgba=HANDLE_RGBA, group=TASK_GROUP,
            friction=[1.5, 0.01, 0.001],
        )
        # Two arms join the bar's ends to the panel's front face.
        reach = HANDLE_STANDOFF + 0.002
        for name, z in (("door_handle_top", HANDLE_HALF_LENGTH), ("door_handle_bottom", -HANDLE_HALF_LENGTH)):
            handle.add_geom(
                name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[reach / 2, 0.008, 0.008],
                pos=[reach / 2, 0.0, z], mass=0.01, rgba=HANDLE_RGBA, group=TASK_GROUP,
            )

    def _randomize(self, rng: np.random.Generator) -> None:
        x = rng.uniform(*DOOR_X_RANGE)
        y = rng.uniform(*DOOR_Y_RANGE)
        yaw = rng.uniform(*DOOR_YAW_RANGE)
        self.model.body_pos[self._door_body] = [x, y, 0.0]
        self.model.body_quat[self._door_body] = yaw_quat(yaw)
        self.data.qpos[self._hinge_qpos] = 0.0
        self.data.qvel[self._hinge_dof] = 0.0

    def _is_success(self) -> bool:
        return self.hinge_angle > SUCCESS_ANGLE

    # ------------------------------------------------------------------ door state
    @property
    def hinge_angle(self) -> float:
        """Door opening (rad): 0 closed, positive towards the robot."""
        return float(self.data.qpos[self._hinge_qpos])

    def set_hinge_angle(self, angle: float) -> None:
        """Put the door at ``angle`` at rest (for tests and resets from a given state)."""
        self.data.qpos[self._hinge_qpos] = angle
        self.data.qvel[self._hinge_dof] = 0.0
        mujoco.mj_forward(self.model, self.data)

    @property
    def door_position(self) -> np.ndarray:
        """The door frame's origin (bottom centre of the closed panel) in the world."""
        return self.model.body_pos[self._door_body].copy()

    @property
    def door_yaw(self) -> float:
        """The closed door's yaw: 0 when it faces the robot squarely."""
        w, _, _, z = self.model.body_quat[self._door_body]
        return float(2.0 * np.arctan2(z, w))

    @property
    def hinge_point(self) -> np.ndarray:
        """A point on the hinge axis, at table height (world)."""
        return self.door_position + rotate_z(np.array([0.0, HINGE_Y, 0.0]), self.door_yaw)

    def handle_position_at(self, angle: float) -> np.ndarray:
        """Where the handle bar's centre is when the door is open by ``angle``."""
        hinge = self.hinge_point
        closed = self.door_position + rotate_z(HANDLE_LOCAL, self.door_yaw)
        return hinge + rotate_z(closed - hinge, -angle)

    def pull_yaw_at(self, angle: float) -> float:
        """Yaw of the panel's inward normal (robot -> door) when open by ``angle``."""
        return self.door_yaw - angle

    @property
    def handle_position(self) -> np.ndarray:
        """The handle bar's centre now (world), as simulated."""
        return self.data.geom_xpos[self._handle_geom].copy()
