"""``kadp-bench rollout``: where the time of a control step goes, chunk by chunk.

A trained checkpoint runs the loop ``lerobot-eval`` runs (LeRobot's observation conversion,
the env and policy processors, ``select_action``, the postprocessor, the vector env's step)
on ``B`` gym_kadp envs at once, for each batch size and each number of DDIM steps asked for.
Every control step is timed in its parts, and the policy's own stages
(:mod:`lerobot_kadp.stage_timing`: observation encoder, denoiser calls, IK) inside
``select_action``. The figures are medians over the steps that computed a chunk (the others
pop a queued action and cost little; their median is given beside), after ``warmup``
chunks (the first traces the network for its batch shape).

``sampling other`` is what ``select_action`` spent outside the marked stages: the DDIM
scheduler steps, FK of the iterate, normalisation, the safety rule, the queue.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_kadp.benchmarks.timing import summarize_ms
from lerobot_kadp.stage_timing import STAGES, recording

STEP_PARTS: tuple[str, ...] = ("preprocess", "select_action", "postprocess", "env_step")
"""The parts of one control step, in the order lerobot-eval runs them."""

CHUNK_COLUMNS: tuple[str, ...] = (*STAGES, "sampling_other", "postprocess", "preprocess", "env_step", "whole_step")
"""The per-chunk figures, in the printed order."""


def env_config_of(checkpoint: str | Path, task: str | None = None) -> Any:
    """The ``kadp`` env config the checkpoint was trained beside (its ``train_config.json``),
    with ``task`` overriding its task; without one, ``task``'s env with the cloud size the
    policy reads.

    Raises:
        ValueError: no env in the training config and no ``task``.
    """
    from lerobot_kadp.envs.configs import KADPEnvConfig

    saved_path = Path(checkpoint) / "train_config.json"
    saved = json.loads(saved_path.read_text()).get("env") if saved_path.is_file() else None
    if not saved and task is None:
        raise ValueError(f"{checkpoint} has no env in train_config.json: pass --task")
    fields = {f.name for f in dataclasses.fields(KADPEnvConfig) if f.init} - {"features", "features_map"}
    settings = {k: tuple(v) if isinstance(v, list) else v for k, v in (saved or {}).items() if k in fields}
    settings.pop("episode_log", None)
    if task is not None:
        settings["task"] = task
    if not saved:
        from lerobot_kadp.feature_keys import POINTCLOUD_KEY

        cloud = json.loads((Path(checkpoint) / "config.json").read_text())["input_features"].get(POINTCLOUD_KEY)
        if cloud is not None:
            settings["num_points"] = int(cloud["shape"][0])
    return KADPEnvConfig(**settings)


def _load(checkpoint: str | Path, num_inference_steps: int) -> tuple[Any, Any, Any]:
    """(policy, preprocessor, postprocessor) of the checkpoint, sampling with ``num_inference_steps``."""
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_kadp.policy.configuration_kadp import KADPConfig
    from lerobot_kadp.policy.modeling_kadp import KADPPolicy

    config = KADPConfig.from_pretrained(checkpoint)
    config.num_inference_steps = num_inference_steps
    config.device = "cpu"
    policy = KADPPolicy.from_pretrained(checkpoint, config=config)
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy.config, pretrained_path=str(checkpoint), preprocessor_overrides={"device_processor": {"device": "cpu"}}
    )
    return policy, preprocessor, postprocessor


def _task_descriptions(env: Any) -> list[str]:
    for attribute in ("task_description", "task"):
        try:
            return list(env.call(attribute))
        except (AttributeError, NotImplementedError):
            continue
    return [""] * env.num_envs


def time_rollout(
    policy: Any, preprocessor: Any, postprocessor: Any, env_config: Any, batch_size: int, chunks: int, warmup: int,
    seed: int,
) -> dict[str, Any]:
    """Run lerobot-eval's control loop on ``batch_size`` envs until ``warmup + chunks`` chunks were
    computed; returns the per-chunk figures (ms) and the median step without a chunk."""
    from lerobot.envs.factory import make_env, make_env_pre_post_processors
    from lerobot.envs.utils import preprocess_observation

    env_preprocessor, env_postprocessor = make_env_pre_post_processors(env_cfg=env_config, policy_cfg=policy.config)
    envs = make_env(env_config, n_envs=batch_size)
    env = next(iter(next(iter(envs.values())).values()))
    rows: list[dict[str, float]] = []
    queued_steps: list[float] = []
    seen = 0
    try:
        observation, _ = env.reset(seed=[seed + k for k in range(batch_size)])
        policy.reset()
        while seen < warmup + chunks:
            parts: dict[str, float] = {}
            start = time.perf_counter()
            batch = preprocess_observation(observation)
            batch["task"] = _task_descriptions(env)
            batch = preprocessor(env_preprocessor(batch))
            parts["preprocess"] = time.perf_counter() - start
            mark = time.perf_counter()
            with recording() as stages, torch.inference_mode():
                action = policy.select_action(batch)
            parts["select_action"] = time.perf_counter() - mark
            mark = time.perf_counter()
            action = env_postprocessor({"action": postprocessor(action)})["action"].to("cpu").numpy()
            parts["postprocess"] = time.perf_counter() - mark
            mark = time.perf_counter()
            observation, *_ = env.step(action)
            parts["env_step"] = time.perf_counter() - mark
            whole = sum(parts.values())
            if not stages:
                queued_steps.append(whole)
                continue
            seen += 1
            if seen <= warmup:
                continue
            row = {name: stages.get(name, 0.0) for name in STAGES}
            row["sampling_other"] = parts["select_action"] - sum(row.values())
            rows.append({**row, **{k: parts[k] for k in ("postprocess", "preprocess", "env_step")}, "whole_step": whole})
    finally:
        env.close()
    return {
        "chunks": len(rows),
        "per_chunk_ms": {name: summarize_ms(np.asarray([r[name] for r in rows])) for name in CHUNK_COLUMNS},
        "step_without_chunk_ms": summarize_ms(np.asarray(queued_steps)) if queued_steps else None,
    }


def run_rollout_benchmark(
    checkpoint: str,
    task: str | None = None,
    batch_sizes: tuple[int, ...] = (1, 8),
    inference_steps: tuple[int, ...] | None = None,
    chunks: int = 20,
    warmup: int = 2,
    seed: int = 1000,
) -> dict:
    """Every (DDIM steps, batch size) pair, timed as :func:`time_rollout` does: the figures as a dict.

    ``inference_steps`` defaults to the checkpoint's own ``num_inference_steps``.
    """
    import gym_kadp  # noqa: F401  (registers the tasks)

    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    env_config = env_config_of(checkpoint, task)
    saved_steps = KADPConfig.from_pretrained(checkpoint).num_inference_steps
    started = time.perf_counter()
    runs = []
    for steps in inference_steps or (saved_steps,):
        policy, preprocessor, postprocessor = _load(checkpoint, steps)
        for size in batch_sizes:
            torch.manual_seed(seed)
            figures = time_rollout(policy, preprocessor, postprocessor, env_config, size, chunks, warmup, seed)
            runs.append({"num_inference_steps": steps, "batch_size": size, **figures})
    return {
        "settings": {
            "checkpoint": str(checkpoint), "task": env_config.task, "obs_type": env_config.obs_type,
            "num_points": env_config.num_points, "chunks": chunks, "warmup": warmup, "seed": seed,
            "threads": torch.get_num_threads(), "saved_num_inference_steps": saved_steps,
            "n_action_steps": policy.config.n_action_steps, "action_space": policy.config.action_space,
        },
        "runs": runs,
        "seconds": round(time.perf_counter() - started, 1),
    }


def format_rollout_table(figures: dict) -> str:
    s = figures["settings"]
    lines = [
        (f"kadp-bench rollout: {s['checkpoint']} ({s['action_space']}), {s['task']} ({s['obs_type']}), "
         f"{s['chunks']} chunks per row after {s['warmup']}, {s['threads']} thread(s); medians in ms per chunk"),
        "  " + f"{'DDIM':>4} {'B':>3} " + " ".join(f"{name.replace('_', ' '):>13}" for name in CHUNK_COLUMNS)
        + f" {'step w/o chunk':>14}",
    ]
    for run in figures["runs"]:
        cells = " ".join(f"{run['per_chunk_ms'][name]['median_ms']:>13.1f}" for name in CHUNK_COLUMNS)
        queued = run["step_without_chunk_ms"]
        lines.append(f"  {run['num_inference_steps']:>4} {run['batch_size']:>3} {cells} "
                     f"{'-' if queued is None else format(queued['median_ms'], '.1f'):>14}")
    return "\n".join(lines)
