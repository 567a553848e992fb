"""A strip of frames from one successful and one failed evaluation episode of a run (PNG).

lerobot-eval renders the first episodes of an evaluation to MP4; this picks the first success
and the first failure among them (from ``eval_info.json``) and lays ``count`` evenly spaced
frames of each side by side, success on top, so a results page can show what a variant does.
The strip is saved slim (frames at most :data:`STRIP_FRAME_WIDTH` pixels wide, a palette of
:data:`STRIP_COLOURS` colours): a results page shows dozens of them.

    kadp-experiment publish --output outputs/experiment   # makes one per finished run
"""

from __future__ import annotations

import json
from pathlib import Path

import av
import numpy as np
from PIL import Image, ImageDraw

from lerobot_kadp.data.safe_files import replace_atomically
from lerobot_kadp.experiments.evaluation_progress import rendered_episodes

STRIP_FRAME_WIDTH = 128
STRIP_COLOURS = 96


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
    videos = rendered_episodes(info)
    rendered = sorted(videos)
    success = next((videos[i] for i in rendered if successes[i]), None)
    failure = next((videos[i] for i in rendered if not successes[i]), None)
    reference = success or failure
    if reference is None:
        raise ValueError(f"{run} has no rendered evaluation episode")
    height, width = _frames(reference, 1)[0].shape[:2]
    rows = [_row(success, count, "success", (width, height)), _row(failure, count, "failure", (width, height))]
    return save_slim_png(Image.fromarray(np.concatenate(rows, axis=0)), output, frame_width=width)


def save_slim_png(image: Image.Image, output: Path, frame_width: int | None = None) -> Path:
    """Save ``image`` to ``output`` shrunk so each frame (``frame_width`` pixels wide in it; None:
    the whole image is one frame) is at most :data:`STRIP_FRAME_WIDTH` wide, with a palette."""
    frame_width = frame_width or image.width
    scale = min(1.0, STRIP_FRAME_WIDTH / frame_width)
    if scale < 1.0:
        image = image.resize((round(image.width * scale), round(image.height * scale)), Image.LANCZOS)
    output.parent.mkdir(parents=True, exist_ok=True)
    slim = image.convert("RGB").quantize(colors=STRIP_COLOURS, method=Image.Quantize.MEDIANCUT)
    return replace_atomically(output, lambda temporary: slim.save(temporary, format="PNG", optimize=True))
