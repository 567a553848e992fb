"""``kadp-experiment``: the paper's comparison on gym_kadp, one resumable grid of real CLI runs.

    kadp-experiment run --tasks PushButtonElbow-v0 --variants KADP DP3-Joint DP3-EE --seeds 1000 1001
    kadp-experiment report
    kadp-experiment publish --dest docs/results/experiment

``run`` records each task's demonstrations once, then trains and evaluates every
task x variant x seed cell with ``kadp-quickstart`` (the real lerobot-train and lerobot-eval),
skipping cells whose result file exists, so running the same command again continues the
grid. ``report`` renders ``results.md`` and a chart from the result files; ``publish`` copies
the result files, the report, its charts and a slim strip of frames per run into the
repository's results pages. Files are
replaced atomically, so a kill at any instant leaves no half-written result, report or
chart. Two ``run`` may share an ``--output`` (one per core, e.g. different variants): a cell
that another live ``run`` is running is left to it, and runs of one task wait for its
recording rather than record it twice.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from lerobot_kadp.experiments.grid import (
    REPORT_NAME,
    CellStillRunningError,
    grid,
    run_grid,
    write_report,
)
from lerobot_kadp.experiments.recipes import RECIPES, VARIANTS


def _interrupt(signum, frame):  # signal handler signature
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="kadp-experiment", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--output", type=Path, default=Path("outputs/experiment"),
                        help="the grid's folder: data, runs, results/*.json, results.md")
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", parents=[common], help="run the unfinished cells of a grid")
    run.add_argument("--tasks", nargs="+", required=True, metavar="TASK", help=f"of {sorted(RECIPES)}")
    run.add_argument("--variants", nargs="+", default=["KADP"], metavar="VARIANT", help=f"of {list(VARIANTS)}")
    run.add_argument("--seeds", nargs="+", type=int, default=[1000, 1001], help="lerobot-train seeds")
    run.add_argument("--steps", type=int, help="override every recipe's training steps")
    run.add_argument("--batch-size", type=int, help="override every recipe's training batch")
    run.add_argument("--episodes", type=int, help="override every recipe's demonstrations")
    run.add_argument("--eval-episodes", type=int, help="override every recipe's evaluation episodes")
    run.add_argument("--action-noise", type=float, metavar="RAD",
                     help="record the grid's demonstrations with noise on the expert's executed arm targets "
                          "(kadp-collect --action-noise)")
    run.add_argument("--no-progress", action="store_true")
    run.add_argument("--reuse-training", action="store_true",
                     help="an unfinished cell whose training run finished is evaluated again, not retrained")
    commands.add_parser("report", parents=[common], help="render results.md and the chart from the finished runs")
    publish = commands.add_parser("publish", parents=[common],
                                  help="copy results, report, charts and strips into the repository's docs")
    publish.add_argument("--dest", type=Path, default=Path("docs/results/experiment"))
    args = parser.parse_args(argv)

    if args.command == "report":
        print(write_report(args.output).read_text())
        return 0
    if args.command == "publish":
        from lerobot_kadp.experiments.publish import publish as publish_grid

        if not (args.output / "results").is_dir():
            parser.error(f"{args.output} holds no results/ folder: not a kadp-experiment grid")
        counts = publish_grid(args.output, args.dest)
        print(f"copied {counts['results']} results, {counts['strips']} strips and {counts['charts']} charts to "
              f"{args.dest} ({counts['no_run_folder']} results without a run folder here, so without a strip)")
        return 0
    try:
        cells = grid(args.tasks, args.variants, args.seeds)
    except ValueError as error:
        parser.error(str(error))
    overrides = {name: getattr(args, name) for name in ("steps", "batch_size", "episodes", "eval_episodes", "action_noise")
                 if getattr(args, name)}
    signal.signal(signal.SIGTERM, _interrupt)  # so that the running cell's processes are stopped too
    try:
        elsewhere = run_grid(args.output, cells, overrides, progress=not args.no_progress,
                             reuse_training=args.reuse_training)
    except CellStillRunningError as error:
        print(f"kadp-experiment: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"kadp-experiment: interrupted; finished runs are kept in {args.output / 'results'} "
              "(run the same command again to continue)", file=sys.stderr)
        return 130
    print(write_report(args.output).read_text())
    if elsewhere:
        print(f"{len(elsewhere)} run(s) left to the other kadp-experiment running them "
              f"({', '.join(cell.name for cell in elsewhere)}): each joins {args.output / REPORT_NAME} when it "
              "finishes", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
