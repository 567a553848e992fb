"""Pictures of what the policy sees: point cloud, node skeleton, camera frustums.

Point clouds are only trustworthy once looked at; these views put the cloud, the robot's
nodes (FK of the joints, the policy's state) and the cameras that made the cloud in one
frame, as a PNG (matplotlib) or a whole episode as a Rerun recording.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from lerobot_kadp.kinematics import RobotKinematics, load_robot

FRUSTUM_DEPTH = 0.2


def skeleton_polylines(nodes: np.ndarray, node_names: tuple[str, ...]) -> list[np.ndarray]:
    """Line strips through the nodes: base -> arm nodes in order, and across the fingers."""
    arm = [i for i, name in enumerate(node_names) if not name.startswith("finger")]
    fingers = [i for i, name in enumerate(node_names) if name.startswith("finger")]
    strips = [np.vstack([np.zeros(3), nodes[arm]])] if arm else []
    if fingers:
        last = nodes[arm[-1]] if arm else nodes[fingers[0]]
        for finger in fingers:
            strips.append(np.vstack([last, nodes[finger]]))
        if len(fingers) == 2:
            strips.append(nodes[fingers])
    return strips


def frustum_lines(position: np.ndarray, rotation: np.ndarray, fovy_degrees: float, aspect: float = 1.0):
    """Segments of a camera frustum of depth FRUSTUM_DEPTH (camera looks along -z)."""
    half_h = np.tan(np.deg2rad(fovy_degrees) / 2) * FRUSTUM_DEPTH
    half_w = half_h * aspect
    corners_cam = np.array([[sx * half_w, sy * half_h, -FRUSTUM_DEPTH] for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    corners = position + corners_cam @ rotation.T
    segments = [np.vstack([position, corner]) for corner in corners]
    segments += [np.vstack([corners[i], corners[(i + 1) % 4]]) for i in range(4)]
    return segments


def scene_cameras(specs=None) -> list[tuple[str, np.ndarray, np.ndarray, float]]:
    """(name, position, rotation, fovy) of camera specs in the robot's base frame.

    ``specs`` defaults to the gym_kadp scene's cameras; the kitchen tasks have their own.
    """
    import mujoco

    from gym_kadp.scene import DEFAULT_CAMERAS, look_at_quat

    cameras = []
    for camera in specs or DEFAULT_CAMERAS:
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, look_at_quat(np.array(camera.position), np.array(camera.look_at)))
        cameras.append((camera.name, np.array(camera.position), rotation.reshape(3, 3), camera.fovy_degrees))
    return cameras


def render_png(
    pointcloud: np.ndarray,
    joints: np.ndarray,
    path: Path,
    robot: RobotKinematics | None = None,
    cameras: list | None = None,
    title: str = "",
) -> Path:
    """Write one PNG: the point cloud, the node skeleton of ``joints`` and the cameras."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robot = robot or load_robot("panda", "node8")
    nodes = robot.fk(torch.as_tensor(np.asarray(joints[: robot.num_joints], dtype=np.float64))).numpy()
    figure = plt.figure(figsize=(7, 6))
    axes = figure.add_subplot(projection="3d")
    axes.scatter(*pointcloud.T, s=2, c=pointcloud[:, 2], cmap="viridis", label=f"point cloud ({len(pointcloud)})")
    for k, strip in enumerate(skeleton_polylines(nodes, robot.node_names)):
        axes.plot(*strip.T, color="tab:red", linewidth=2, label="node skeleton" if k == 0 else None)
    axes.scatter(*nodes.T, color="tab:red", s=25)
    for k, (name, position, rotation, fovy) in enumerate(cameras or []):
        for j, segment in enumerate(frustum_lines(position, rotation, fovy)):
            axes.plot(*segment.T, color="tab:gray", linewidth=0.8, label="cameras" if k == j == 0 else None)
        axes.text(*position, name, fontsize=7, color="tab:gray")
    everything = np.vstack([pointcloud, nodes, np.zeros((1, 3))])
    center = everything.mean(axis=0)
    radius = max(0.3, float(np.max(np.abs(everything - center))))
    axes.set_xlim(center[0] - radius, center[0] + radius)
    axes.set_ylim(center[1] - radius, center[1] + radius)
    axes.set_zlim(max(-0.05, center[2] - radius), center[2] + radius)
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_zlabel("z (m)")
    axes.set_title(title)
    axes.legend(loc="upper left", fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(figure)
    return path


def log_episode_to_rerun(
    pointclouds: np.ndarray, joints: np.ndarray, path: Path, robot: RobotKinematics | None = None,
    recording_name: str = "kadp_episode",
) -> Path:
    """Save a Rerun recording (.rrd) of an episode: cloud, nodes and skeleton per frame."""
    import rerun as rr

    robot = robot or load_robot("panda", "node8")
    nodes = robot.fk(torch.as_tensor(np.asarray(joints[:, : robot.num_joints], dtype=np.float64))).numpy()
    rr.init(recording_name, spawn=False)
    for name, position, rotation, fovy in scene_cameras():
        rr.log(f"world/cameras/{name}", rr.LineStrips3D(frustum_lines(position, rotation, fovy)), static=True)
    for index, (cloud, frame_nodes) in enumerate(zip(pointclouds, nodes)):
        rr.set_time("frame", sequence=index)
        rr.log("world/pointcloud", rr.Points3D(cloud, radii=0.003))
        rr.log("world/nodes", rr.Points3D(frame_nodes, radii=0.012, colors=[220, 40, 40]))
        rr.log("world/skeleton", rr.LineStrips3D(skeleton_polylines(frame_nodes, robot.node_names)))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rr.save(str(path))
    return path
