"""Depth images -> base-frame points: the geometry of a depth camera, with no LeRobot in it.

In simulation the cloud comes from a ray caster (``gym_kadp.pointcloud``). A real robot
has depth cameras instead (LeRobot's RealSense camera with ``use_depth=true``), so this
module builds the same cloud from their images: each valid pixel is back-projected into
the robot's base frame, the points are cropped to a workspace box (the table and the
room drop out, as the simulator's geom groups drop them), optionally masked (e.g. an
object segmentation), merged over the cameras and thinned by farthest point sampling to
a fixed count. :class:`~lerobot_kadp.policy.depth_pointcloud.DepthToPointCloudProcessorStep` does it as a
LeRobot processor step, saved with a policy's preprocessor, so a deployed policy rebuilds its cloud exactly
as it was built for training.

Conventions:

- Base frame: the robot's base, the frame of the kinematics core and of gym_kadp's clouds
  (in gym_kadp it is MuJoCo's world frame, the table top at z = 0). Metres.
- Pixels: ``(u, v)`` = (column, row), row 0 at the top of the image, pixel centres at
  integer coordinates (OpenCV's convention; a centred principal point of a W x H image is
  ``((W - 1) / 2, (H - 1) / 2)``).
- Camera frame ``"opencv"`` (RealSense's, OpenCV's and ROS' optical frames): +x right,
  +y down, +z forward; ``"opengl"`` (MuJoCo's cameras, OpenGL's): +x right, +y up, looking
  along -z.
- Depth: the z coordinate along the optical axis (what RealSense and MuJoCo's depth
  rendering give, not the distance along the ray), ``value * depth_scale`` metres:
  ``depth_scale=0.001`` for RealSense's uint16 millimetres. 0, NaN, inf and depths beyond
  ``max_depth`` are "no measurement" and dropped.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from lerobot_kadp.geometry.point_sampling import farthest_points

CAMERA_FRAMES = ("opencv", "opengl")

_OPENGL_TO_OPENCV = np.diag([1.0, -1.0, -1.0])


@dataclass
class DepthCameraSpec:
    """One depth camera: where its image is in the observation, its intrinsics and pose.

    Attributes:
        key: observation key of the depth image (e.g. ``observation.images.wrist_depth``).
        width, height: image size in pixels; images of another size are refused.
        fx, fy: focal lengths in pixels.
        cx, cy: principal point in pixels (pixel centres at integer coordinates).
        base_from_camera: 4 x 4 rigid transform taking points in the camera frame to the
            robot's base frame (the camera's pose in the base frame), as nested lists.
        frame: the camera frame's axes, ``"opencv"`` (+z forward, +y down: RealSense) or
            ``"opengl"`` (-z forward, +y up: MuJoCo).
        depth_scale: metres per depth unit (1.0 for metres, 0.001 for millimetres).
        mask_key: observation key of a per-pixel mask (bool or integer, non-zero = keep),
            or None to keep every valid pixel.
    """

    key: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    base_from_camera: list[list[float]] = field(default_factory=lambda: np.eye(4).tolist())
    frame: str = "opencv"
    depth_scale: float = 1.0
    mask_key: str | None = None

    def __post_init__(self) -> None:
        # Bad calibration would silently bend the cloud; refuse it where it is entered.
        name = f"camera {self.key!r}"
        if int(self.width) < 1 or int(self.height) < 1:
            raise ValueError(f"{name}: width and height must be positive pixels, got {self.width} x {self.height}")
        self.width, self.height = int(self.width), int(self.height)
        for label in ("fx", "fy"):
            value = float(getattr(self, label))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: focal length {label} must be a positive number of pixels, got {value}")
            setattr(self, label, value)
        for label, size in (("cx", self.width), ("cy", self.height)):
            value = float(getattr(self, label))
            if not (math.isfinite(value) and 0.0 <= value <= size):
                raise ValueError(
                    f"{name}: principal point {label}={value} lies outside the image [0, {size}] pixels"
                )
            setattr(self, label, value)
        if self.frame not in CAMERA_FRAMES:
            raise ValueError(f"{name}: frame must be one of {CAMERA_FRAMES}, got {self.frame!r}")
        if not (math.isfinite(float(self.depth_scale)) and float(self.depth_scale) > 0):
            raise ValueError(f"{name}: depth_scale must be positive metres per unit, got {self.depth_scale}")
        self.depth_scale = float(self.depth_scale)
        pose = np.asarray(self.base_from_camera, dtype=np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise ValueError(f"{name}: base_from_camera must be a finite 4 x 4 matrix, got shape {pose.shape}")
        rotation = pose[:3, :3]
        rigid = (
            np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-4)
            and np.linalg.det(rotation) > 0
            and np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0])
        )
        if not rigid:
            raise ValueError(
                f"{name}: base_from_camera must be a rigid transform (orthonormal rotation, det +1, "
                f"last row 0 0 0 1), got {pose.tolist()}"
            )
        self.base_from_camera = pose.tolist()

    def base_from_opencv(self) -> np.ndarray:
        """The pose as a (4, 4) array whose camera frame is OpenCV's, whatever ``frame`` is."""
        pose = np.asarray(self.base_from_camera, dtype=np.float64)
        if self.frame == "opengl":
            pose = pose.copy()
            pose[:3, :3] = pose[:3, :3] @ _OPENGL_TO_OPENCV
        return pose

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable settings; ``DepthCameraSpec(**spec.to_dict())`` rebuilds it."""
        return asdict(self)


def backproject_depth(
    depth: np.ndarray, camera: DepthCameraSpec, max_depth: float, mask: np.ndarray | None = None
) -> np.ndarray:
    """``(H, W)`` depth image -> ``(N, 3)`` float64 base-frame points of its valid pixels.

    Pixels are kept in row-major order; 0, NaN, inf, negative depths and depths beyond
    ``max_depth`` metres are dropped, and so are pixels where ``mask`` is zero.
    """
    size = (camera.height, camera.width)
    for what, image in (("depth image", depth), ("mask", mask)):
        if image is not None and np.shape(image) != size:
            raise ValueError(f"camera {camera.key!r}: the {what} must be (H, W) = {size}, got {np.shape(image)}")
    z = np.asarray(depth).astype(np.float64) * camera.depth_scale
    valid = np.isfinite(z) & (z > 0) & (z <= max_depth)
    if mask is not None:
        valid &= np.asarray(mask).astype(bool)
    rows, columns = np.nonzero(valid)
    z = z[rows, columns]
    in_camera = np.stack([(columns - camera.cx) / camera.fx * z, (rows - camera.cy) / camera.fy * z, z], axis=1)
    pose = camera.base_from_opencv()
    return in_camera @ pose[:3, :3].T + pose[:3, 3]


def _crop(points: np.ndarray, low: Sequence[float] | None, high: Sequence[float] | None) -> np.ndarray:
    if low is None or high is None:
        return points
    inside = np.all((points >= np.asarray(low)) & (points <= np.asarray(high)), axis=1)
    return points[inside]


def depth_to_pointcloud(
    images: Mapping[str, np.ndarray],
    cameras: Sequence[DepthCameraSpec],
    num_points: int,
    max_depth: float,
    crop_low: Sequence[float] | None = None,
    crop_high: Sequence[float] | None = None,
    fps_start_index: int = 0,
) -> np.ndarray:
    """One observation's ``(H, W)`` depth images (and masks) -> ``(num_points, 3)`` float32 cloud.

    ``images`` maps each camera's ``key`` (and ``mask_key``) to its image. Each camera's
    valid pixels are back-projected, cropped to the box ``[crop_low, crop_high]`` (base
    frame, inclusive; no crop when None), merged in camera order and thinned by farthest
    point sampling starting at merged point ``fps_start_index``.

    Raises:
        ValueError: a camera contributes no point (which, and why). A camera that sees
            nothing would silently change the cloud the policy was trained on. The one
            exception is a masked camera whose mask keeps no pixel while others see the
            objects: the object is hidden from that view (behind the arm, a fixture), as
            happens on a real robot, and the other views make the cloud.
    """
    missing = [k for c in cameras for k in (c.key, c.mask_key) if k is not None and k not in images]
    if missing:
        raise ValueError(f"expected depth images / masks {missing}; got {sorted(images)}")
    merged, empty, occluded = [], [], []
    for camera in cameras:
        depth = images[camera.key]
        mask = None if camera.mask_key is None else images[camera.mask_key]
        points = backproject_depth(depth, camera, max_depth, mask)
        cropped = _crop(points, crop_low, crop_high)
        if len(cropped):
            merged.append(cropped)
        elif len(points):
            empty.append(
                f"{camera.key!r}: all {len(points)} valid points lie outside the crop box "
                f"{list(crop_low)} .. {list(crop_high)} (base frame, metres)"
            )
        elif mask is not None and len(measured := backproject_depth(depth, camera, max_depth)):
            occluded.append(f"{camera.key!r}: its mask {camera.mask_key!r} keeps none of its {len(measured)} valid pixels")
        else:
            empty.append(f"{camera.key!r}: no valid depth (every pixel is 0, NaN, inf or beyond {max_depth} m)")
    if empty or not merged:
        raise ValueError("no point cloud from depth camera(s) " + "; ".join(empty + occluded))
    return farthest_points(np.concatenate(merged), num_points, fps_start_index)
