"""The LeRobot processor step that builds ``observation.pointcloud`` from depth images.

A real robot (or ``kadp_sim``) sends depth images, not a cloud; the geometry of turning them
into base-frame points is :mod:`lerobot_kadp.geometry.depth_camera`. This step does it inside
a policy's preprocessor, saved with the checkpoint, so a deployed policy rebuilds its cloud
exactly as it was built for training. ``kadp-add-depth-step`` writes a checkpoint copy with
the step in front.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import ObservationProcessorStep, ProcessorStepRegistry

from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.geometry.depth_camera import DepthCameraSpec, depth_to_pointcloud

DEPTH_TO_POINTCLOUD_STEP_NAME = "kadp_depth_to_pointcloud"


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
