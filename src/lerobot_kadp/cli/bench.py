"""``kadp-bench``: benchmark commands that print a table, or JSON with ``--json``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lerobot_kadp.kinematics.registry import known_node_sets, known_robots


def _add_kinematics_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("kinematics", help="FK throughput, IK latency, accuracy and safety")
    parser.add_argument("--robot", default="panda", choices=known_robots())
    parser.add_argument("--nodes", default="node8")
    parser.add_argument("--samples", type=int, default=300, help="targets for the single-solve figures")
    parser.add_argument("--chunks", type=int, default=50, help="16-frame chunks to time")
    parser.add_argument("--safety-targets", type=int, default=10_000)
    parser.add_argument("--fk-batch", type=int, default=4096)
    parser.add_argument("--ik-mlp", type=Path, default=None, help="evaluate this IK-MLP file instead of training one")
    parser.add_argument("--ik-mlp-steps", type=int, default=3000, help="training steps when no --ik-mlp is given")


def _add_env_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("env", help="control steps/s per task vs. the bare physics rate")
    parser.add_argument("--tasks", nargs="*", default=None, help="default: every registered task")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--num-points", type=int, default=1024)
    parser.add_argument("--cameras", nargs="+", default=None,
                        help="depth cameras (default: each task's own: 5 on our tasks, 3 in the kitchen)")
    parser.add_argument("--resolution", type=int, nargs=2, default=None, metavar=("WIDTH", "HEIGHT"),
                        help="rays per camera (default: each task's own: 96x96 ours, 64x64 kitchen)")


def _add_experts_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("experts", help="scripted-expert success rate per task")
    parser.add_argument("--tasks", nargs="*", default=None, help="default: every registered task")
    parser.add_argument("--seeds", type=int, default=100, help="seeds 0..N-1")
    parser.add_argument("--resolution", type=int, nargs=2, default=[16, 16], metavar=("WIDTH", "HEIGHT"),
                        help="point-cloud resolution (physics and success do not depend on it)")
    parser.add_argument("--no-progress", action="store_true")


def _add_policy_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "policy", help="KADP train step and chunk latency vs. LeRobot's diffusion policy, same data"
    )
    parser.add_argument("--variants", nargs="+", default=None,
                        help="default: every KADP variant and the diffusion reference")
    parser.add_argument("--batch-size", type=int, default=16, help="training batch size")
    parser.add_argument("--steps", type=int, default=20, help="timed training steps per variant")
    parser.add_argument("--chunks", type=int, default=20, help="timed action chunks (batch 1) per variant")
    parser.add_argument("--chunk-batch-sizes", type=int, nargs="*", default=[1, 4, 8],
                        help="also time KADP's chunk for this many envs at once (none: skip)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed training steps and chunks first")
    parser.add_argument("--frames", type=int, default=48, help="frames of expert data (or of the dataset) to use")
    parser.add_argument("--num-points", type=int, default=1024, help="point-cloud size of the env data")
    parser.add_argument("--env-state-points", type=int, default=64,
                        help="points of the cloud the diffusion reference reads, flattened, as its environment state")
    parser.add_argument("--task", default="PickCube-v0", help="task whose scripted expert makes the data")
    parser.add_argument("--dataset-repo-id", default=None, help="read a recorded LeRobotDataset instead of the env")
    parser.add_argument("--dataset-root", default=None, help="local folder of --dataset-repo-id")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--kadp-checkpoint", default=None, metavar="PRETRAINED_MODEL",
                        help="also time this trained KADP policy (a pretrained_model folder) as 'kadp_trained'")


def _add_data_loading_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "data-loading", help="lerobot-train's per-sample read and KADP's preprocessing vs. one update, same run"
    )
    parser.add_argument("--dataset-root", required=True, help="local folder of a recorded dataset (kadp-collect's)")
    parser.add_argument("--dataset-repo-id", default=None, help="its repo id (default: local/<folder name>)")
    parser.add_argument("--samples", type=int, default=200, help="timed samples per reader")
    parser.add_argument("--batch-size", type=int, default=16, help="training batch size")
    parser.add_argument("--steps", type=int, default=10, help="timed training steps")
    parser.add_argument("--warmup", type=int, default=2, help="untimed reads and steps first")
    parser.add_argument("--robot", default=None, choices=known_robots(),
                        help="the policy's arm (default: the one the dataset names, as lerobot-train takes it)")
    parser.add_argument("--seed", type=int, default=0)


def _add_rtc_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "rtc", help="success, smoothness and time to finish on kadp_sim: sync vs RTC at injected inference delays"
    )
    parser.add_argument("--checkpoint", required=True, metavar="PRETRAINED_MODEL",
                        help="a saved KADP policy folder (.../checkpoints/last/pretrained_model)")
    parser.add_argument("--task", default="PickCube-v0", help="the kadp_sim task")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per mode and delay (the same seeds each)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument("--episode-steps", type=int, default=None, help="step limit of an episode (default: the task's)")
    parser.add_argument("--delays", type=int, nargs="+", default=None, help="injected inference delays, control periods "
                        "(default: 0 1 2 3)")
    parser.add_argument("--modes", nargs="+", default=None, choices=["sync", "rtc"], help="default: both")
    parser.add_argument("--execution-horizon", type=int, default=None,
                        help="RTC leftover length (default: LeRobot's --inference.rtc.execution_horizon default)")


def _add_rollout_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "rollout", help="a trained policy's control step in lerobot-eval's loop, per part: encoder, denoiser, IK, ..."
    )
    parser.add_argument("--checkpoint", required=True, metavar="PRETRAINED_MODEL",
                        help="a saved KADP policy folder (.../checkpoints/last/pretrained_model)")
    parser.add_argument("--task", default=None, help="the gym_kadp task (default: the one it was trained beside)")
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 8], help="envs stepped at once")
    parser.add_argument("--inference-steps", type=int, nargs="+", default=None,
                        help="DDIM steps to time (default: the checkpoint's num_inference_steps)")
    parser.add_argument("--chunks", type=int, default=20, help="timed chunks per row")
    parser.add_argument("--warmup", type=int, default=2, help="untimed chunks first (the first traces the network)")
    parser.add_argument("--seed", type=int, default=1000, help="first env seed")


def _add_recording_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "recording", help="kadp-collect's durable episode write vs. LeRobot's writer, seconds per episode"
    )
    parser.add_argument("--task", default="PickCube-v0")
    parser.add_argument("--episodes", type=int, default=3, help="expert episodes each writer writes")
    parser.add_argument("--num-points", type=int, default=128, help="points per cloud")
    parser.add_argument("--cameras", default="front,wrist", help="comma-separated cameras recorded as video")
    parser.add_argument("--image-size", type=int, default=96, help="side of the square camera frames, pixels")
    parser.add_argument("--seed", type=int, default=0, help="first expert seed")


def _checked_tasks(parser: argparse.ArgumentParser, tasks: list[str] | None) -> list[str]:
    from gym_kadp import TASKS

    tasks = tasks or sorted(TASKS)
    unknown = sorted(set(tasks) - set(TASKS))
    if unknown:
        parser.error(f"unknown tasks {unknown}; known: {sorted(TASKS)}")
    return tasks


def _run_kinematics(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, str]:
    """``kadp-bench kinematics``: (figures, table); bad options end in ``parser.error`` before any work."""
    if args.nodes not in known_node_sets(args.robot):
        parser.error(f"unknown node set {args.nodes!r}; known: {known_node_sets(args.robot)}")
    from lerobot_kadp.benchmarks.kinematics import format_kinematics_table, run_kinematics_benchmark

    figures = run_kinematics_benchmark(
        robot_name=args.robot,
        nodes=args.nodes,
        samples=args.samples,
        chunks=args.chunks,
        safety_targets=args.safety_targets,
        fk_batch=args.fk_batch,
        ik_mlp_path=args.ik_mlp,
        ik_mlp_steps=args.ik_mlp_steps,
    )
    return figures, format_kinematics_table(figures)


def _run_env(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, str]:
    """``kadp-bench env``: (figures, table); bad options end in ``parser.error`` before any work."""
    from lerobot_kadp.benchmarks.env import format_env_table, run_env_benchmark

    tasks = _checked_tasks(parser, args.tasks)
    env_kwargs: dict = {"num_points": args.num_points}
    if args.cameras is not None:
        env_kwargs["pointcloud_cameras"] = tuple(args.cameras)
    if args.resolution is not None:
        env_kwargs["pointcloud_resolution"] = tuple(args.resolution)
    figures = run_env_benchmark(tasks, args.steps, env_kwargs)
    return figures, format_env_table(figures)


def _run_experts(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, str]:
    """``kadp-bench experts``: (figures, table); bad options end in ``parser.error`` before any work."""
    from lerobot_kadp.benchmarks.experts import format_expert_table, run_expert_benchmark

    tasks = _checked_tasks(parser, args.tasks)
    env_kwargs = {"pointcloud_resolution": tuple(args.resolution), "num_points": 256}
    figures = run_expert_benchmark(tasks, range(args.seeds), env_kwargs, progress=not args.no_progress)
    return figures, format_expert_table(figures)


def _run_policy(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, str]:
    """``kadp-bench policy``: (figures, table); bad options end in ``parser.error`` before any work."""
    from lerobot_kadp.benchmarks.policy import format_policy_table, run_policy_benchmark
    from lerobot_kadp.benchmarks.policy_variants import known_variants, missing_checkpoint_files

    variants = args.variants or known_variants()
    unknown = sorted(set(variants) - set(known_variants()))
    if unknown:
        parser.error(f"unknown variants {unknown}; known: {known_variants()}")
    if args.dataset_repo_id is None:
        _checked_tasks(parser, [args.task])
    for name in ("batch_size", "steps", "chunks", "frames", "num_points", "env_state_points"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")
    missing = [] if args.kadp_checkpoint is None else missing_checkpoint_files(args.kadp_checkpoint)
    if missing:
        parser.error(f"--kadp-checkpoint {args.kadp_checkpoint} lacks {missing}; "
                     "expected a saved KADP policy folder (.../checkpoints/last/pretrained_model)")
    figures = run_policy_benchmark(
        variants,
        batch_size=args.batch_size,
        steps=args.steps,
        chunks=args.chunks,
        warmup=args.warmup,
        frames=args.frames,
        num_points=args.num_points,
        env_state_points=args.env_state_points,
        task=args.task,
        dataset_repo_id=args.dataset_repo_id,
        dataset_root=args.dataset_root,
        seed=args.seed,
        chunk_batch_sizes=tuple(args.chunk_batch_sizes),
        kadp_checkpoint=args.kadp_checkpoint,
    )
    return figures, format_policy_table(figures)


def _run_data_loading(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, str]:
    """``kadp-bench data-loading``: (figures, table); bad options end in ``parser.error`` before any work."""
    from lerobot_kadp.benchmarks.data_loading import format_data_loading_table, run_data_loading_benchmark

    root = Path(args.dataset_root)
    if not (root / "meta" / "info.json").is_file():
        parser.error(f"--dataset-root {root} is not a LeRobot dataset: expected {root / 'meta' / 'info.json'}")
    for name in ("samples", "batch_size", "steps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")
    figures = run_data_loading_benchmark(
        args.dataset_repo_id or f"local/{root.name}", str(root), samples=args.samples,
        batch_size=args.batch_size, steps=args.steps, warmup=args.warmup, seed=args.seed, robot=args.robot,
    )
    return figures, format_data_loading_table(figures)


def _run_rtc(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, str]:
    """``kadp-bench rtc``: (figures, table); bad options end in ``parser.error`` before any work."""
    from lerobot_kadp.benchmarks.policy_variants import missing_checkpoint_files
    from lerobot_kadp.benchmarks.rtc import (
        DEFAULT_DELAYS,
        MODES,
        delay_problem,
        format_rtc_table,
        run_rtc_benchmark,
    )

    _checked_tasks(parser, [args.task])
    missing = missing_checkpoint_files(args.checkpoint)
    if missing:
        parser.error(f"--checkpoint {args.checkpoint} lacks {missing}; "
                     "expected a saved KADP policy folder (.../checkpoints/last/pretrained_model)")
    if args.episodes < 1 or (args.episode_steps is not None and args.episode_steps < 1):
        parser.error("--episodes and --episode-steps must be >= 1")
    if args.execution_horizon is not None and args.execution_horizon < 1:
        parser.error("--execution-horizon must be >= 1")
    delays = tuple(args.delays or DEFAULT_DELAYS)
    problem = delay_problem(args.checkpoint, delays)
    if problem:
        parser.error(problem)
    figures = run_rtc_benchmark(
        args.checkpoint, task=args.task, episodes=args.episodes, seed=args.seed, episode_steps=args.episode_steps,
        delays=delays, modes=tuple(args.modes or MODES), execution_horizon=args.execution_horizon,
    )
    return figures, format_rtc_table(figures)


def _run_rollout(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, str]:
    """``kadp-bench rollout``: (figures, table); bad options end in ``parser.error`` before any work."""
    from lerobot_kadp.benchmarks.policy_variants import missing_checkpoint_files
    from lerobot_kadp.benchmarks.rollout import env_config_of, format_rollout_table, run_rollout_benchmark

    missing = missing_checkpoint_files(args.checkpoint)
    if missing:
        parser.error(f"--checkpoint {args.checkpoint} lacks {missing}; "
                     "expected a saved KADP policy folder (.../checkpoints/last/pretrained_model)")
    if args.task is not None:
        _checked_tasks(parser, [args.task])
    if min(args.batch_sizes) < 1 or min(args.inference_steps or [1]) < 1 or args.chunks < 1 or args.warmup < 0:
        parser.error("--batch-sizes, --inference-steps and --chunks must be >= 1, --warmup >= 0")
    try:
        env_config_of(args.checkpoint, args.task)
    except ValueError as error:
        parser.error(str(error))
    figures = run_rollout_benchmark(
        args.checkpoint, task=args.task, batch_sizes=tuple(args.batch_sizes),
        inference_steps=tuple(args.inference_steps) if args.inference_steps else None,
        chunks=args.chunks, warmup=args.warmup, seed=args.seed,
    )
    return figures, format_rollout_table(figures)


def _run_recording(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, str]:
    """``kadp-bench recording``: (figures, table); bad options end in ``parser.error`` before any work."""
    from lerobot_kadp.benchmarks.recording import format_recording_table, run_recording_benchmark

    _checked_tasks(parser, [args.task])
    if args.episodes < 1 or args.num_points < 1 or args.image_size < 1:
        parser.error("--episodes, --num-points and --image-size must be >= 1")
    figures = run_recording_benchmark(
        args.task, episodes=args.episodes, num_points=args.num_points,
        cameras=tuple(c for c in args.cameras.split(",") if c), image_size=args.image_size, seed=args.seed,
    )
    return figures, format_recording_table(figures)


RUNNERS = {
    "kinematics": _run_kinematics,
    "env": _run_env,
    "experts": _run_experts,
    "policy": _run_policy,
    "data-loading": _run_data_loading,
    "rtc": _run_rtc,
    "rollout": _run_rollout,
    "recording": _run_recording,
}
"""Benchmark name -> its runner."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="kadp-bench", description=__doc__)
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    parser.add_argument("--output", type=Path, default=None, help="also write the JSON figures to this file")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (1 by default: on a shared 2-core machine a second spinning "
                             "thread can make batched torch work an order of magnitude slower)")
    subparsers = parser.add_subparsers(dest="benchmark", required=True)
    _add_kinematics_parser(subparsers)
    _add_env_parser(subparsers)
    _add_experts_parser(subparsers)
    _add_policy_parser(subparsers)
    _add_data_loading_parser(subparsers)
    _add_recording_parser(subparsers)
    _add_rtc_parser(subparsers)
    _add_rollout_parser(subparsers)
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(max(1, args.threads))

    figures, text = RUNNERS[args.benchmark](parser, args)
    if args.output is not None:
        from lerobot_kadp.data.safe_files import write_text_atomically

        write_text_atomically(args.output, json.dumps(figures, indent=2))
    print(json.dumps(figures) if args.json else text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
