"""The world every gym_kadp task is built in: the Panda, a table, lights and cameras.

Frames: the robot's base is the world origin (the kinematics core's base frame) and the
table top is the plane z = 0, so point clouds, nodes and object poses share coordinates.

Geom groups are the segmentation: the point-cloud camera casts rays only against the
groups it is asked for, so the floor and the table never enter a point cloud.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_kadp.kinematics.description import RobotDescription
from lerobot_kadp.kinematics.model import load_robot_spec
from lerobot_kadp.kinematics.registry import get_description

ROBOT_VISUAL_GROUP = 0  # the Panda's visual meshes (as gymnasium-robotics ships them)
SUPPORT_GROUP = 1  # floor and table: rendered, never in point clouds
TASK_GROUP = 2  # task objects and fixtures: rendered and in point clouds
ROBOT_COLLISION_GROUP = 3  # the Panda's collision meshes (hidden when rendering)

TABLE_HEIGHT = 0.75
PHYSICS_TIMESTEP = 0.002


@dataclass(frozen=True)
class CameraSpec:
    """A fixed camera: where it is, what it looks at, and its vertical field of view."""

    name: str
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    fovy_degrees: float = 60.0


DEFAULT_CAMERAS: tuple[CameraSpec, ...] = (
    CameraSpec("front", (1.45, 0.0, 0.75), (0.5, 0.0, 0.1)),
    CameraSpec("left", (0.6, 0.9, 0.7), (0.5, 0.0, 0.1)),
    CameraSpec("right", (0.6, -0.9, 0.7), (0.5, 0.0, 0.1)),
    CameraSpec("top", (0.5, 0.0, 1.5), (0.5, 0.0, 0.0), 50.0),
    CameraSpec("back", (-0.4, 0.0, 1.2), (0.5, 0.0, 0.1)),
    CameraSpec("overview", (1.05, 0.85, 0.8), (0.25, 0.1, 0.35), 55.0),
)
"""Five views around the workspace, like the paper's five simulated cameras, and an
``overview`` for videos: the whole arm from the front left, high enough to see the elbow,
the button at the robot's left, the cabinet's opening and the door."""

DEFAULT_POINTCLOUD_CAMERAS: tuple[str, ...] = ("front", "left", "right", "top", "back")
DEFAULT_POINTCLOUD_RESOLUTION: tuple[int, int] = (96, 96)
"""Depth cameras of the point cloud by default: the five workspace views, 96 x 96 rays each."""

WRIST_CAMERA = "wrist"
"""A camera on the hand, looking past the fingers (as SO-101 and Panda users mount one): built
into every scene whose arm has an end-effector frame, beside the fixed cameras."""

VIDEO_CAMERA = "overview"
"""What evaluation videos are rendered from by default."""


def look_at_quat(position: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """MuJoCo camera orientation (wxyz) looking from ``position`` at ``target``, ``up`` (default z) up."""
    forward = np.asarray(target, float) - np.asarray(position, float)
    forward /= np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float) / np.linalg.norm(up)
    if abs(forward @ up) > 0.999:
        up = np.array([1.0, 0.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    camera_up = np.cross(right, forward)
    # MuJoCo cameras look along their -z axis with +y up.
    rotation = np.column_stack([right, camera_up, -forward])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.ravel())
    return quat


def build_scene(
    cameras: tuple[CameraSpec, ...] = DEFAULT_CAMERAS, robot: str = "panda"
) -> tuple[mujoco.MjSpec, RobotDescription]:
    """A spec with the robot at the origin on a table, its cameras, lights and floor.

    The arm's bodies get gravity compensation, as a real Panda's controller provides,
    so that its position actuators track targets instead of sagging.
    """
    description = get_description(robot)
    spec = load_robot_spec(description)
    spec.option.timestep = PHYSICS_TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    base = spec.body(description.base_body)
    base.pos = [0.0, 0.0, 0.0]
    stack = [base]
    while stack:
        body = stack.pop()
        body.gravcomp = 1.0
        stack.extend(body.bodies)
    world = spec.worldbody
    world.add_light(pos=[0.5, 0.0, 2.0], dir=[0.0, 0.0, -1.0], diffuse=[0.7, 0.7, 0.7], castshadow=False)
    world.add_light(pos=[1.5, 1.0, 1.5], dir=[-1.0, -0.6, -1.0], diffuse=[0.3, 0.3, 0.3], castshadow=False)
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.05],
        pos=[0.0, 0.0, -TABLE_HEIGHT], rgba=[0.35, 0.35, 0.38, 1.0], group=SUPPORT_GROUP,
    )
    world.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.8, TABLE_HEIGHT / 2],
        pos=[0.45, 0.0, -TABLE_HEIGHT / 2], rgba=[0.62, 0.52, 0.42, 1.0], group=SUPPORT_GROUP,
        friction=[1.0, 0.005, 0.0001],
    )
    if description.end_effector is not None:
        _add_wrist_camera(spec, description)
    for camera in cameras:
        world.add_camera(
            name=camera.name, pos=list(camera.position),
            quat=list(look_at_quat(np.array(camera.position), np.array(camera.look_at))),
            fovy=camera.fovy_degrees,
        )
    return spec, description


WRIST_CAMERA_FOVY_DEGREES = 80.0
"""Vertical field of view of :data:`WRIST_CAMERA`: wide, as hand-mounted webcams are."""


def wrist_camera_pose(description: RobotDescription) -> tuple[np.ndarray, np.ndarray]:
    """Where :data:`WRIST_CAMERA` sits on the end-effector body: (position, wxyz quaternion) in
    that body's frame. Behind the tool centre point, offset sideways by a third of the tool's
    reach along the frame's x axis, looking at a point a half reach beyond the fingers, the
    frame's x axis up (MuJoCo's camera convention: it looks along its -z axis, +y up)."""
    frame = description.end_effector
    if frame is None:
        raise ValueError(f"{description.name} has no end-effector frame to mount a wrist camera on")
    tool = np.asarray(frame.origin, float)
    reach = float(np.linalg.norm(tool))
    approach = tool / reach
    position = 0.45 * tool + reach / 3 * np.asarray(frame.x_axis, float)
    target = tool + 0.5 * reach * approach
    return position, look_at_quat(position, target, np.asarray(frame.x_axis, float))


def _add_wrist_camera(spec: mujoco.MjSpec, description: RobotDescription) -> None:
    """:data:`WRIST_CAMERA` on the end-effector body, at :func:`wrist_camera_pose`."""
    position, quat = wrist_camera_pose(description)
    spec.body(description.end_effector.body).add_camera(
        name=WRIST_CAMERA, pos=list(position), quat=list(quat), fovy=WRIST_CAMERA_FOVY_DEGREES,
    )
