"""``kadp-collect``: record scripted-expert demonstrations of a gym_kadp task.

Writes a LeRobotDataset v3 in the layout lerobot-record writes (``observation.state``,
``action``, and ``observation.images.<camera>`` for each of ``--cameras``, video by default),
with ``observation.pointcloud`` unless ``--num-points 0``; successful episodes only. Each
kept episode is committed in one atomic step, so a recording killed at any instant
(SIGKILL included) leaves a dataset LeRobot reads, holding every episode reported as
kept; ``--resume`` completes it. One kadp-collect at a time writes a --root: another is
refused with exit code 2, naming the writer's PID and command. Ends with one JSON line:
episodes kept, attempts, expert success rate, seconds.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path


def _interrupt(signum, frame):  # noqa: ARG001 - signal handler signature
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="kadp-collect", description=__doc__)
    parser.add_argument("--task", default="PickCube-v0")
    parser.add_argument("--episodes", type=int, default=20, help="successful episodes wanted in the dataset")
    parser.add_argument("--root", type=Path, required=True, help="dataset folder (must not exist, or --resume)")
    parser.add_argument("--repo-id", default="local/kadp_demos")
    parser.add_argument("--num-points", type=int, default=1024, help="points per cloud; 0 records no cloud")
    parser.add_argument("--cameras", default="",
                        help="comma-separated cameras whose RGB frames are recorded, e.g. front,wrist (default: none)")
    parser.add_argument("--image-size", type=int, default=None,
                        help="side of the square frames in pixels (default 96: what trains on 2 CPU cores)")
    parser.add_argument("--image-format", choices=["video", "image"], default="video",
                        help="store frames as video (lerobot-record's default) or as image files")
    parser.add_argument("--placement", choices=["demo5", "demo13", "eval25"], default=None,
                        help="PickCube only: the paper's cube placements (episode i at position i)")
    parser.add_argument("--seed-start", type=int, default=0)
    parser.add_argument("--action-noise", type=float, default=0.0, metavar="RAD",
                        help="standard deviation of correlated noise added to the arm targets the expert executes; "
                             "the dataset keeps the expert's own actions, so it shows the way back to the plan from "
                             "states off it (default 0: clean demonstrations)")
    parser.add_argument("--resume", action="store_true", help="continue an existing kadp-collect dataset")
    parser.add_argument("--max-attempts", type=int, default=None)
    parser.add_argument("--push-to-hub", action="store_true", help="upload the dataset to the Hub at the end")
    parser.add_argument("--private", action="store_true")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)

    from lerobot_kadp.data.recording import DEFAULT_IMAGE_SIZE, RecordingError, record

    signal.signal(signal.SIGTERM, _interrupt)
    try:
        summary = record(
            task=args.task, episodes=args.episodes, root=args.root, repo_id=args.repo_id,
            num_points=args.num_points, cameras=tuple(c for c in args.cameras.split(",") if c),
            image_size=args.image_size or DEFAULT_IMAGE_SIZE, video=args.image_format == "video", placement=args.placement,
            seed_start=args.seed_start, resume=args.resume, max_attempts=args.max_attempts,
            progress=not args.no_progress, action_noise=args.action_noise,
        )
    except RecordingError as error:
        print(f"kadp-collect: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"kadp-collect: interrupted; finished episodes are saved in {args.root} "
              "(run again with --resume to continue)", file=sys.stderr)
        return 130
    if args.push_to_hub:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        LeRobotDataset(args.repo_id, root=args.root).push_to_hub(private=args.private)
    print(json.dumps(summary))
    return 0 if summary["complete"] else 1


if __name__ == "__main__":
    sys.exit(main())
