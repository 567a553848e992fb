"""A copy of a saved policy whose preprocessor first builds the point cloud from depth images.

lerobot-eval's env hands the policy a point cloud; a robot (``kadp_sim`` or a real arm) hands
it depth images. :func:`add_depth_step` writes a deployable copy of a checkpoint with the
``kadp_depth_to_pointcloud`` step in front of its saved preprocessor, for given cameras;
``kadp-add-depth-step`` is its command line.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.geometry.depth_camera import DepthCameraSpec

PREPROCESSOR_FILE = "policy_preprocessor.json"


def checkpoint_cloud_size(checkpoint: Path) -> int:
    """Points of ``observation.pointcloud`` a saved policy reads, or ValueError saying why not."""
    config_file = checkpoint / "config.json"
    if not (config_file.is_file() and (checkpoint / PREPROCESSOR_FILE).is_file()):
        raise ValueError(
            f"{checkpoint} is not a saved policy: expected config.json and {PREPROCESSOR_FILE} in it "
            "(a training run's checkpoints/<step>/pretrained_model folder)"
        )
    feature = json.loads(config_file.read_text()).get("input_features", {}).get(POINTCLOUD_KEY)
    if not feature:
        raise ValueError(f"the policy in {checkpoint} does not read {POINTCLOUD_KEY}: no depth step is needed")
    return int(feature["shape"][0])


def _link_or_copy(source: str, target: str) -> None:
    """Hard links for the (possibly large) weights where the filesystem allows; the files
    are never written to afterwards (the preprocessor is saved as new files)."""
    try:
        os.link(source, target)
    except OSError:
        shutil.copy2(source, target)


def add_depth_step(
    checkpoint: Path | str,
    output: Path | str,
    cameras: Sequence[DepthCameraSpec],
    max_depth: float,
    crop_low: Sequence[float] | None = None,
    crop_high: Sequence[float] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write ``output``: ``checkpoint`` whose preprocessor first builds the cloud from depth.

    The policy's weights and settings are copied unchanged; the saved preprocessor gets
    ``kadp_depth_to_pointcloud`` for ``cameras`` as its first step (replacing one already
    there), with the policy's own cloud size, cropping to the base-frame box
    ``crop_low .. crop_high`` (metres; both None: no crop) and dropping depths beyond
    ``max_depth`` metres. The original is not modified, so it still evaluates with
    lerobot-eval.

    Raises:
        ValueError: ``checkpoint`` is not a saved point-cloud policy, ``output`` is the
            checkpoint itself, or ``output`` exists and is not empty without ``overwrite``.
    """
    from lerobot.processor import PolicyProcessorPipeline

    # The saved pipeline names KADP's steps: registering them is importing their modules.
    from lerobot_kadp.policy import joint_convention_processor, processor_kadp  # noqa: F401
    from lerobot_kadp.policy.depth_pointcloud import DepthToPointCloudProcessorStep

    checkpoint, output = Path(checkpoint), Path(output)
    num_points = checkpoint_cloud_size(checkpoint)
    if output.resolve() == checkpoint.resolve():
        raise ValueError(f"the output must be a new folder, not the checkpoint itself ({checkpoint})")
    if output.exists() and any(output.iterdir()):
        if not overwrite:
            raise ValueError(f"{output} already exists and is not empty; pass overwrite to replace it")
        shutil.rmtree(output)
    step = DepthToPointCloudProcessorStep(
        cameras=list(cameras), num_points=num_points, max_depth=max_depth,
        crop_low=None if crop_low is None else list(crop_low), crop_high=None if crop_high is None else list(crop_high),
    )
    preprocessor = PolicyProcessorPipeline.from_pretrained(checkpoint, config_filename=PREPROCESSOR_FILE)
    steps = [s for s in preprocessor.steps if not isinstance(s, DepthToPointCloudProcessorStep)]
    preprocessor.steps = [step, *steps]
    output.mkdir(parents=True, exist_ok=True)
    for entry in checkpoint.iterdir():
        if entry.name.startswith(Path(PREPROCESSOR_FILE).stem):
            continue  # written anew below: its step numbering changes
        if entry.is_dir():
            shutil.copytree(entry, output / entry.name, copy_function=_link_or_copy)
        else:
            _link_or_copy(str(entry), str(output / entry.name))
    preprocessor.save_pretrained(output)
    return output
