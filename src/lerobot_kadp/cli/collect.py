"""``kadp-collect``: record scripted-expert demonstrations of a gym_kadp task.

Writes a LeRobotDataset v3 (``observation.state``, ``observation.pointcloud``, ``action``,
optionally ``observation.images.<camera>`` as video) with successful episodes only, and
ends with one JSON line: episodes kept, attempts, expert success rate, seconds.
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
    parser.add_argument("--num-points", type=int, default=1024)
    parser.add_argument("--video", action="store_true", help="also record camera frames as video")
    parser.add_argument("--camera", default="front", help="camera recorded with --video")
    parser.add_argument("--placement", choices=["demo5", "demo13", "eval25"], default=None,
                        help="PickCube only: the paper's cube placements (episode i at position i)")
    parser.add_argument("--seed-start", type=int, default=0)
    parser.add_argument("--resume", action="store_true", help="continue an existing kadp-collect dataset")
    parser.add_argument("--max-attempts", type=int, default=None)
    parser.add_argument("--push-to-hub", action="store_true", help="upload the dataset to the Hub at the end")
    parser.add_argument("--private", action="store_true")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)

    from lerobot_kadp.recording import RecordingError, record

    signal.signal(signal.SIGTERM, _interrupt)
    try:
        summary = record(
            task=args.task, episodes=args.episodes, root=args.root, repo_id=args.repo_id,
            num_points=args.num_points, video=args.video, camera=args.camera, placement=args.placement,
            seed_start=args.seed_start, resume=args.resume, max_attempts=args.max_attempts,
            progress=not args.no_progress,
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
