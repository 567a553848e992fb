"""Depth images -> ``observation.pointcloud``: the point cloud of a real robot's cameras.

In simulation the cloud comes from a ray caster (``gym_kadp.pointcloud``). A real robot
has depth cameras instead (LeRobot's RealSense camera with ``use_depth=true``), so this
module builds the same cloud from their images: each valid pixel is back-projected into
the robot's base frame, the points are cropped to a workspace box (the table and the
room drop out, as the simulator's geom groups drop them), optionally masked (e.g. an
object segmentation), merged over the cameras and thinned by farthest point sampling to
a fixed count. :class:`DepthToPointCloudProcessorStep` does it as a LeRobot processor
step, saved with a policy's preprocessor, so a deployed policy rebuilds its cloud exactly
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

import fpsample
import numpy as np
import torch

from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import ObservationProcessorStep, ProcessorStepRegistry

from lerobot_kadp.configuration_kadp import POINTCLOUD_KEY

DEPTH_TO_POINTCLOUD_STEP_NAME = "kadp_depth_to_pointcloud"
CAMERA_FRAMES = ("opencv", "opengl")
FPS_TREE_HEIGHT = 5
"""fpsample's KD-tree height, as ``gym_kadp.pointcloud.downsample`` uses it, so a cloud
from depth images is thinned the way the simulator's clouds were."""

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


def _farthest_points(points: np.ndarray, count: int, start_index: int) -> np.ndarray:
    """Exactly ``count`` points: farthest point sampling, or the points repeated when fewer.

    The same rule as ``gym_kadp.pointcloud.downsample`` (which starts at index 0).
    """
    if len(points) <= count:
        return points[np.resize(np.arange(len(points)), count)].astype(np.float32)
    cloud = np.ascontiguousarray(points, dtype=np.float32)
    height = min(FPS_TREE_HEIGHT, int(np.log2(len(points))))  # fpsample needs 2**h <= points
    index = fpsample.bucket_fps_kdline_sampling(cloud, count, h=height, start_idx=start_index % len(points))
    return cloud[np.asarray(index, dtype=np.int64)]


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
    return _farthest_points(np.concatenate(merged), num_points, fps_start_index)


def _as_numpy(value: Any) -> np.ndarray:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return np.asarray(value)


def _batched(image: np.ndarray, camera: DepthCameraSpec, key: str, what: str) -> tuple[np.ndarray, bool]:
    """An image as ``(B, H, W)`` and whether it came with a batch axis.

    Unbatched: ``(H, W)`` or ``(H, W, 1)`` (a robot's depth feature). Batched: ``(B, H, W)``,
    ``(B, 1, H, W)`` (LeRobot's inference preparation: channels first, then a batch axis)
    or ``(B, H, W, 1)``.
    """
    size = (camera.height, camera.width)
    shape = image.shape
    if shape == size or shape == (*size, 1):
        return image.reshape(1, *size), False
    if len(shape) in (3, 4) and (shape[1:] == size or shape[1:] == (1, *size) or shape[1:] == (*size, 1)):
        return image.reshape(shape[0], *size), True
    raise ValueError(
        f"{what} {key!r} of camera {camera.key!r} must be (H, W) = {size}, (H, W, 1), (B, H, W), "
        f"(B, 1, H, W) or (B, H, W, 1) for the camera's {camera.width} x {camera.height} pixels; got shape {shape}"
    )


@ProcessorStepRegistry.register(DEPTH_TO_POINTCLOUD_STEP_NAME)
@dataclass
class DepthToPointCloudProcessorStep(ObservationProcessorStep):
    """Adds ``observation.pointcloud`` built from depth images; removes the images it read.

    Depth images of shape ``(H, W)`` / ``(H, W, 1)`` give a ``(num_points, 3)`` cloud,
    ``(B, H, W)`` / ``(B, 1, H, W)`` / ``(B, H, W, 1)`` a ``(B, num_points, 3)`` one; numpy
    arrays or torch tensors, any dtype. The cloud is float32, on the device of the first
    torch depth image (CPU for numpy). Every setting is plain JSON in :meth:`get_config`,
    so the step saved in ``policy_preprocessor.json`` rebuilds the same cloud.

    Attributes:
        cameras: the cameras (:class:`DepthCameraSpec` or its ``to_dict()``), merged in order.
        num_points: points in the cloud (KADP's ``observation.pointcloud`` size).
        crop_low, crop_high: the workspace box in the base frame (metres), or both None.
        max_depth: depths beyond this (metres along the optical axis) are dropped.
        fps_start_index: merged point farthest point sampling starts from (modulo the count).
    """

    cameras: list[DepthCameraSpec | dict[str, Any]] = field(default_factory=list)
    num_points: int = 1024
    crop_low: list[float] | None = None
    crop_high: list[float] | None = None
    max_depth: float = 4.0
    fps_start_index: int = 0

    def __post_init__(self) -> None:
        self.cameras = [c if isinstance(c, DepthCameraSpec) else DepthCameraSpec(**c) for c in self.cameras]
        if not self.cameras:
            raise ValueError("DepthToPointCloudProcessorStep needs at least one camera")
        keys = [c.key for c in self.cameras]
        if len(set(keys)) != len(keys):
            raise ValueError(f"each camera needs its own depth key, got {keys}")
        if int(self.num_points) < 1:
            raise ValueError(f"num_points must be positive, got {self.num_points}")
        self.num_points = int(self.num_points)
        if not (math.isfinite(float(self.max_depth)) and float(self.max_depth) > 0):
            raise ValueError(f"max_depth must be a positive number of metres, got {self.max_depth}")
        self.max_depth = float(self.max_depth)
        if (self.crop_low is None) != (self.crop_high is None):
            raise ValueError("crop_low and crop_high come together: give both corners of the box or neither")
        if self.crop_low is not None:
            low, high = [float(x) for x in self.crop_low], [float(x) for x in self.crop_high]
            if len(low) != 3 or len(high) != 3 or not all(lo < hi for lo, hi in zip(low, high)):
                raise ValueError(f"the crop box needs 3 values per corner with low < high, got {low} and {high}")
            self.crop_low, self.crop_high = low, high
        self.fps_start_index = int(self.fps_start_index)

    def _image_keys(self) -> list[str]:
        return [k for c in self.cameras for k in (c.key, c.mask_key) if k is not None]

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        missing = [k for k in self._image_keys() if k not in observation]
        if missing:
            raise ValueError(
                f"{DEPTH_TO_POINTCLOUD_STEP_NAME} expects depth images / masks {missing} in the observation; "
                f"it has {sorted(observation)}"
            )
        device = next(
            (observation[c.key].device for c in self.cameras if isinstance(observation[c.key], torch.Tensor)), None
        )
        images, batched, sizes = {}, set(), set()
        for camera in self.cameras:
            for key, what in ((camera.key, "depth image"), (camera.mask_key, "mask")):
                if key is not None:
                    images[key], has_batch = _batched(_as_numpy(observation[key]), camera, key, what)
                    batched.add(has_batch)
                    sizes.add(len(images[key]))
        if len(batched) > 1 or len(sizes) > 1:
            shapes = {k: tuple(_as_numpy(observation[k]).shape) for k in images}
            raise ValueError(f"depth images and masks need the same batch size, got shapes {shapes}")
        clouds = np.stack([
            depth_to_pointcloud(
                {key: image[b] for key, image in images.items()}, self.cameras, self.num_points,
                self.max_depth, self.crop_low, self.crop_high, self.fps_start_index,
            )
            for b in range(sizes.pop())
        ])
        observation = {k: v for k, v in observation.items() if k not in images}
        cloud = torch.from_numpy(clouds if batched.pop() else clouds[0])
        observation[POINTCLOUD_KEY] = cloud if device is None else cloud.to(device)
        return observation

    def get_config(self) -> dict[str, Any]:
        return {
            "cameras": [camera.to_dict() for camera in self.cameras],
            "num_points": self.num_points,
            "crop_low": self.crop_low,
            "crop_high": self.crop_high,
            "max_depth": self.max_depth,
            "fps_start_index": self.fps_start_index,
        }

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        """The depth images and masks leave; ``observation.pointcloud`` (num_points, 3) comes."""
        features = {kind: dict(group) for kind, group in features.items()}
        observed = features.setdefault(PipelineFeatureType.OBSERVATION, {})
        for key in self._image_keys():
            observed.pop(key, None)
        observed[POINTCLOUD_KEY] = PolicyFeature(type=FeatureType.ENV, shape=(self.num_points, 3))
        return features
