"""Train KADP and the paper's baselines on the same demonstrations and tabulate success.

Each variant is one ``kadp-quickstart`` run (record once, then lerobot-train and
lerobot-eval per variant) sharing one demonstration folder; the table lists success
rate, per-chunk IK error and inference time. Example (about 10 minutes per variant on
2 CPU cores with the defaults):

    python examples/compare_action_spaces.py --task PushButtonElbow-v0 --output outputs/compare_elbow

Results go to ``<output>/results.json`` and ``<output>/results.md`` as each variant
finishes, so an interrupted comparison keeps what it has.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

VARIANTS: dict[str, list[str]] = {
    "KADP": [],
    "KADP w/o KC": ["--policy.kinematic_constraints=false"],
    "DP3-Joint": ["--policy.action_space=joint"],
    "DP3-EE": ["--policy.action_space=ee"],
    "DP3-ERJ": ["--policy.action_space=erj"],
}


def _table(results: dict[str, dict]) -> str:
    lines = [
        "| variant | success | eval episodes | IK error mm (mean, of the prediction) | chunk s (median) | minutes |",
        "|---|---|---|---|---|---|",
    ]
    for name, result in results.items():
        metrics = result.get("chunk_metrics") or {}
        error = metrics.get("prediction_ik_error_mm_mean")
        lines.append(
            f"| {name} | {result['success_rate_percent']:.0f}% | {result['eval_episodes']} | "
            f"{'-' if error is None else f'{error:.3g}'} | {metrics.get('inference_s_per_chunk_median', float('nan')):.3f} | "
            f"{result['minutes']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="PickCube-v0")
    parser.add_argument("--output", type=Path, default=Path("outputs/compare"))
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=1000, help="lerobot-train's seed, the same for every variant")
    parser.add_argument("--eval-episodes", type=int, default=20)
    args = parser.parse_args(argv)

    quickstart = Path(sys.executable).parent / "kadp-quickstart"
    data = args.output / "data"
    results_path = args.output / "results.json"
    results: dict[str, dict] = json.loads(results_path.read_text()) if results_path.is_file() else {}
    for name in args.variants:
        if name in results:
            print(f"{name}: already done, skipping", flush=True)
            continue
        run_dir = args.output / name.lower().replace(" ", "_").replace("/", "").replace("-", "_")
        command = [
            str(quickstart), "--task", args.task, "--episodes", str(args.episodes), "--steps", str(args.steps),
            "--seed", str(args.seed), "--eval-episodes", str(args.eval_episodes), "--output", str(run_dir), "--data", str(data),
            "--overwrite-training", *[f"--policy-arg={flag}" for flag in VARIANTS[name]],
        ]
        print(f"== {name}: {' '.join(command)}", flush=True)
        subprocess.run(command, check=True)
        results[name] = json.loads((run_dir / "result.json").read_text())
        args.output.mkdir(parents=True, exist_ok=True)
        results_path.write_text(json.dumps(results, indent=2))
        (args.output / "results.md").write_text(f"Task {args.task}, {args.episodes} demos, {args.steps} steps\n\n" + _table(results))
        print(_table(results), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
