"""``kadp-add-depth-step`` for a real arm's cameras, through the installed console script."""

from __future__ import annotations

import json

from lerobot.processor import PolicyProcessorPipeline

import lerobot_policy_kadp  # noqa: F401  (registers the steps the saved pipeline names)
from helpers.checkpoints import TINY_CHECKPOINT_POINTS
from helpers.cli import run, run_entry_point, script
from lerobot_kadp.policy.depth_pointcloud import DepthToPointCloudProcessorStep

CAMERA = {
    "key": "observation.images.front_depth", "width": 64, "height": 48, "fx": 40.0, "fy": 40.0,
    "cx": 31.5, "cy": 23.5, "frame": "opencv", "depth_scale": 0.001,
    "base_from_camera": [[0, 0, 1, -0.5], [-1, 0, 0, 0], [0, -1, 0, 0.5], [0, 0, 0, 1]],
}


def test_a_real_arms_calibration_file_gives_a_deployable_copy(tiny_checkpoint, tmp_path):
    cameras = tmp_path / "cameras.json"
    cameras.write_text(json.dumps([CAMERA]))
    output = tmp_path / "real"
    done = run(script("kadp-add-depth-step"), f"--policy_path={tiny_checkpoint}", f"--output_dir={output}",
               f"--cameras_file={cameras}", "--crop_low=[-0.3,-0.9,0.002]", "--crop_high=[1.2,0.9,1.5]",
               "--max_depth=2.0")
    assert done.returncode == 0, done.stderr[-2000:]
    assert "lerobot-rollout" in done.stdout
    step = PolicyProcessorPipeline.from_pretrained(output, config_filename="policy_preprocessor.json").steps[0]
    assert isinstance(step, DepthToPointCloudProcessorStep)
    assert step.num_points == TINY_CHECKPOINT_POINTS and step.max_depth == 2.0
    [camera] = step.cameras
    assert (camera.key, camera.width, camera.fx, camera.depth_scale) == (CAMERA["key"], 64, 40.0, 0.001)


def test_a_real_arm_must_say_where_its_workspace_is(tiny_checkpoint, tmp_path):
    cameras = tmp_path / "cameras.json"
    cameras.write_text(json.dumps([CAMERA]))
    done = run_entry_point("kadp-add-depth-step", f"--policy_path={tiny_checkpoint}", f"--output_dir={tmp_path / 'x'}",
               f"--cameras_file={cameras}")
    assert done.returncode == 2
    assert "--crop_low --crop_high --max_depth" in done.stderr
    assert not (tmp_path / "x").exists()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([{**CAMERA, "fx": -1}]))
    done = run_entry_point("kadp-add-depth-step", f"--policy_path={tiny_checkpoint}", f"--output_dir={tmp_path / 'y'}",
               f"--cameras_file={bad}", "--crop_low=[0,0,0]", "--crop_high=[1,1,1]", "--max_depth=1")
    assert done.returncode == 2 and "focal length fx" in done.stderr
