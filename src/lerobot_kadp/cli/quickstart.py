"""``kadp-quickstart``: demonstrations -> training -> evaluation, on CPU, in one command.

1. records expert demonstrations of the task with ``kadp-collect`` (kept and resumed in
   the output folder, so a second run reuses them);
2. trains the ``cpu`` preset of KADP with the real ``lerobot-train``, at learning rate
   ``--lr`` (1e-3 rather than the paper's 1e-4, which suits its long GPU schedule; why:
   ``docs/policy.md``, the ``optimizer_lr`` option), with a checkpoint every
   ``--checkpoint-every`` steps (:data:`CHECKPOINT_EVERY_STEPS`), so that
   ``--resume-training`` continues a killed run from its last one (a finished run keeps
   only its last checkpoint);
3. evaluates the last checkpoint with the real ``lerobot-eval`` (``--resume-training``
   continues a killed evaluation after its last finished episode) and prints the success
   rate, the path of an evaluation video, the policy's per-chunk IK error and inference
   time, and the time taken.

Every ``--task`` has a recipe (:mod:`lerobot_kadp.experiments.recipes`: demonstrations, steps, learning
rate, points, batch, evaluation episodes) that the unset options take, so
``kadp-quickstart --task <Task>`` reproduces that task's published row. ``PickCube5-v0`` and
``PickCube13-v0`` run PickCube-v0 under the paper's 5- and 13-demonstration protocols,
evaluated on its 25-position grid.

``--policy-arg`` passes extra policy flags to lerobot-train (a baseline or an ablation,
e.g. ``--policy-arg=--policy.action_space=ee``) and ``--data`` shares one set of
demonstrations between runs, so variants can be compared on the same data.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lerobot_kadp.data.safe_files import WriterBusyError
    from lerobot_kadp.experiments.training_checkpoints import TrainingCheckpoint


EVAL_SEED = 1000
"""lerobot-eval's first episode seed; demonstrations are recorded from seed 0, far below."""


CHECKPOINT_EVERY_STEPS = 1000
"""``--checkpoint-every``'s default: a killed run loses at most these steps (a KADP-RGB
checkpoint, weights and optimizer state, is about 250 MB; a point-cloud one about 60 MB)."""

TRAIN_COMMAND_FILE = "train_command.json"
"""``<output>/train_command.json``: the lerobot-train command (by program name) of the run in
``<output>/train``, written before it starts; ``--resume-training`` continues only that command."""

RESUME_IGNORED_FLAGS = ("--num_workers=", "--save_freq=")
"""lerobot-train flags that may differ between a run and the command that resumes it."""

LEROBOT_NUM_WORKERS = 4
"""lerobot-train's own default number of dataloader workers."""


def default_num_workers(cpu_count: int | None) -> int:
    """lerobot-train's default, but leaving a core to the training process.

    On 2 cores one worker reads batches on the second core while the first trains; more
    workers would only take CPU from the updates. On a larger machine LeRobot's default.
    """
    return max(1, min(LEROBOT_NUM_WORKERS, (cpu_count or 2) - 1))


def _run(command: list[str], log: Path, append: bool = False) -> None:
    """Run a CLI, streaming its output to the terminal and to a log file (``append``: after
    what the log holds, as a resumed run continues its log).

    Torch gets one thread unless OMP_NUM_THREADS says otherwise: the cpu preset's small
    batches gain little from a second thread, and on a busy 2-core machine two spinning
    threads made training steps 30x slower.
    """
    print("$ " + " ".join(command), flush=True)
    environment = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    with log.open("a" if append else "w", buffering=1) as handle:  # line by line: a kill loses no line
        handle.write("$ " + " ".join(command) + "\n")
        process = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=environment
        )
        assert process.stdout is not None
        for line in process.stdout:
            handle.write(line)
            if any(key in line for key in ("step:", "loss", "pc_success", "Error", "error", "%|")):
                print("  " + line.rstrip()[-160:], flush=True)
        if process.wait() != 0:
            raise RuntimeError(f"{command[0]} failed (exit {process.returncode}); see {log}")


def _logged_chunk_metrics(log: Path) -> dict | None:
    """The policy's chunk-metrics line from an evaluation log (IK error, inference time), if any."""
    marker = "chunk metrics: "
    lines = [line for line in log.read_text().splitlines() if marker in line]
    return json.loads(lines[-1].split(marker, 1)[1]) if lines else None


def _episode_successes(info: dict) -> list[bool]:
    """Per-episode success from lerobot-eval's eval_info.json, in seed order."""
    return [bool(x) for task in info.get("per_task", []) for x in task.get("metrics", {}).get("successes", [])]


def contact_summary(episode_log: Path, seeds: range) -> dict | None:
    """Arm-scene and robot-scene contacts over the evaluated episodes, from the env's episode log.

    Only the lines of the evaluated seeds count (a vector env's autoreset starts unseeded
    episodes that lerobot-eval never scores), the last one per seed.
    """
    if not episode_log.is_file():
        return None
    episodes = {}
    for line in episode_log.read_text().splitlines():
        record = json.loads(line)
        if record.get("seed") in seeds:
            episodes[record["seed"]] = record
    if not episodes:
        return None
    records = list(episodes.values())
    arm = [r["arm_scene_contact_steps"] for r in records]
    return {
        "episodes": len(records),
        "episodes_with_arm_contact": sum(steps > 0 for steps in arm),
        "arm_contact_steps_mean": round(sum(arm) / len(arm), 2),
        "episodes_with_robot_contact": sum(r["robot_scene_contact_steps"] > 0 for r in records),
        "robot_contact_steps_mean": round(sum(r["robot_scene_contact_steps"] for r in records) / len(records), 2),
        "per_episode": [
            [r["seed"], r["arm_scene_contact_steps"], r["robot_scene_contact_steps"]] for r in sorted(records, key=lambda r: r["seed"])
        ],
    }


def _logged_samples_per_second(log: Path) -> float | None:
    """The median of lerobot-train's logged ``smp/s`` figures, if it logged any."""
    values = [float(part.split(":", 1)[1]) for part in log.read_text().split() if part.startswith("smp/s:")]
    return float(sorted(values)[len(values) // 2]) if values else None


def _earlier_launches_minutes(log: Path) -> float | None:
    """Minutes the launches before the last one in a training log ran (a resumed run's log holds
    every launch, each starting with its ``$ command`` line): from each one's first to its last
    timestamped lerobot-train line, so a killed launch's last minutes after its last line are
    not counted. None when the log holds one launch."""
    import re
    from datetime import datetime

    launches = log.read_text().split("\n$ ")[:-1]
    if not launches:
        return None
    minutes = 0.0
    for launch in launches:
        stamps = [datetime.strptime(stamp, "%Y-%m-%d %H:%M:%S")
                  for stamp in re.findall(r"INFO (\d{4}-\d\d-\d\d \d\d:\d\d:\d\d) ", launch)]
        if stamps:
            minutes += (stamps[-1] - stamps[0]).total_seconds() / 60
    return round(minutes, 1)


def _logged_data_loading_share(log: Path) -> float | None:
    """Median over lerobot-train's log lines of ``data_s / updt_s``: how long a step waits for
    its batch (loading and preprocessing) against how long the update takes."""
    shares = []
    for line in log.read_text().splitlines():
        fields = dict(part.split(":", 1) for part in line.split() if part.startswith(("data_s:", "updt_s:")))
        try:
            data, update = float(fields["data_s"]), float(fields["updt_s"])
        except (KeyError, ValueError):
            continue
        if update > 0:
            shares.append(data / update)
    return round(float(sorted(shares)[len(shares) // 2]), 3) if shares else None


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kadp-quickstart", description=__doc__)
    parser.add_argument("--task", default="PickCube-v0", help="a gym_kadp task or a recipe name (see --help's text)")
    parser.add_argument("--episodes", type=int, default=None, help="expert demonstrations (default: the task's recipe)")
    parser.add_argument("--num-points", type=int, default=None, help="points per cloud (default: the recipe's)")
    parser.add_argument("--action-noise", type=float, default=0.0, metavar="RAD",
                        help="record the demonstrations with correlated noise of this standard deviation on the arm "
                             "targets the expert executes, its own actions kept as labels (as kadp-collect "
                             "--action-noise; default 0)")
    parser.add_argument("--object-point-share", type=float, default=None,
                        help="share of each cloud on the manipulated objects (default: the recipe's, else the task's)")
    parser.add_argument("--cameras", default=None,
                        help="comma-separated cameras recorded beside the cloud and rendered at evaluation, e.g. "
                             "front,wrist; '' for none (default: none for a policy on the cloud; the task "
                             "recipe's fixed camera and the wrist camera for one that reads cameras: "
                             "--policy.observation=cameras or both, LeRobot's act and diffusion)")
    parser.add_argument("--steps", type=int, default=None,
                        help="training steps (default: the recipe's; its camera budget when the policy reads "
                             "--cameras)")
    parser.add_argument("--seed", type=int, default=1000, help="lerobot-train's seed (lerobot-eval keeps its own)")
    parser.add_argument("--lr", type=float, default=None,
                        help="peak learning rate of the cosine schedule (default: the recipe's; the paper's 1e-4 "
                             "needs far longer training); other policy types keep their own unless given")
    parser.add_argument("--batch-size", type=int, default=None,
                        help="training batch (default: the recipe's; its camera budget when the policy reads "
                             "--cameras)")
    parser.add_argument("--checkpoint-every", type=int, default=CHECKPOINT_EVERY_STEPS, metavar="STEPS",
                        help="lerobot-train saves a checkpoint every STEPS steps and at the last, so that "
                             "--resume-training loses at most STEPS of a killed run (default: %(default)s)")
    parser.add_argument("--eval-episodes", type=int, default=None, help="evaluation episodes (default: the recipe's)")
    parser.add_argument("--num-workers", type=int, default=default_num_workers(os.cpu_count()),
                        help="dataloader workers (default: lerobot-train's 4, at most one fewer than the cores)")
    parser.add_argument("--output", type=Path, default=Path("outputs/quickstart"))
    parser.add_argument("--data", type=Path, default=None,
                        help="demonstrations folder (default: <output>/data); reused and topped up if it exists")
    parser.add_argument("--policy-arg", action="append", default=[], metavar="FLAG",
                        help="extra lerobot-train policy flag, e.g. --policy-arg=--policy.action_space=ee (repeatable); "
                             "--policy-arg=--policy.type=act trains one of LeRobot's own policies instead")
    parser.add_argument("--overwrite-training", action="store_true",
                        help="replace an earlier training run (with --resume-training: only a run launched with "
                             "other settings)")
    parser.add_argument("--resume-training", action="store_true",
                        help="continue an earlier training run in --output from its last checkpoint (one that "
                             "finished is only evaluated), and its evaluation after its last finished episode; "
                             "refused when that run was launched with other settings")
    parser.add_argument("--reuse-training", action="store_true",
                        help="evaluate the last checkpoint of an earlier training run in --output instead of training "
                             "again (e.g. after an interrupted evaluation)")
    return parser


def _settle_arguments(parser: argparse.ArgumentParser, argv: list[str] | None):
    """Parsed arguments with the task's recipe filled in, refused (exit 2) before any work when wrong."""
    from lerobot_kadp.experiments.recipes import RECIPES, recorded_cameras

    args = parser.parse_args(argv)
    bad = [flag for flag in args.policy_arg if not flag.startswith("--policy.")]
    if bad:
        parser.error(f"--policy-arg takes lerobot-train policy flags of the form --policy.NAME=VALUE, got {bad}")
    if any(flag.split("=", 1)[0] == "--policy.optimizer_lr" for flag in args.policy_arg):
        parser.error("set the learning rate with --lr, not --policy-arg=--policy.optimizer_lr")
    if args.task not in RECIPES:
        parser.error(f"unknown task {args.task!r}; known: {sorted(RECIPES)}")
    args.recipe = RECIPES[args.task]
    types = [flag.split("=", 1)[1] for flag in args.policy_arg if flag.startswith("--policy.type=")]
    args.policy_type = types[-1] if types else "kadp"
    args.policy_arg = [flag for flag in args.policy_arg if not flag.startswith("--policy.type=")]
    if args.cameras is None:
        args.cameras = ",".join(recorded_cameras(args.task)) if _asks_for_cameras(args) else ""
    args.cameras = tuple(name for name in args.cameras.split(",") if name)
    for name in ("episodes", "num_points", "eval_episodes", "object_point_share"):
        if getattr(args, name) is None:
            setattr(args, name, getattr(args.recipe, name))
    budget = args.recipe.training_budget(reads_cameras=_reads_cameras(args))
    args.steps = budget[0] if args.steps is None else args.steps
    args.batch_size = budget[1] if args.batch_size is None else args.batch_size
    if args.lr is None and args.policy_type == "kadp":
        args.lr = args.recipe.learning_rate
    if args.checkpoint_every < 1:
        parser.error(f"--checkpoint-every must be a number of steps >= 1, got {args.checkpoint_every}")
    if args.lr is not None and not args.lr > 0:
        parser.error(f"--lr must be > 0, got {args.lr}")
    if not (math.isfinite(args.action_noise) and args.action_noise >= 0):
        parser.error(f"--action-noise must be a finite standard deviation >= 0 (rad), got {args.action_noise}")
    args.train_dir = args.output / "train"
    if args.reuse_training and (args.overwrite_training or args.resume_training):
        parser.error("--reuse-training excludes --overwrite-training and --resume-training")
    if args.reuse_training:
        from lerobot_kadp.experiments.training_checkpoints import PRETRAINED_MODEL_DIR, resumable_checkpoint

        saved = resumable_checkpoint(args.train_dir)
        if saved is None or not (saved.folder / PRETRAINED_MODEL_DIR / "model.safetensors").is_file():
            parser.error(f"--reuse-training needs a finished training run: {args.train_dir} has no checkpoint")
        if not saved.finished:
            parser.error(f"--reuse-training needs a finished training run: {args.train_dir} stopped at step "
                         f"{saved.step}; --resume-training continues it")
    if args.train_dir.exists() and not (args.overwrite_training or args.reuse_training or args.resume_training):
        parser.error(f"{args.train_dir} exists; pass --resume-training, --overwrite-training, --reuse-training or "
                     "another --output")
    return args


def _kadp_observation(args) -> str | None:
    """The ``--policy.observation`` value the policy flags give KADP (the last one wins, as in
    lerobot-train); None when they give none."""
    values = [flag.split("=", 1)[1] for flag in args.policy_arg if flag.startswith("--policy.observation=")]
    return values[-1] if values else None


def _asks_for_cameras(args) -> bool:
    """Whether the policy flags ask for camera frames: LeRobot's own policies (their vision
    backbones are what they read here) and KADP told to read cameras (``CAMERA_OBSERVATIONS``)."""
    from lerobot_kadp.policy.configuration_kadp import CAMERA_OBSERVATIONS

    return args.policy_type != "kadp" or _kadp_observation(args) in CAMERA_OBSERVATIONS


def _reads_cameras(args) -> bool:
    """Whether the trained policy reads the recorded camera frames: any policy when ``--cameras``
    records some, but KADP told to read the cloud only (``--policy.observation=pointcloud``)."""
    if not args.cameras:
        return False
    return not (args.policy_type == "kadp" and _kadp_observation(args) == "pointcloud")


def _say_waiting(busy: WriterBusyError) -> None:
    """What a run says while another process (a kadp-quickstart beside it, say) records into its --data."""
    who = f"PID {busy.pid}" if busy.pid is not None else "another process"
    print(f"  waiting for {who} ({busy.command or 'command unknown'}), which is recording into {busy.folder}; "
          "its episodes are then used (and topped up if fewer)", flush=True)


def _dataset(args) -> tuple[str, Path]:
    """The demonstrations' repo id and folder."""
    return f"local/quickstart_{args.task.lower().replace('-', '_')}", args.data or args.output / "data"


def _record_demonstrations(args, task: str) -> None:
    """Record (or top up) the task's demonstrations."""
    from lerobot_kadp.data.recording import record

    share_kwargs = {} if args.object_point_share is None else {"object_point_share": args.object_point_share}
    repo_id, dataset_root = _dataset(args)
    print(f"[1/3] recording {args.episodes} expert demonstrations of {args.task}", flush=True)
    summary = record(
        task=task, episodes=args.episodes, root=dataset_root, repo_id=repo_id, num_points=args.num_points,
        cameras=args.cameras, resume=dataset_root.exists(), placement=args.recipe.placement, env_kwargs=share_kwargs,
        on_writer_busy=_say_waiting, action_noise=args.action_noise,
    )
    print("  " + json.dumps(summary), flush=True)


def _policy_type_flags(args) -> list[str]:
    return ["--policy.type=kadp", "--policy.preset=cpu"] if args.policy_type == "kadp" else [
        f"--policy.type={args.policy_type}"]


def _policy_flags(args, task: str) -> list[str]:
    """lerobot-train policy flags beyond the type and the user's: KADP's arm and workspace box, or
    a LeRobot policy's randomly initialised vision backbone (no weights can be downloaded offline)."""
    if args.policy_type != "kadp":
        if any(f.startswith("--policy.pretrained_backbone_weights") for f in args.policy_arg):
            return []
        return ["--policy.pretrained_backbone_weights=null"]
    from gym_kadp import task_robot

    flags = []
    robot = task_robot(task)  # the policy's arm follows the task's, as the dataset does (Panda: the default)
    if robot != "panda" and not any(f.startswith("--policy.robot") for f in args.policy_arg):
        flags.append(f"--policy.robot={robot}")
    # The recipe's settings, but for those the user set.
    user_set = {flag.split("=", 1)[0] for flag in args.policy_arg}
    if any(name.startswith("--policy.workspace") for name in user_set):
        user_set |= {"--policy.workspace_low", "--policy.workspace_high"}
    return flags + [flag for flag in args.recipe.policy_flags() if flag.split("=", 1)[0] not in user_set]


def _env_flags(args, task: str) -> list[str]:
    """The evaluation env's flags: the task, the recorded cloud size and cameras."""
    flags = ["--env.type=kadp", f"--env.task={task}", f"--env.num_points={args.num_points}"]
    if args.object_point_share is not None:
        flags.append(f"--env.object_point_share={args.object_point_share}")
    if args.cameras:
        from lerobot_kadp.data.recording import DEFAULT_IMAGE_SIZE

        flags += ["--env.obs_type=pointcloud_pixels", f"--env.pixel_cameras=[{','.join(args.cameras)}]",
                  f"--env.image_width={DEFAULT_IMAGE_SIZE}", f"--env.image_height={DEFAULT_IMAGE_SIZE}"]
    return flags


def _train_command(args, policy_flags: list[str], env_flags: list[str]) -> list[str]:
    """The lerobot-train command of the run, by program name."""
    repo_id, dataset_root = _dataset(args)
    lr = [] if args.lr is None else [f"--policy.optimizer_lr={args.lr}"]
    return [
        "lerobot-train", *_policy_type_flags(args), *policy_flags, "--policy.device=cpu",
        "--policy.push_to_hub=false", *lr, *args.policy_arg,
        f"--dataset.repo_id={repo_id}", f"--dataset.root={dataset_root}", *env_flags, f"--steps={args.steps}",
        f"--seed={args.seed}", f"--batch_size={args.batch_size}", "--env_eval_freq=0",
        f"--save_freq={min(args.steps, args.checkpoint_every)}",
        f"--log_freq={min(100, args.steps)}", f"--num_workers={args.num_workers}", f"--output_dir={args.train_dir}",
    ]


def _launched_command(args) -> list[str] | None:
    """The lerobot-train command the run in ``<output>/train`` was launched with, if it says."""
    try:
        command = json.loads((args.output / TRAIN_COMMAND_FILE).read_text())
    except (OSError, ValueError):
        return None
    return command if isinstance(command, list) else None


def _compared(command: list[str]) -> list[str]:
    """``command`` without the flags a resume may change (:data:`RESUME_IGNORED_FLAGS`)."""
    return [flag for flag in command if not flag.startswith(RESUME_IGNORED_FLAGS)]


def _run_to_resume(args, command: list[str]) -> TrainingCheckpoint | None:
    """The checkpoint ``--resume-training`` continues from, or None to train from step 0.

    Raises:
        ValueError: the run in ``<output>/train`` was launched with another command (the
            message names the flags that differ), and ``--overwrite-training`` was not given.
    """
    from lerobot_kadp.experiments.training_checkpoints import resumable_checkpoint

    if not args.resume_training or not args.train_dir.exists():
        return None
    checkpoint = resumable_checkpoint(args.train_dir)
    if checkpoint is None:
        return None  # killed before its first checkpoint: nothing to keep
    launched = _launched_command(args)
    if launched is not None and _compared(launched) == _compared(command):
        return checkpoint
    if args.overwrite_training:
        return None
    if launched is None:
        raise ValueError(f"--resume-training: {args.train_dir} does not say which command launched it (no "
                         f"{args.output / TRAIN_COMMAND_FILE}); pass --overwrite-training to train anew")
    before = [flag for flag in _compared(launched) if flag not in command]
    now = [flag for flag in _compared(command) if flag not in launched]
    raise ValueError(f"--resume-training: the run in {args.train_dir} was launched with {before}, this command "
                     f"asks for {now}; pass --overwrite-training as well to replace it, or another --output")


def _train(args, command: list[str]) -> int | None:
    """Train (or continue training) to ``args.steps``; returns the step a resumed run continued from.

    A finished run keeps only its last checkpoint: the others served only resuming.
    """
    import shutil

    from lerobot_kadp.data.safe_files import write_text_atomically
    from lerobot_kadp.experiments.training_checkpoints import prune_checkpoints, resumable_checkpoint

    if args.reuse_training:
        print(f"[2/3] reusing the training run in {args.train_dir}", flush=True)
        return None
    lerobot_train = str(Path(sys.executable).parent / "lerobot-train")
    checkpoint = _run_to_resume(args, command)
    variant = " ".join(args.policy_arg) or "defaults"
    if checkpoint is None:
        if args.train_dir.exists():
            shutil.rmtree(args.train_dir)
        write_text_atomically(args.output / TRAIN_COMMAND_FILE, json.dumps(command, indent=2))
        print(f"[2/3] training {args.policy_type} ({variant}) for {args.steps} steps", flush=True)
        _run([lerobot_train, *command[1:]], args.output / "train.log")
    elif checkpoint.step >= args.steps:
        print(f"[2/3] the training run in {args.train_dir} finished its {checkpoint.step} steps", flush=True)
    else:
        print(f"[2/3] resuming the training of {args.policy_type} ({variant}) at step {checkpoint.step} of "
              f"{args.steps}", flush=True)
        _run([lerobot_train, f"--config_path={checkpoint.train_config}", "--resume=true"],
             args.output / "train.log", append=True)
    finished = resumable_checkpoint(args.train_dir)
    if finished is None or finished.step < args.steps:
        raise RuntimeError(f"lerobot-train ended without its step-{args.steps} checkpoint in {args.train_dir}")
    prune_checkpoints(args.train_dir, finished)
    return None if checkpoint is None else checkpoint.step


def _evaluate(args, eval_flags: list[str]) -> dict:
    """lerobot-eval of the last checkpoint on the evaluation seeds; returns the evaluation's eval_info.json.

    With ``--resume-training``, an evaluation of the same weights that a kill interrupted
    continues after its last finished episode (:mod:`lerobot_kadp.experiments.evaluation_progress`);
    otherwise, or once an evaluation has finished, it starts again from the first seed.
    """
    import shutil

    from lerobot_kadp.data.safe_files import replace_atomically
    from lerobot_kadp.experiments import evaluation_progress as progress
    from lerobot_kadp.experiments.training_checkpoints import last_policy_folder

    policy = last_policy_folder(args.train_dir)
    plan = progress.EvaluationPlan.of(policy, eval_flags, EVAL_SEED, args.eval_episodes)
    eval_dir, episode_log = args.output / "eval", args.output / "eval_episodes.jsonl"
    resuming = args.resume_training and progress.interrupted_plan(args.output) == plan
    if resuming:
        earlier = progress.logged_episodes(episode_log)
        done = progress.finished_prefix(plan, earlier)
        print(f"[3/3] continuing the evaluation after its {done} finished episodes of {args.eval_episodes}", flush=True)
    else:
        print(f"[3/3] evaluating on {args.eval_episodes} episodes", flush=True)
        if eval_dir.exists():
            shutil.rmtree(eval_dir)  # an earlier evaluation's videos would mix with this one's
        episode_log.unlink(missing_ok=True)
        progress.write_progress(args.output, plan, finished=False)
        earlier, done = {}, 0
    first_seed = EVAL_SEED + done
    launch_dir = eval_dir / f"from_seed_{first_seed}" if done else eval_dir
    whole_info = launch_dir / progress.EVAL_INFO_FILE
    if done < args.eval_episodes:
        if done and launch_dir.exists():
            shutil.rmtree(launch_dir)  # a continuation that was killed too
        _run(
            [
                str(Path(sys.executable).parent / "lerobot-eval"), f"--policy.path={policy}",
                *eval_flags, f"--env.episode_log={episode_log}", f"--eval.n_episodes={args.eval_episodes - done}",
                f"--seed={first_seed}", "--policy.device=cpu", f"--output_dir={launch_dir}",
            ],
            args.output / "eval.log", append=resuming,
        )
        info = progress.combined_eval_info(plan, earlier, json.loads(whole_info.read_text()), first_seed)
    elif (eval_dir / progress.EVAL_INFO_FILE).is_file():  # the first launch ended, killed before the run did
        info = progress.combined_eval_info(plan, {}, json.loads((eval_dir / progress.EVAL_INFO_FILE).read_text()),
                                           EVAL_SEED)
    else:
        info = progress.combined_eval_info(plan, earlier, None, EVAL_SEED + args.eval_episodes)
    if done:  # one eval_info.json for the whole evaluation, where strips and reports read it
        text = json.dumps(info, indent=2)
        replace_atomically(eval_dir / progress.EVAL_INFO_FILE, lambda temporary: temporary.write_text(text))
    progress.write_progress(args.output, plan, finished=True)
    return info


def main(argv: list[str] | None = None) -> int:
    from lerobot_kadp.experiments.evaluation_progress import rendered_episodes
    from lerobot_kadp.experiments.recipes import env_task

    parser = _parser()
    args = _settle_arguments(parser, argv)
    task = env_task(args.task)
    policy_flags, env_flags = _policy_flags(args, task), _env_flags(args, task)
    train_command = _train_command(args, policy_flags, env_flags)
    try:
        _run_to_resume(args, train_command)  # refused before any work
    except ValueError as refusal:
        parser.error(str(refusal))
    args.output.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    _record_demonstrations(args, task)
    resumed_from_step = _train(args, train_command)
    # The placement protocols evaluate on the paper's 25-position grid (episode seed i: position i mod 25).
    info = _evaluate(args, [*env_flags, "--env.placement=eval25"] if args.recipe.placement else env_flags)
    videos = sorted(rendered_episodes(info).items())
    result = {
        "task": args.task,
        "policy_type": args.policy_type,
        "policy_args": [*policy_flags, *args.policy_arg],
        "cameras": list(args.cameras),
        "learning_rate": args.lr,
        "episodes": args.episodes,
        "action_noise": args.action_noise,
        "steps": args.steps,
        "batch_size": args.batch_size,
        "num_points": args.num_points,
        "object_point_share": args.object_point_share,
        "train_seed": args.seed,
        "success_rate_percent": info.get("overall", info).get("pc_success"),
        "eval_episodes": args.eval_episodes,
        "eval_seeds": [EVAL_SEED, EVAL_SEED + args.eval_episodes - 1],
        "episode_successes": _episode_successes(info),
        "eval_launch_first_seeds": info["launch_first_seeds"],
        "training_samples_per_s": _logged_samples_per_second(args.output / "train.log"),
        "data_loading_share_of_update": _logged_data_loading_share(args.output / "train.log"),
        "video": str(videos[0][1]) if videos else None,
        "chunk_metrics": _logged_chunk_metrics(args.output / "eval.log"),
        "contacts": contact_summary(args.output / "eval_episodes.jsonl", range(EVAL_SEED, EVAL_SEED + args.eval_episodes)),
        "minutes": round((time.perf_counter() - started) / 60, 1),
        "reused_training": bool(args.reuse_training),
        "resumed_from_step": resumed_from_step,
        "earlier_training_minutes": _earlier_launches_minutes(args.output / "train.log"),
    }
    partial = args.output / "result.json.partial"
    partial.write_text(json.dumps(result, indent=2))
    partial.replace(args.output / "result.json")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
