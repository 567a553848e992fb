"""The paper's comparison as a resumable grid of runs: task x variant x training seed.

Each cell is one ``kadp-quickstart`` run with the task's recipe: the task's demonstrations
are recorded once (``<output>/<task>/data``) and shared by every variant and seed, then the
real ``lerobot-train`` and ``lerobot-eval`` run in a subprocess. A finished cell leaves
``<output>/results/<task>__<variant>__seed<N>.json`` (with the commit, seeds, recipe,
figures and wall time) and is skipped by later invocations; an interrupted cell has no
such file and runs again, its recorded demonstrations kept (kadp-collect writes them
durably) and its training continued from its last checkpoint (kadp-quickstart's
``--resume-training``; a checkpoint is saved at least every ``CHECKPOINT_EVERY_STEPS``).
A cell whose run finished while the grid itself was killed before writing its result is
not run again: its launch file (``<output>/<task>/<cell>.launch.json``)
names the command, and its finished result is adopted. After every cell the report
(``<output>/results.md`` and PNG charts) is rendered again from all result files, so
whatever has finished is always tabulated. Every file the grid writes is replaced
atomically (a temporary beside it, then ``os.replace``), so none is ever half-written.
Several grids may run in one output folder at once (one per core, say): each cell is run by
one process at a time (it holds ``<output>/<task>/<cell>.lock`` while it runs), a grid leaves a
cell that another live grid runs to that grid, and reports are rendered one at a time
(``<output>/results.md.lock``). Cells of one task share its recording: a cell that finds another
recording it waits for that recording, then uses it.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from lerobot_kadp.data.safe_files import (
    WriterBusyError,
    WriterLock,
    replace_atomically,
    write_text_atomically,
)
from lerobot_kadp.experiments.recipes import (
    CAMERA_VARIANTS,
    PAPER_REAL_ROBOT,
    RECIPES,
    VARIANTS,
    recorded_cameras,
    variant_flags,
    variant_slug,
)
from lerobot_kadp.experiments.training_checkpoints import resumable_checkpoint

RETRAIN_FLAGS = ("--reuse-training", "--resume-training", "--overwrite-training")
"""The cell command's flags that only say whether to train again; the run is the same either way."""


@dataclass(frozen=True)
class Cell:
    """One run of the grid."""

    task: str
    variant: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.task}__{variant_slug(self.variant)}__seed{self.seed}"


def grid(tasks: Iterable[str], variants: Iterable[str], seeds: Iterable[int]) -> list[Cell]:
    """Every cell, task-major; ValueError names an unknown task or variant before anything runs."""
    tasks, variants, seeds = list(tasks), list(variants), list(seeds)
    unknown_tasks = [t for t in tasks if t not in RECIPES]
    if unknown_tasks:
        raise ValueError(f"unknown tasks {unknown_tasks}; known: {sorted(RECIPES)}")
    unknown_variants = [v for v in variants if v not in VARIANTS]
    if unknown_variants:
        raise ValueError(f"unknown variants {unknown_variants}; known: {list(VARIANTS)}")
    return [Cell(t, v, s) for t in tasks for v in variants for s in seeds]


def result_path(output: Path, cell: Cell) -> Path:
    return output / "results" / f"{cell.name}.json"


def project_commit() -> str | None:
    """The checked-out commit of the project, when it runs from a git checkout."""
    try:
        done = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, cwd=Path(__file__).parent
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() or None if done.returncode == 0 else None


def training_finished(output: Path, cell: Cell) -> bool:
    """Whether the cell's folder holds a training run that reached its last step."""
    checkpoint = resumable_checkpoint(output / cell.task / cell.name / "train")
    return checkpoint is not None and checkpoint.finished


def data_folder(output: Path, cell: Cell) -> Path:
    """The cell's demonstrations: one recording per task shared by its cells, the camera
    variants' with :func:`recorded_cameras` beside the cloud (the same episodes: same seeds and expert)."""
    return output / cell.task / ("data_cameras" if cell.variant in CAMERA_VARIANTS else "data")


def quickstart_command(
    output: Path, cell: Cell, overrides: dict[str, int | float], reuse_training: bool = False
) -> list[str]:
    """The kadp-quickstart command line of one cell (``overrides``: recipe fields, e.g. steps).

    ``reuse_training``: evaluate the cell's finished training run again rather than train anew
    (an evaluation that was interrupted); a cell without a finished run trains (or resumes) as usual.
    Otherwise a training run the cell's earlier launch left in its folder is continued from its
    last checkpoint when it was launched with the same lerobot-train command, else replaced.
    """
    flags = {"steps": "--steps", "episodes": "--episodes", "eval_episodes": "--eval-episodes",
             "batch_size": "--batch-size", "action_noise": "--action-noise"}
    reuse = reuse_training and training_finished(output, cell)
    command = [
        str(Path(sys.executable).parent / "kadp-quickstart"), "--task", cell.task, "--seed", str(cell.seed),
        "--data", str(data_folder(output, cell)), "--output", str(output / cell.task / cell.name),
        *(["--reuse-training"] if reuse else ["--resume-training", "--overwrite-training"]),
    ]
    if cell.variant in CAMERA_VARIANTS:
        command += ["--cameras", ",".join(recorded_cameras(cell.task))]
    for name, value in overrides.items():
        command += [flags[name], str(value)]
    return command + [f"--policy-arg={flag}" for flag in variant_flags(cell.variant, cell.task)]


def quickstart_result_path(output: Path, cell: Cell) -> Path:
    """Where a cell's kadp-quickstart run writes its result, at its very end."""
    return output / cell.task / cell.name / "result.json"


def launch_path(output: Path, cell: Cell) -> Path:
    """The cell's launch file: the command, commit and process group of its unfinished launch."""
    return output / cell.task / f"{cell.name}.launch.json"


class CellStillRunningError(RuntimeError):
    """An earlier launch of the cell (by a grid that was killed) still runs; the message names its process group."""


def _same_run(command: list[str]) -> list[str]:
    """``command`` by program name and without the retrain flags: equal for the same cell run."""
    return [Path(command[0]).name, *(arg for arg in command[1:] if arg not in RETRAIN_FLAGS)]


def _group_alive(group: int) -> bool:
    """Whether any process of process group ``group`` still runs."""
    try:
        os.killpg(group, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def finished_launch(output: Path, cell: Cell, command: list[str]) -> tuple[dict, dict] | None:
    """(launch, kadp-quickstart result) of the cell's last launch, if it ran ``command`` and finished.

    The result file is removed before every launch, so one that exists (and parses: the
    run writes it last) came from the launch the launch file describes. None when there is
    no such launch, it ran another command, or it did not finish.
    """
    try:
        launch = json.loads(launch_path(output, cell).read_text())
        result = json.loads(quickstart_result_path(output, cell).read_text())
    except (OSError, ValueError):
        return None
    return (launch, result) if _same_run(launch["command"]) == _same_run(command) else None


def _launch(output: Path, cell: Cell, command: list[str]) -> tuple[dict, dict]:
    """Run the cell's kadp-quickstart to its end in its own process group; (launch, its result).

    The group is stopped with the grid when the grid is interrupted (Ctrl-C, SIGTERM); a
    grid killed outright leaves it running, and its launch file tells the next grid so.

    Raises:
        CellStillRunningError: the cell's earlier launch still runs.
        RuntimeError: the run failed (its log named).
    """
    previous = launch_path(output, cell)
    try:
        group = json.loads(previous.read_text()).get("process_group")
    except (OSError, ValueError):
        group = None
    if group is not None and _group_alive(group):
        raise CellStillRunningError(
            f"{cell.name} is still running from an earlier kadp-experiment (process group {group}); wait for it to "
            f"finish (its result is then adopted) or stop it with `kill -- -{group}`, then run again "
            f"(if no such run exists, delete {previous})"
        )
    quickstart_result_path(output, cell).unlink(missing_ok=True)  # any result from now on is this launch's
    log = output / cell.task / f"{cell.name}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    launch = {"command": ["kadp-quickstart", *command[1:]],  # by name: the result does not depend on the install
              "commit": project_commit()}  # what the run starts from (an editable install picks up later edits too)
    started = time.perf_counter()
    with log.open("a") as handle:
        handle.write(f"== launch at {time.strftime('%Y-%m-%d %H:%M:%S')}: {' '.join(command)}\n")
        handle.flush()
        process = subprocess.Popen(command, stdout=handle, stderr=subprocess.STDOUT, text=True,
                                   start_new_session=True)
        try:
            write_text_atomically(previous, json.dumps({**launch, "process_group": process.pid}, indent=2))
            returncode = process.wait()
        except BaseException:
            with contextlib.suppress(ProcessLookupError):  # the whole group: lerobot-train and its workers too
                os.killpg(process.pid, signal.SIGTERM)
            process.wait()
            raise
    if returncode != 0:
        raise RuntimeError(f"{cell.name} failed (exit {returncode}); see {log}")
    result = json.loads(quickstart_result_path(output, cell).read_text())
    return {**launch, "wall_minutes": round((time.perf_counter() - started) / 60, 1)}, result


def run_cell(output: Path, cell: Cell, overrides: dict[str, int | float], reuse_training: bool = False) -> dict:
    """Run one cell through kadp-quickstart and write its result file; returns the result.

    A launch of the same command that finished without its result file being written (the
    grid was killed in between) is adopted instead of run again. The result's ``wall_minutes``
    count the training minutes of earlier launches that this one resumed.

    Raises:
        CellStillRunningError: the cell's earlier launch still runs.
        RuntimeError: the run failed.
    """
    command = quickstart_command(output, cell, overrides, reuse_training)
    finished = finished_launch(output, cell, command)
    if finished is None:
        launch, result = _launch(output, cell, command)
    else:
        launch, result = finished
        tqdm.write(f"   {cell.name}: adopting the finished run of an earlier kadp-experiment")
    wall_minutes = launch.get("wall_minutes", result.get("minutes"))
    if wall_minutes is not None and result.get("earlier_training_minutes"):  # a training resumed across launches
        wall_minutes = round(wall_minutes + result["earlier_training_minutes"], 1)
    result.update(
        variant=cell.variant, experiment_task=cell.task, commit=launch["commit"], command=launch["command"],
        wall_minutes=wall_minutes,
    )
    write_text_atomically(result_path(output, cell), json.dumps(result, indent=2))
    launch_path(output, cell).unlink(missing_ok=True)  # consumed: a later rerun of the cell launches anew
    return result


def cell_lock(output: Path, cell: Cell) -> WriterLock:
    """The lock a grid holds while it runs ``cell``: ``<output>/<task>/<cell>.lock``."""
    return WriterLock(output / cell.task / cell.name)


def run_grid(
    output: Path, cells: list[Cell], overrides: dict[str, int | float], progress: bool = True,
    reuse_training: bool = False,
) -> list[Cell]:
    """Run every unfinished cell in order, rendering the report after each; returns the cells
    left to other grids (unfinished cells that another live process was running).

    Raises:
        CellStillRunningError, RuntimeError: see :func:`run_cell`.
    """
    todo = [cell for cell in cells if not result_path(output, cell).is_file()]
    print(f"{len(cells) - len(todo)} of {len(cells)} runs already finished; {len(todo)} to go", flush=True)
    elsewhere = []
    for cell in tqdm(todo, desc="runs", unit="run", disable=not progress):
        try:
            lock = cell_lock(output, cell).acquire()
        except WriterBusyError as busy:
            tqdm.write(f"== {cell.name}: run by PID {busy.pid} ({busy.command or 'command unknown'}); left to it")
            elsewhere.append(cell)
            continue
        try:
            if result_path(output, cell).is_file():  # another grid finished it since this one started
                continue
            tqdm.write(f"== {cell.name}: {' '.join(quickstart_command(output, cell, overrides, reuse_training))}")
            result = run_cell(output, cell, overrides, reuse_training)
            tqdm.write(f"   {cell.name}: {result['success_rate_percent']:.0f}% in {result['wall_minutes']} min")
        finally:
            lock.release()
        write_report(output)
    return elsewhere


def load_results(output: Path) -> list[dict]:
    return [json.loads(path.read_text()) for path in sorted((output / "results").glob("*.json"))]


def seed_spread(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation over a cell's training seeds (0 for one seed).

    The table and the chart both quote this, so their spreads agree.
    """
    return statistics.mean(values), (statistics.stdev(values) if len(values) > 1 else 0.0)


def _mean_std(values: list[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.0f}"
    mean, spread = seed_spread(values)
    return f"{mean:.0f} ± {spread:.0f}"


def _chunk_metric(runs: list[dict], name: str) -> list[float]:
    """One chunk metric of every run that logged it (older runs and joint-space ones may not)."""
    return [m[name] for r in runs if (m := r.get("chunk_metrics") or {}) and m.get(name) is not None]


def _mean_or_dash(values: list[float]) -> str:
    return f"{statistics.mean(values):.3g}" if values else "-"


def results_table(results: list[dict]) -> str:
    """Markdown: one row per task and variant, success mean ± std over training seeds, the paper beside.

    Two IK errors, because the paper's ablation turns on their difference: *commanded* is the
    mean per-node distance between the nodes a chunk commands and FK of the joints the IK found
    for them (the paper's "IK error": near zero with kinematic constraints, whose nodes are
    FK of joints by construction); *prediction* is the same for the network's raw last
    prediction, which is what the constraints correct.
    """
    lines = [
        "| task | variant | success % (mean ± std) | seeds | per seed | eval episodes | IK error mm (commanded) "
        "| IK error mm (prediction) | episodes with arm-scene contact | chunk s | train samples/s "
        "| paper (real robot) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    by_cell: dict[tuple[str, str], list[dict]] = {}
    for result in results:
        by_cell.setdefault((result["experiment_task"], result["variant"]), []).append(result)
    order = {name: i for i, name in enumerate(VARIANTS)}
    for (task, variant), runs in sorted(by_cell.items(), key=lambda item: (item[0][0], order.get(item[0][1], 99))):
        runs.sort(key=lambda r: r["train_seed"])
        success = [float(r["success_rate_percent"]) for r in runs]
        commanded = _chunk_metric(runs, "command_ik_error_mm_mean")
        predicted = _chunk_metric(runs, "prediction_ik_error_mm_mean")
        chunk = [m["inference_s_per_chunk_median"] for r in runs if (m := r.get("chunk_metrics") or {})]
        speed = [r["training_samples_per_s"] for r in runs if r.get("training_samples_per_s")]
        contacts = [c for r in runs if (c := r.get("contacts"))]
        touched = (f"{sum(c['episodes_with_arm_contact'] for c in contacts)}/{sum(c['episodes'] for c in contacts)}"
                   if contacts else "-")
        paper = PAPER_REAL_ROBOT.get(task, {}).get(variant)
        lines.append(
            f"| {task} | {variant} | {_mean_std(success)} | {len(runs)} | "
            f"{', '.join(f'{s:.0f}' for s in success)} | {runs[0]['eval_episodes']} | "
            f"{_mean_or_dash(commanded)} | {_mean_or_dash(predicted)} | {touched} | "
            f"{f'{statistics.median(chunk):.3f}' if chunk else '-'} | "
            f"{f'{statistics.median(speed):.0f}' if speed else '-'} | "
            f"{f'{paper[0]}/{paper[1]}' if paper else '-'} |"
        )
    return "\n".join(lines) + "\n"


REPORT_NAME = "results.md"
"""The grid's report, in its output folder, beside its charts."""


def _say_report_busy(busy: WriterBusyError) -> None:
    print(f"waiting for PID {busy.pid} ({busy.command or 'command unknown'}) to finish writing the report",
          file=sys.stderr, flush=True)


def write_report(output: Path) -> Path:
    """Render ``results.md`` (and a success chart) from every finished run; one process at a
    time (``<output>/results.md.lock``: a second waits for the first, saying so)."""
    with WriterLock(output / REPORT_NAME, on_busy=_say_report_busy):
        return _write_report(output)


def _write_report(output: Path) -> Path:
    """:func:`write_report`'s work, done while holding the report's lock."""
    results = load_results(output)
    text = (
        "# KADP and the paper's baselines on gym_kadp\n\n"
        "Success on evaluation seeds from 1000 on (no demonstration used them), one row per task and\n"
        "variant, mean ± sample standard deviation over training seeds; the paper's real-robot\n"
        "figure (Table II) beside.\n\n"
        + results_table(results)
    )
    chart = _success_chart(output, results)
    if chart is not None:
        text += f"\n![success per task and variant]({chart.name})\n"
    for task, heatmap in _placement_heatmaps(output, results).items():
        text += (f"\n{task}: success over the 25 evaluation positions (mean over seeds, bicubic between them "
                 f"as in the paper's figure; crosses: demonstrated positions)\n\n![{task}]({heatmap.name})\n")
    strips = sorted((output / "strips").glob("*.png"))
    if strips:
        text += "\nOne successful and one failed evaluation episode per run (`kadp-experiment publish`):\n\n"
        text += "".join(f"- [{strip.stem}](strips/{strip.name})\n" for strip in strips)
    return write_text_atomically(output / REPORT_NAME, text)


def _placement_heatmaps(output: Path, results: list[dict]) -> dict[str, Path]:
    """The paper's spatial-generalisation heatmaps: one PNG per placement-protocol task, a panel per variant.

    Evaluation episode i has seed 1000 + i and so cube position (1000 + i) mod 25 = i mod 25
    of the 5 x 5 grid; each position's success is averaged over episodes and training seeds.
    """
    from gym_kadp.tasks.pick_cube import paper_placements

    heatmaps = {}
    for task, recipe in RECIPES.items():
        runs = [r for r in results if r["experiment_task"] == task and r.get("episode_successes")]
        if recipe.placement is None or not runs:
            continue
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np

        grid, demos = paper_placements("eval25"), paper_placements(recipe.placement)
        variants = [v for v in VARIANTS if any(r["variant"] == v for r in runs)]
        figure, axes = plt.subplots(1, len(variants), figsize=(3.2 * len(variants), 3.0), squeeze=False)
        for axis, variant in zip(axes[0], variants):
            totals, counts = np.zeros(len(grid)), np.zeros(len(grid))
            for run in (r for r in runs if r["variant"] == variant):
                for episode, success in enumerate(run["episode_successes"]):
                    totals[episode % len(grid)] += float(success)
                    counts[episode % len(grid)] += 1
            rate = np.divide(totals, counts, out=np.full(len(grid), np.nan), where=counts > 0).reshape(5, 5)
            extent = (grid[:, 1].min(), grid[:, 1].max(), grid[:, 0].min(), grid[:, 0].max())
            image = axis.imshow(rate, origin="lower", extent=extent, cmap="coolwarm", vmin=0, vmax=1,
                                interpolation="bicubic")
            axis.scatter(demos[:, 1], demos[:, 0], marker="x", color="black", s=30)
            axis.set_title(f"{variant}: {np.nanmean(rate):.0%}", fontsize=9)
            axis.set_xlabel("y (m)", fontsize=8)
            axis.set_ylabel("x (m)", fontsize=8)
        figure.colorbar(image, ax=axes[0].tolist(), shrink=0.8, label="success")
        path = _save_png(figure, output / f"heatmap_{task}.png", dpi=110, bbox_inches="tight")
        heatmaps[task] = path
    return heatmaps


def _success_chart(output: Path, results: list[dict]) -> Path | None:
    """A bar chart of mean success per task and variant (PNG), with the seeds' sample std as error bars."""
    if not results:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tasks = sorted({r["experiment_task"] for r in results})
    variants = [v for v in VARIANTS if any(r["variant"] == v for r in results)]
    width = 0.8 / len(variants)
    figure, axes = plt.subplots(figsize=(max(6, 1.8 * len(tasks)), 3.5))
    for index, variant in enumerate(variants):
        means, spreads = [], []
        for task in tasks:
            values = [float(r["success_rate_percent"]) for r in results if r["experiment_task"] == task and r["variant"] == variant]
            mean, spread = seed_spread(values) if values else (np.nan, 0.0)
            means.append(mean)
            spreads.append(spread)
        axes.bar(np.arange(len(tasks)) + index * width, means, width, yerr=spreads, label=variant, capsize=2)
    axes.set_xticks(np.arange(len(tasks)) + 0.4 - width / 2, tasks, rotation=15, fontsize=8)
    axes.set_ylabel("success %")
    axes.set_ylim(0, 105)
    axes.legend(fontsize=7)
    figure.tight_layout()
    return _save_png(figure, output / "success.png", dpi=120)


def _save_png(figure, path: Path, **savefig_kwargs) -> Path:
    """Save a matplotlib figure as PNG at ``path`` atomically, then close it; returns ``path``."""
    import matplotlib.pyplot as plt

    try:
        return replace_atomically(path, lambda temporary: figure.savefig(temporary, format="png", **savefig_kwargs))
    finally:
        plt.close(figure)
