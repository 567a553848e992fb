"""``kadp-bench rtc``: synchronous vs real-time-chunking inference on kadp_sim, delays injected.

One checkpoint drives the simulated Panda (:class:`~lerobot_kadp.robots.kadp_sim.kadp_sim.KADPSimRobot`)
through the same processing as ``lerobot-rollout`` (robot frame, LeRobot's inference
preparation, the saved pre- and postprocessor), with an inference delay of d control
periods injected instead of measured, so that the figures do not depend on the machine:

* ``sync`` (``--inference.type=sync``): when the queue is empty the policy is asked for a
  chunk; the control loop blocks for d periods, during which the robot holds its last
  command, then executes the chunk's ``n_action_steps`` actions.
* ``rtc`` (``--inference.type=rtc``, LeRobot's default queue threshold, which keeps
  inference running): every chunk is computed from the observation at its start with the
  queue's unexecuted rows as ``prev_chunk_left_over`` (padded or cut to the execution
  horizon) and ``inference_delay=d``; meanwhile the robot executes d queued actions (and
  holds its last command if the queue runs dry); then the queue becomes the new chunk
  from row d on. At d = 0 (inference within one period) it re-plans every period.

Per mode and delay it reports success over the episodes (the same seeds for every mode),
the steps to finish, and the smoothness of the joint targets sent: the largest joint
jump between consecutive targets (radians) and jerk (third difference over the control
period cubed, rad/s^3), at chunk boundaries (a step onto a newly merged chunk's first
action, or a jerk window containing one) vs within a chunk.
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from lerobot_kadp.benchmarks.timing import summarize_ms

MODES = ("sync", "rtc")
DEFAULT_DELAYS = (0, 1, 2, 3)


def delay_problem(checkpoint: str | Path, delays: tuple[int, ...]) -> str | None:
    """What is wrong with ``delays`` for the checkpoint (each in [0, the actions of its RTC chunk:
    the horizon from the current step on]), or None."""
    config = json.loads((Path(checkpoint) / "config.json").read_text())
    chunk_length = config["horizon"] - (config["n_obs_steps"] - 1)
    bad = [d for d in delays if not 0 <= d <= chunk_length]
    if bad:
        return f"delays must be in [0, {chunk_length}] (the checkpoint's RTC chunk, its horizon from now on), got {bad}"
    return None


@dataclass
class Deployment:
    """A checkpoint as lerobot-rollout runs it on kadp_sim: policy and both saved pipelines."""

    policy: Any
    preprocessor: Any
    postprocessor: Any
    task: str
    chunk_seconds: list[float] = field(default_factory=list)

    def chunk(
        self, robot: Any, observation: dict[str, Any], delay: int | None, leftover: Tensor | None
    ) -> tuple[Tensor, Tensor]:
        """(the policy's chunk (n, A) before the postprocessor, the commands (n, A) after it).

        ``delay`` None asks as the synchronous engine does (no RTC arguments: ``n_action_steps``
        actions); an integer as LeRobot's RTC engine does (both arguments, the longer chunk).
        """
        from lerobot.policies.utils import prepare_observation_for_inference
        from lerobot.utils.feature_utils import (
            build_dataset_frame,
            hw_to_dataset_features,
        )

        start = time.perf_counter()
        features = hw_to_dataset_features(robot.observation_features, "observation")
        frame = build_dataset_frame(features, observation, prefix="observation")
        batch = prepare_observation_for_inference(frame, torch.device("cpu"), self.task, robot.robot_type)
        batch["task"] = [self.task]
        rtc = {} if delay is None else {"inference_delay": delay, "prev_chunk_left_over": leftover}
        actions = self.policy.predict_action_chunk(self.preprocessor(batch), **rtc)
        processed = self.postprocessor(actions)
        self.chunk_seconds.append(time.perf_counter() - start)
        return actions.squeeze(0).cpu(), processed.squeeze(0).cpu()


def load_deployment(checkpoint: str | Path, robot_config: Any, workdir: Path) -> Deployment:
    """The checkpoint (a ``pretrained_model`` folder) with a depth-to-cloud step for
    ``robot_config``'s cameras: its own if its preprocessor has one, else a copy's in ``workdir``."""
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.processor import PolicyProcessorPipeline

    from lerobot_kadp.policy.depth_pointcloud import DepthToPointCloudProcessorStep
    from lerobot_kadp.policy.modeling_kadp import KADPPolicy
    from lerobot_kadp.robots.kadp_sim.kadp_sim import add_sim_depth_step

    folder = Path(checkpoint)
    saved = PolicyProcessorPipeline.from_pretrained(folder, config_filename="policy_preprocessor.json")
    if not any(isinstance(step, DepthToPointCloudProcessorStep) for step in saved.steps):
        folder = add_sim_depth_step(folder, workdir / "deploy", robot_config)
    policy = KADPPolicy.from_pretrained(folder)
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy.config, pretrained_path=str(folder), preprocessor_overrides={"device_processor": {"device": "cpu"}}
    )
    return Deployment(policy, preprocessor, postprocessor, robot_config.task)


class _Queue:
    """The executing chunk: rows as the policy returned them and as the robot gets them."""

    def __init__(self) -> None:
        self.original: Tensor | None = None
        self.processed: Tensor | None = None
        self.index = 0
        self.fresh = False

    def __len__(self) -> int:
        return 0 if self.processed is None else len(self.processed) - self.index

    def replace(self, original: Tensor, processed: Tensor) -> None:
        self.original, self.processed, self.index, self.fresh = original, processed, 0, True

    def pop(self) -> tuple[Tensor, bool]:
        """(the next command, whether it is the first of a newly merged chunk)."""
        assert self.processed is not None and len(self) > 0
        command, fresh = self.processed[self.index], self.fresh
        self.index, self.fresh = self.index + 1, False
        return command, fresh

    def leftover(self, execution_horizon: int) -> Tensor | None:
        """The unexecuted rows, zero-padded or cut to ``execution_horizon``, as LeRobot's RTC engine passes them."""
        if self.original is None:
            return None
        rows = self.original[self.index :][:execution_horizon]
        padding = torch.zeros(execution_horizon - len(rows), rows.shape[-1], dtype=rows.dtype)
        return torch.cat([rows, padding])


@dataclass
class EpisodeTrace:
    """The joint targets (T, J) sent in one episode, which of them opened a chunk, its outcome.

    ``first_policy_step`` is the index of the first command that came from the policy
    (the ones before it hold the robot still while the first chunk is computed).
    """

    commands: list[np.ndarray] = field(default_factory=list)
    boundaries: list[bool] = field(default_factory=list)
    success: bool = False
    steps: int = 0
    first_policy_step: int | None = None


def _send(robot: Any, command: Tensor, boundary: bool, trace: EpisodeTrace, keys: list[str]) -> bool:
    """Send one command; True while the episode it belongs to goes on."""
    episode = robot.episode
    robot.send_action({key: float(value) for key, value in zip(keys, command.tolist())})
    if boundary and trace.first_policy_step is None:
        trace.first_policy_step, boundary = len(trace.commands), False  # the start, not a boundary
    trace.commands.append(command[: len(keys) - 1].numpy().astype(np.float64))
    trace.boundaries.append(boundary)
    if robot.episode != episode:
        result = robot.results[-1]
        trace.success, trace.steps = bool(result["success"]), int(result["steps"])
        return False
    return True


def run_episode(deployment: Deployment, robot: Any, mode: str, delay: int, execution_horizon: int) -> EpisodeTrace:
    """One episode of ``mode`` (``sync`` / ``rtc``) with an injected delay of ``delay`` periods."""
    keys = list(robot.action_features)
    deployment.policy.reset()
    trace, queue = EpisodeTrace(), _Queue()
    observation = robot.get_observation()
    # What the robot holds while it waits: its last command (at first, where it stands, gripper open).
    hold = torch.tensor([float(observation[key]) for key in keys[:-1]] + [0.0])
    going = True
    while going:
        if mode == "sync":
            observation = robot.get_observation()
            original, processed = deployment.chunk(robot, observation, None, None)
            for _ in range(delay):
                if not (going := _send(robot, hold, False, trace, keys)):
                    break
            queue.replace(original, processed)
            while going and len(queue):
                command, boundary = queue.pop()
                going, hold = _send(robot, command, boundary, trace, keys), command
        else:
            observation = robot.get_observation()
            original, processed = deployment.chunk(robot, observation, delay, queue.leftover(execution_horizon))
            for _ in range(delay):  # executed while the chunk is computed
                command, boundary = queue.pop() if len(queue) else (hold, False)
                going, hold = _send(robot, command, boundary, trace, keys), command
                if not going:
                    break
            queue.replace(original[delay:], processed[delay:])
            if going and delay == 0 and len(queue):
                command, boundary = queue.pop()
                going, hold = _send(robot, command, boundary, trace, keys), command
    return trace


def smoothness(traces: list[EpisodeTrace], period: float) -> dict[str, dict[str, float | None]]:
    """Largest and mean joint jump (rad) and jerk (rad/s^3) at chunk boundaries and within chunks.

    A jump is max over joints of |q_t - q_{t-1}|, at a boundary when target t opens a
    chunk; a jerk is max over joints of |q_t - 3 q_{t-1} + 3 q_{t-2} - q_{t-3}| / period^3,
    at a boundary when any of targets t-2..t opens one. Only steps after the episode's
    first policy command count: the switch from standing still to the first chunk is
    neither (LeRobot's RTC queue drops the first d rows of a chunk even when no leftover
    covered them, so it is a jump of up to d + 1 rate-limited steps there). Episodes are
    not joined.
    """
    values: dict[str, list[float]] = {f"{kind}_{where}": [] for kind in ("jump", "jerk") for where in ("boundary", "within")}
    for trace in traces:
        if trace.first_policy_step is None:
            continue
        q = np.asarray(trace.commands[trace.first_policy_step :])
        opens = np.asarray(trace.boundaries[trace.first_policy_step :], dtype=bool)
        if len(q) >= 2:
            jumps = np.abs(np.diff(q, axis=0)).max(axis=-1)
            for jump, boundary in zip(jumps, opens[1:]):
                values["jump_boundary" if boundary else "jump_within"].append(float(jump))
        if len(q) >= 4:
            jerks = np.abs(q[3:] - 3 * q[2:-1] + 3 * q[1:-2] - q[:-3]).max(axis=-1) / period**3
            for t, jerk in enumerate(jerks, start=3):
                values["jerk_boundary" if opens[t - 2 : t + 1].any() else "jerk_within"].append(float(jerk))
    return {
        name: {"max": max(v) if v else None, "mean": float(np.mean(v)) if v else None, "count": len(v)}
        for name, v in values.items()
    }


def run_rtc_benchmark(
    checkpoint: str,
    task: str = "PickCube-v0",
    episodes: int = 10,
    seed: int = 0,
    episode_steps: int | None = None,
    delays: tuple[int, ...] = DEFAULT_DELAYS,
    modes: tuple[str, ...] = MODES,
    execution_horizon: int | None = None,
) -> dict:
    """Every mode at every delay, ``episodes`` episodes each from seed ``seed``: the figures as a dict.

    ``execution_horizon`` defaults to LeRobot's RTC default; ``episode_steps`` to the task's limit.

    Raises:
        ValueError: an unknown mode, or a delay outside [0, the checkpoint's RTC chunk length]
            (:func:`delay_problem`; the policy refuses such a delay too).

    One function on purpose: it is the measurement protocol, read top to bottom; the order of
    the timed calls is part of what it measures.
    """
    import gym_kadp  # noqa: F401  (registers the tasks)
    from gym_kadp.arm_env import CONTROL_PERIOD
    from lerobot.policies.rtc.configuration_rtc import RTCConfig

    from lerobot_kadp.robots.kadp_sim.config_kadp_sim import KADPSimRobotConfig
    from lerobot_kadp.robots.kadp_sim.kadp_sim import KADPSimRobot

    unknown = sorted(set(modes) - set(MODES))
    if unknown:
        raise ValueError(f"unknown modes {unknown}; expected some of {list(MODES)}")
    problem = delay_problem(checkpoint, delays)
    if problem:
        raise ValueError(problem)
    horizon = RTCConfig().execution_horizon if execution_horizon is None else execution_horizon
    results = []
    with tempfile.TemporaryDirectory(prefix="kadp_bench_rtc_") as scratch:
        work = Path(scratch)
        settings = {"task": task, "seed": seed, "episode_steps": episode_steps, "num_episodes": 0}
        deployment = load_deployment(checkpoint, KADPSimRobotConfig(calibration_dir=work / "calibration", **settings), work)
        for mode in modes:
            for delay in delays:
                robot = KADPSimRobot(KADPSimRobotConfig(calibration_dir=work / "calibration", **settings))
                robot.connect()
                deployment.chunk_seconds.clear()
                torch.manual_seed(seed)  # every configuration draws the same sampling noise
                start = time.perf_counter()
                try:
                    traces = [run_episode(deployment, robot, mode, delay, horizon) for _ in range(episodes)]
                finally:
                    robot.disconnect()
                successful = [t.steps for t in traces if t.success]
                results.append({
                    "mode": mode, "delay": delay,
                    "success_rate": len(successful) / len(traces), "successes": len(successful),
                    "mean_steps": float(np.mean([t.steps for t in traces])),
                    "seconds_to_success": float(np.mean(successful)) * CONTROL_PERIOD if successful else None,
                    "smoothness": smoothness(traces, CONTROL_PERIOD),
                    "chunks": len(deployment.chunk_seconds),
                    "chunk": summarize_ms(np.asarray(deployment.chunk_seconds)),
                    "wall_s": time.perf_counter() - start,
                })
        config = deployment.policy.config
    return {
        "settings": {
            "checkpoint": str(checkpoint), "task": task, "episodes": episodes, "seed": seed,
            "episode_steps": episode_steps, "execution_horizon": horizon, "control_period_s": CONTROL_PERIOD,
            "action_space": config.action_space, "horizon": config.horizon, "n_action_steps": config.n_action_steps,
            "rtc_chunk_length": deployment.policy.rtc_chunk_length,
        },
        "results": results,
    }


def _figure(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def format_rtc_table(figures: dict) -> str:
    s = figures["settings"]
    title = (
        f"kadp-bench rtc: {s['checkpoint']} ({s['action_space']}, {s['n_action_steps']} actions a sync chunk, {s.get('rtc_chunk_length', '-')} an RTC one), {s['task']}, "
        f"{s['episodes']} episode(s) from seed {s['seed']}, execution horizon {s['execution_horizon']}, "
        f"period {s['control_period_s']} s; jump rad, jerk rad/s^3, boundary / within a chunk"
    )
    header = (
        f"  {'mode':<5} {'delay':>5} {'success':>8} {'steps':>6} {'to success s':>12} {'jump max':>15} "
        f"{'jump mean':>15} {'jerk max':>17} {'chunks':>6} {'chunk ms':>9} {'wall s':>7}"
    )
    lines = [title, header]
    for row in figures["results"]:
        m = row["smoothness"]
        lines.append(
            f"  {row['mode']:<5} {row['delay']:>5} {row['success_rate']:>8.0%} {row['mean_steps']:>6.1f} "
            f"{_figure(row['seconds_to_success'], 1):>12} "
            f"{_figure(m['jump_boundary']['max']):>7}/{_figure(m['jump_within']['max']):<7} "
            f"{_figure(m['jump_boundary']['mean']):>7}/{_figure(m['jump_within']['mean']):<7} "
            f"{_figure(m['jerk_boundary']['max'], 0):>8}/{_figure(m['jerk_within']['max'], 0):<8} "
            f"{row['chunks']:>6} {row['chunk']['median_ms']:>9.0f} {row['wall_s']:>7.1f}"
        )
    return "\n".join(lines)
