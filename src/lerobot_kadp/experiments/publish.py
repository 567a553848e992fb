"""Copy a grid's evidence into the repository's results pages (``docs/results/experiment``).

What is copied: every result JSON, the report (``results.md``) and its charts, and one slim
success / failure strip per finished run (:mod:`lerobot_kadp.experiments.strips`), made
from the run's evaluation videos where the run folder is here. Files are written whole
(temporary file, then rename), so an interrupted publish leaves no half-written page.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from lerobot_kadp.data.safe_files import replace_atomically
from lerobot_kadp.experiments.grid import REPORT_NAME, write_report
from lerobot_kadp.experiments.strips import strip

STRIP_FRAMES = 4


def _copy(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    replace_atomically(target, lambda temporary: shutil.copyfile(source, temporary))


def publish(grid_folder: Path, destination: Path) -> dict[str, int]:
    """Copy ``grid_folder``'s results, report, charts and strips to ``destination``.

    Returns the counts copied (``results``, ``strips``, ``charts``) and runs without a strip
    (``no_run_folder``: results imported from another machine have no videos here).
    """
    write_report(grid_folder)
    counts = {"results": 0, "strips": 0, "charts": 0, "no_run_folder": 0}
    for result in sorted((grid_folder / "results").glob("*.json")):
        _copy(result, destination / "results" / result.name)
        counts["results"] += 1
        name = result.stem
        made = grid_folder / "strips" / f"{name}.png"
        run = grid_folder / name.split("__", 1)[0] / name
        if not made.is_file() and (run / "eval" / "eval_info.json").is_file():
            strip(run, made, STRIP_FRAMES)
        if made.is_file():
            _copy(made, destination / "strips" / made.name)
            counts["strips"] += 1
        else:
            counts["no_run_folder"] += 1
    for chart in [grid_folder / REPORT_NAME, *sorted(grid_folder.glob("*.png"))]:
        _copy(chart, destination / chart.name)
        counts["charts"] += chart.suffix == ".png"
    return counts
