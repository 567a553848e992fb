"""``kadp-add-depth-step``: a copy of a point-cloud checkpoint that deploys on depth cameras.

For ``kadp_sim`` (the cameras come from the robot settings, exactly as lerobot-rollout gets them)::

    kadp-add-depth-step --policy_path=CKPT --output_dir=CKPT_kadp_sim --robot.task=PickCube-v0

For a real arm, the cameras' calibration comes from a JSON file: a list of objects with the
fields of :class:`lerobot_kadp.geometry.depth_camera.DepthCameraSpec` (``key``, ``width``,
``height``, ``fx``, ``fy``, ``cx``, ``cy``, ``base_from_camera``, ``frame``,
``depth_scale``, ``mask_key``), with the workspace box and depth range given explicitly::

    kadp-add-depth-step --policy_path=CKPT --output_dir=CKPT_real --cameras_file=cameras.json \\
        --crop_low="[-0.3,-0.9,0.002]" --crop_high="[1.2,0.9,1.5]" --max_depth=2.0
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_kadp.robots.kadp_sim.config_kadp_sim import KADPSimRobotConfig


@dataclass
class AddDepthStepConfig:
    """Settings of ``kadp-add-depth-step``.

    Attributes:
        policy_path: the saved policy (a ``pretrained_model`` folder).
        output_dir: where the copy with the depth step goes (a new folder).
        robot: the kadp_sim settings the rollout will use (cameras above all), given as
            ``--robot.task=...``, ``--robot.cameras=...`` exactly as to lerobot-rollout;
            ignored with ``cameras_file``.
        cameras_file: a JSON list of depth-camera calibrations of a real arm (see above).
        crop_low / crop_high: the base-frame box the cloud is cropped to (metres); None takes
            kadp_sim's table-top box (a real arm must give its own).
        max_depth: farthest depth kept (metres); None keeps kadp_sim's camera range.
        overwrite: replace ``output_dir`` if it exists.
    """

    policy_path: str = ""
    output_dir: str = ""
    robot: KADPSimRobotConfig = field(default_factory=KADPSimRobotConfig)
    cameras_file: str | None = None
    crop_low: list[float] | None = None
    crop_high: list[float] | None = None
    max_depth: float | None = None
    overwrite: bool = False


def _real_cameras(config: AddDepthStepConfig) -> list:
    from lerobot_kadp.geometry.depth_camera import DepthCameraSpec

    path = Path(config.cameras_file)
    if not path.is_file():
        raise ValueError(f"--cameras_file={path} does not exist")
    entries = json.loads(path.read_text())
    if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
        raise ValueError(f"{path} must hold a non-empty JSON list of camera objects, got {type(entries).__name__}")
    missing = [name for name in ("crop_low", "crop_high", "max_depth") if getattr(config, name) is None]
    if missing:
        raise ValueError(f"a real arm's cameras need their workspace box and range: give --{' --'.join(missing)}")
    return [DepthCameraSpec(**entry) for entry in entries]


def main(args: list[str] | None = None) -> int:
    import draccus

    from lerobot_kadp.policy.depth_checkpoint import add_depth_step
    from lerobot_kadp.robots.kadp_sim.kadp_sim import DEFAULT_CROP_HIGH, DEFAULT_CROP_LOW, add_sim_depth_step

    config = draccus.parse(AddDepthStepConfig, args=args)
    if not config.policy_path or not config.output_dir:
        print("kadp-add-depth-step: error: --policy_path=<pretrained_model folder> and --output_dir=<new folder> "
              "are required", file=sys.stderr)
        return 2
    try:
        if config.cameras_file is not None:
            target = "--robot.type=<your robot>"
            output = add_depth_step(
                config.policy_path, config.output_dir, _real_cameras(config), config.max_depth, config.crop_low,
                config.crop_high, config.overwrite,
            )
        else:
            target = "--robot.type=kadp_sim"
            output = add_sim_depth_step(
                config.policy_path, config.output_dir, config.robot,
                DEFAULT_CROP_LOW if config.crop_low is None else config.crop_low,
                DEFAULT_CROP_HIGH if config.crop_high is None else config.crop_high,
                config.max_depth, config.overwrite,
            )
    except (ValueError, TypeError) as error:
        print(f"kadp-add-depth-step: error: {error}", file=sys.stderr)
        return 2
    print(f"wrote {output}: run it with lerobot-rollout {target} --policy.path={output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
