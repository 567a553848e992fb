"""RGB camera frames -> observation tokens: a ResNet-18 trunk with spatial-softmax keypoints.

The encoder follows the image encoder of Diffusion Policy as LeRobot ships it for its
``diffusion`` policy: a torchvision ResNet-18 without its pooling and classifier (optionally
stopped after its third residual stage, for a feature map twice as fine; built
with ``weights=None``: no pretrained weights are downloaded), BatchNorm replaced by
GroupNorm (batch statistics are unreliable at the small batches diffusion policies train
with, and an exponential moving average of the weights averages no running statistics),
spatial-softmax keypoints (where each learned feature is, rather than how much of it), then
a linear layer to the token width of the cross-attention U-Net. Alternatively each cell of the
feature map becomes a token of its own, as ACT reads frames. Frames may be resized and
cropped first: a random crop while training (the usual augmentation of these policies), a
centre crop of the same size at inference.

Images arrive as LeRobot gives them: float, channels first, ``(..., 3, H, W)``, in [0, 1]
or already normalised by LeRobot's preprocessor (per-channel mean / std of the dataset).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812
import torchvision
from torch import Tensor, nn

RGB_CHANNELS = 3
"""Channels of a colour frame; other image features (depth maps) are not cameras here."""

CHANNELS_PER_GROUP = 16
"""GroupNorm group size replacing the trunk's BatchNorm (ResNet-18's widths 64-512 give 4-32 groups)."""

STAGE_CHANNELS = (64, 128, 256, 512)
"""Channels out of ResNet-18's residual stages layer1 ... layer4."""

TRUNK_STAGES = (3, 4)
"""How many residual stages a trunk may keep: all four (ResNet-18 as published), or three
(no layer4: a feature map twice as fine, 256 channels, a quarter of the weights)."""

IMAGE_TOKENS = ("keypoints", "feature_map")
"""What a camera frame becomes: one token of its spatial-softmax keypoints (Diffusion Policy's
reader), or one token per cell of the trunk's feature map (ACT's reader: what is where, not only
where; the token slots' learned embeddings say which cell)."""

TRUNK_DOWNSAMPLING = ((7, 2, 3), (3, 2, 1), (3, 2, 1), (3, 2, 1), (3, 2, 1))
"""(kernel, stride, padding) of ResNet-18's strided layers, in order: conv1, the max-pool, and the
first convolution of layer2, layer3, layer4 (their 1x1 shortcuts give the same size)."""


def trunk_feature_size(pixels: int, stages: int = 4) -> int:
    """Side of the feature map of a trunk of ``stages`` residual stages for an input side of
    ``pixels`` (about pixels / 32 with four, pixels / 16 with three)."""
    for kernel, stride, padding in TRUNK_DOWNSAMPLING[: stages + 1]:
        pixels = (pixels + 2 * padding - kernel) // stride + 1
    return pixels


def min_trunk_input(stages: int) -> int:
    """The smallest (cropped) frame side whose feature map is at least 2 cells wide (33 pixels
    with four stages, 17 with three): on a single cell, spatial softmax gives the same keypoint
    whatever the frame shows."""
    return next(n for n in range(1, 1024) if trunk_feature_size(n, stages) >= 2)


@dataclass(frozen=True)
class ImageEncoderSettings:
    """Geometry and options of one camera's encoder.

    Attributes:
        image_shape: the frames' (channels, height, width) as they reach the policy; channels must be 3.
        resize_shape: (height, width) the frames are resized to first (bilinear, antialiased); None keeps them.
        crop_shape: (height, width) cut out of the (resized) frame; None crops nothing.
        random_crop: crop at a random place while training (always the centre at inference).
        group_norm: replace the trunk's BatchNorm by GroupNorm.
        keypoints: spatial-softmax keypoints (each gives an (x, y) in [-1, 1]).
        trunk_stages: residual stages of ResNet-18 kept, one of :data:`TRUNK_STAGES`.
        tokens: one of :data:`IMAGE_TOKENS`.
    """

    image_shape: tuple[int, int, int]
    resize_shape: tuple[int, int] | None = None
    crop_shape: tuple[int, int] | None = None
    random_crop: bool = True
    group_norm: bool = True
    keypoints: int = 32
    trunk_stages: int = 4
    tokens: str = "keypoints"

    def __post_init__(self) -> None:
        if len(self.image_shape) != 3 or self.image_shape[0] != RGB_CHANNELS or min(self.image_shape) < 1:
            raise ValueError(f"image_shape must be ({RGB_CHANNELS}, height, width), got {tuple(self.image_shape)}")
        size = self.resized_shape
        if self.crop_shape is not None and (
            len(self.crop_shape) != 2 or not 1 <= self.crop_shape[0] <= size[0] or not 1 <= self.crop_shape[1] <= size[1]
        ):
            raise ValueError(
                f"crop_shape {tuple(self.crop_shape)} must fit in the {'resized ' if self.resize_shape else ''}"
                f"frame (height, width) = {size}"
            )
        if self.keypoints < 1:
            raise ValueError(f"keypoints must be >= 1, got {self.keypoints}")
        if self.trunk_stages not in TRUNK_STAGES:
            raise ValueError(f"trunk_stages must be one of {TRUNK_STAGES}, got {self.trunk_stages}")
        if self.tokens not in IMAGE_TOKENS:
            raise ValueError(f"tokens must be one of {IMAGE_TOKENS}, got {self.tokens!r}")
        smallest = min_trunk_input(self.trunk_stages)
        if min(self.trunk_input_shape) < smallest:
            raise ValueError(
                f"the frames reach the image encoder at (height, width) = {self.trunk_input_shape} (after resize "
                f"and crop); both must be >= {smallest} pixels, else the ResNet-18 feature map is a single "
                f"cell and its keypoints cannot move: record larger frames, or resize / crop less"
            )

    @property
    def resized_shape(self) -> tuple[int, int]:
        """(height, width) after the resize (the frame's own when none)."""
        return tuple(self.resize_shape) if self.resize_shape is not None else tuple(self.image_shape[1:])

    @property
    def trunk_input_shape(self) -> tuple[int, int]:
        """(height, width) the trunk reads: the crop's, else the resized frame's."""
        return tuple(self.crop_shape) if self.crop_shape is not None else self.resized_shape

    @property
    def feature_shape(self) -> tuple[int, int, int]:
        """(channels, height, width) of the trunk's feature map."""
        height, width = self.trunk_input_shape
        stages = self.trunk_stages
        return STAGE_CHANNELS[stages - 1], trunk_feature_size(height, stages), trunk_feature_size(width, stages)

    @property
    def tokens_per_frame(self) -> int:
        """Tokens one frame gives: 1 (keypoints), or the feature map's cells."""
        _, height, width = self.feature_shape
        return 1 if self.tokens == "keypoints" else height * width


def _batch_norm_to_group_norm(module: nn.Module) -> nn.Module:
    """``module`` with every ``BatchNorm2d`` inside it replaced, in place, by a ``GroupNorm``
    of :data:`CHANNELS_PER_GROUP` channels per group (the module itself if it is one)."""
    if isinstance(module, nn.BatchNorm2d):
        return nn.GroupNorm(max(module.num_features // CHANNELS_PER_GROUP, 1), module.num_features)
    for name, child in module.named_children():
        setattr(module, name, _batch_norm_to_group_norm(child))
    return module


def resnet18_trunk(group_norm: bool, stages: int = 4) -> nn.Sequential:
    """ResNet-18 up to its residual stage ``stages`` (random weights): (N, 3, H, W) -> (N, 512,
    ~H/32, ~W/32) with all four, (N, 256, ~H/16, ~W/16) with three."""
    resnet = torchvision.models.resnet18(weights=None)
    layers = ("conv1", "bn1", "relu", "maxpool", "layer1", "layer2", "layer3", "layer4")[: 4 + stages]
    trunk = nn.Sequential(*(getattr(resnet, name) for name in layers))
    return _batch_norm_to_group_norm(trunk) if group_norm else trunk


class SpatialSoftmaxKeypoints(nn.Module):
    """(N, C, h, w) feature maps -> (N, K, 2) expected image coordinates of K learned features.

    A 1x1 convolution makes K maps; a softmax over each map's h * w cells weighs a grid of
    coordinates spanning [-1, 1] (x across the width, y down the height), so each keypoint is
    where its feature responds, differentiably (Levine et al., "End-to-End Training of Deep
    Visuomotor Policies").
    """

    def __init__(self, feature_shape: tuple[int, int, int], keypoints: int) -> None:
        super().__init__()
        channels, height, width = feature_shape
        self.maps = nn.Conv2d(channels, keypoints, kernel_size=1)
        ys, xs = torch.meshgrid(torch.linspace(-1.0, 1.0, height), torch.linspace(-1.0, 1.0, width), indexing="ij")
        # Derived from the shape: rebuilt, not saved.
        self.register_buffer("grid", torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=-1), persistent=False)

    def forward(self, features: Tensor) -> Tensor:
        maps = self.maps(features).flatten(start_dim=2)  # (N, K, h * w)
        return torch.softmax(maps, dim=-1) @ self.grid


def random_crops(images: Tensor, size: tuple[int, int], generator: torch.Generator | None = None) -> Tensor:
    """(N, C, H, W) -> (N, C, h, w): a crop of ``size`` at an independent random place per image."""
    count, _, height, width = images.shape
    crop_h, crop_w = size
    top = torch.randint(0, height - crop_h + 1, (count,), device=images.device, generator=generator)
    left = torch.randint(0, width - crop_w + 1, (count,), device=images.device, generator=generator)
    rows = (top[:, None] + torch.arange(crop_h, device=images.device))[:, :, None]  # (N, h, 1)
    cols = (left[:, None] + torch.arange(crop_w, device=images.device))[:, None, :]  # (N, 1, w)
    picked = images.permute(0, 2, 3, 1)[torch.arange(count, device=images.device)[:, None, None], rows, cols]
    return picked.permute(0, 3, 1, 2)  # (N, h, w, C) -> (N, C, h, w)


def centre_crops(images: Tensor, size: tuple[int, int]) -> Tensor:
    """(N, C, H, W) -> (N, C, h, w): the centre crop of ``size`` (the top-left one of an odd margin)."""
    height, width = images.shape[-2:]
    top, left = (height - size[0]) // 2, (width - size[1]) // 2
    return images[..., top : top + size[0], left : left + size[1]]


class ImageEncoder(nn.Module):
    """(..., 3, H, W) frames of one camera -> (..., tokens_per_frame, out_dim) tokens.

    Args:
        settings: the frames' shape, the resize / crop / normalisation options and the kind of tokens.
        out_dim: the token width (the U-Net's conditioning width).

    Raises:
        ValueError: at construction for bad settings; in ``forward`` for frames that are not
            floating point or not ``settings.image_shape`` in their last three axes.
    """

    def __init__(self, settings: ImageEncoderSettings, out_dim: int) -> None:
        super().__init__()
        self.settings = settings
        self.trunk = resnet18_trunk(settings.group_norm, settings.trunk_stages)
        if settings.tokens == "keypoints":
            self.keypoints = SpatialSoftmaxKeypoints(settings.feature_shape, settings.keypoints)
            self.project = nn.Sequential(nn.Linear(2 * settings.keypoints, out_dim), nn.LayerNorm(out_dim))
        else:  # one token per feature-map cell
            self.project = nn.Sequential(nn.Linear(settings.feature_shape[0], out_dim), nn.LayerNorm(out_dim))
        self.out_dim = out_dim

    def prepare(self, images: Tensor) -> Tensor:
        """(N, 3, H, W) -> (N, 3, h, w): resized, then cropped (randomly while training)."""
        settings = self.settings
        if settings.resize_shape is not None:
            images = F.interpolate(images, size=settings.resize_shape, mode="bilinear", align_corners=False, antialias=True)
        if settings.crop_shape is not None and tuple(settings.crop_shape) != tuple(images.shape[-2:]):
            if self.training and settings.random_crop:
                images = random_crops(images, settings.crop_shape)
            else:
                images = centre_crops(images, settings.crop_shape)
        return images

    def forward(self, images: Tensor) -> Tensor:
        expected = tuple(self.settings.image_shape)
        if images.ndim < 4 or tuple(images.shape[-3:]) != expected:
            raise ValueError(f"camera frames must have shape (..., {expected[0]}, {expected[1]}, {expected[2]}), "
                             f"got {tuple(images.shape)}")
        if not images.is_floating_point():
            raise ValueError(f"camera frames must be floating point (LeRobot's [0, 1] channels-first layout), "
                             f"got {images.dtype}; divide uint8 frames by 255")
        leading = images.shape[:-3]
        features = self.trunk(self.prepare(images.reshape(-1, *expected)))  # (N, C, h, w)
        if self.settings.tokens == "keypoints":
            tokens = self.project(self.keypoints(features).flatten(start_dim=1))[:, None]  # (N, 1, D)
        else:
            tokens = self.project(features.flatten(start_dim=2).transpose(1, 2))  # (N, h * w, D)
        return tokens.reshape(*leading, self.settings.tokens_per_frame, self.out_dim)


class CameraEncoders(nn.Module):
    """Frames of several cameras -> each camera's tokens per observation step.

    Args:
        camera_keys: the batch keys of the cameras, in token order (``observation.images.<name>``).
        settings: one :class:`ImageEncoderSettings` per camera, in the same order.
        out_dim: the token width.
        shared: one encoder reads every camera (their settings must then be equal); else one each.

    ``forward`` takes ``{key: (B, T, 3, H, W)}`` and returns ``(B, token_count(T), out_dim)``,
    camera-major: all steps of the first camera (each step's tokens together), then of the next.
    Given ``kept`` (B, cameras) booleans, it encodes only the kept cameras' frames of each sample
    and returns zero tokens for the others (camera dropout without the trunk's cost of a dropped view).
    """

    def __init__(
        self, camera_keys: tuple[str, ...], settings: tuple[ImageEncoderSettings, ...], out_dim: int, shared: bool
    ) -> None:
        super().__init__()
        if not camera_keys or len(camera_keys) != len(settings):
            raise ValueError(f"need one settings per camera and at least one camera, got {camera_keys} and "
                             f"{len(settings)} settings")
        if shared and len(set(settings)) > 1:
            raise ValueError(
                f"one encoder shared by the cameras needs the same frame geometry for all; got "
                f"{ {key: s.image_shape for key, s in zip(camera_keys, settings)} } (resize them to one shape)"
            )
        self.camera_keys = tuple(camera_keys)
        self.shared = shared
        self.encoders = nn.ModuleList(
            [ImageEncoder(settings[0], out_dim)] if shared else [ImageEncoder(s, out_dim) for s in settings]
        )
        self.tokens_per_frame = tuple(s.tokens_per_frame for s in settings)

    def token_count(self, steps: int) -> int:
        """Tokens of ``steps`` observation steps of every camera."""
        return steps * sum(self.tokens_per_frame)

    def forward(self, images: dict[str, Tensor], kept: Tensor | None = None) -> Tensor:
        missing = [key for key in self.camera_keys if key not in images]
        if missing:
            raise ValueError(f"missing camera frames {missing}; the policy reads {list(self.camera_keys)}, "
                             f"got {sorted(images)}")
        frames = [images[key] for key in self.camera_keys]
        batch, steps = frames[0].shape[:2]
        if kept is not None and tuple(kept.shape) != (batch, len(frames)):
            raise ValueError(f"kept must be (batch, cameras) = ({batch}, {len(frames)}), got {tuple(kept.shape)}")
        if self.shared:  # one pass of the trunk over every camera's (kept) frames
            stacked = torch.stack(frames, dim=1).flatten(0, 1)  # (B cameras, T, 3, H, W), camera-major per sample
            rows = None if kept is None else kept.reshape(-1)
            return _encode_rows(self.encoders[0], stacked, rows).reshape(batch, self.token_count(steps), -1)
        return torch.cat([
            _encode_rows(encoder, frame, None if kept is None else kept[:, index]).flatten(1, 2)
            for index, (encoder, frame) in enumerate(zip(self.encoders, frames))
        ], dim=1)


def _encode_rows(encoder: ImageEncoder, frames: Tensor, rows: Tensor | None) -> Tensor:
    """``encoder``'s tokens of ``frames`` (N, ...), zero where ``rows`` (N booleans) is False; only
    the kept rows go through the trunk. With no row kept, the first row is encoded and zeroed, so
    that the encoder's weights still take part in the backward pass (as distributed training needs)."""
    if rows is None:
        return encoder(frames)
    if not bool(rows.any()):
        nothing = encoder(frames[:1]) * 0
        return nothing.expand(frames.shape[0], *nothing.shape[1:])
    read = encoder(frames[rows])
    return read.new_zeros(frames.shape[0], *read.shape[1:]).index_put((rows.nonzero(as_tuple=True)[0],), read)
