"""A strip of frames from one successful and one failed evaluation episode of a run (PNG).

lerobot-eval renders the first episodes of an evaluation to MP4; this picks the first success
and the first failure among them (from ``eval_info.json``) and lays ``--frames`` evenly spaced
frames of each side by side, success on top, so a results page can show what a variant does.

    python examples/video_strips.py outputs/experiment/PushButtonElbow-v0/<run> strip.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import av
import numpy as np
from PIL import Image, ImageDraw


def _frames(video: Path, count: int) -> list[np.ndarray]:
    with av.open(str(video)) as container:
        frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]
    picks = np.linspace(0, len(frames) - 1, count).round().astype(int)
    return [frames[i] for i in picks]


def _row(video: Path | None, count: int, label: str, size: tuple[int, int]) -> np.ndarray:
    if video is None:
        image = Image.new("RGB", (size[0] * count, size[1]), (40, 40, 40))
        ImageDraw.Draw(image).text((8, 8), f"{label}: none among the rendered episodes", fill=(255, 255, 255))
        return np.asarray(image)
    row = Image.fromarray(np.concatenate(_frames(video, count), axis=1))
    ImageDraw.Draw(row).text((8, 8), f"{label}: {video.stem}", fill=(255, 255, 0))
    return np.asarray(row)


def strip(run: Path, output: Path, count: int = 6) -> Path:
    """Write the success / failure strip of ``run`` (a kadp-quickstart output folder) to ``output``."""
    info = json.loads((run / "eval" / "eval_info.json").read_text())
    successes = info["per_task"][0]["metrics"]["successes"]
    videos = {int(Path(p).stem.rsplit("_", 1)[1]): Path(p) for p in info["overall"]["video_paths"]}
    rendered = sorted(videos)
    success = next((videos[i] for i in rendered if successes[i]), None)
    failure = next((videos[i] for i in rendered if not successes[i]), None)
    reference = success or failure
    if reference is None:
        raise ValueError(f"{run} has no rendered evaluation episode")
    height, width = _frames(reference, 1)[0].shape[:2]
    rows = [_row(success, count, "success", (width, height)), _row(failure, count, "failure", (width, height))]
    output.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate(rows, axis=0)).save(output)
    return output


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a kadp-quickstart --output folder (with eval/eval_info.json)")
    parser.add_argument("output", type=Path)
    parser.add_argument("--frames", type=int, default=6)
    args = parser.parse_args()
    print(strip(args.run, args.output, args.frames))


if __name__ == "__main__":
    main()
