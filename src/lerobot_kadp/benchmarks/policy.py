"""``kadp-bench policy``: KADP's training and sampling cost against LeRobot's Diffusion Policy.

The paper's claim that KADP costs about what a plain diffusion policy costs only means
something when both run in the same process, on the same inputs, under the same machine
noise. So every variant here is built with the same diffusion settings (horizon 8, 2
observation steps, 4 executed actions, 100 training steps, the preset's DDIM steps) and the same U-Net
widths (those of the KADP config's preset), and is timed on the SAME batches, built from
real observations of a scripted expert (or read from a recorded dataset), with the timed
calls of all variants interleaved round by round (the order rotates every round).

What one timed call contains:

* training step: ``policy.forward`` (loss) + ``backward`` + gradient clipping (as
  ``lerobot-train`` does) + a step of the policy's own optimizer preset, built as
  ``lerobot-train`` builds it (KADP: AdamW with PyTorch's fused kernel; LeRobot's
  diffusion: its Adam preset, PyTorch's default per-tensor loop), on a batch of
  ``batch_size`` windows;
* action chunk: ``policy.predict_action_chunk`` for one (1, n_obs_steps, ...) observation:
  every DDIM step of the network and whatever turns its output into joint commands: for
  KADP in node space the batched IK of Algorithm 2 and the final IK, for ``ee`` / ``erj``
  the IK from the generated pose, for ``joint`` only the de-normalisation.

``kadp_eager`` is ``kadp`` with ``traced_inference=False``: its chunk shows what the traced
U-Net saves, in the same run.

``--kadp-checkpoint`` adds a trained KADP policy (``kadp_trained``): how many iterations
the IK of the reverse process takes depends on what the network predicts, so a trained
policy's chunk latency is the one a deployment sees (on PickCube it came out within a few
percent of the freshly initialised policy's).

Each variant's preprocessing is timed on its own, not inside the training step: KADP's
is its saved preprocessor step (``kadp_arm_features_processor``: FK of state and action,
farthest point sampling of the cloud, the workspace map), LeRobot diffusion's the min/max
normalisation its processors apply and the cloud's downsampling to a fixed set of points,
flattened into ``observation.environment_state`` (it has no point encoder, and a full
1024-point cloud would make its conditioning vector 6k wide). Training steps and chunks
then run on the preprocessed batches, as ``lerobot-train`` and ``lerobot-eval`` run them;
the ratios are printed with and without the preprocessing. Data loading and batch
assembly are not timed. Both return the ``n_action_steps`` executed actions and both
denoise the full horizon.

Batched chunks: lerobot-eval's vector envs ask for one chunk for B envs at once, each from
its own observation. For KADP (the trained checkpoint when given) the chunk is also timed at
each of ``chunk_batch_sizes`` on B different observations, with its ratio to B chunks of one.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import Tensor


from lerobot_kadp.benchmarks.policy_batches import collect_env_episodes, load_dataset_episodes, sample_batches
from lerobot_kadp.benchmarks.policy_variants import (
    KADP_VARIANTS,
    REFERENCE,
    TRAINED,
    BenchedPolicy,
    ReferenceInputs,
    build_kadp,
    build_reference,
    known_variants,
    load_trained_kadp,
    observation_only,
)
from lerobot_kadp.benchmarks.timing import summarize_ms
from lerobot_kadp.benchmarks.train_step_parts import format_training_parts, measure_training_parts

TARGET_RATIO_VS_DIFFUSION = 1.5
TARGET_CHUNK_LATENCY_S = 0.13
"""The paper's KADP latency per action chunk (RTX 3090); CPU figures are for comparison only."""


# ---------------------------------------------------------------------------- timing
def time_round_robin(functions: dict[str, Callable[[int], Any]], count: int) -> dict[str, np.ndarray]:
    """Seconds per call of each function for call indices 0..count-1, one call each per round.

    The many-function form of ``timing.time_interleaved``: every round calls every
    function once on the same index, and the order rotates each round, so that slow
    spells of a shared machine and cache effects of running after another variant are
    spread evenly over all of them.
    """
    names = list(functions)
    durations: dict[str, list[float]] = {name: [] for name in names}
    for index in range(count):
        shift = index % len(names)
        for name in names[shift:] + names[:shift]:
            start = time.perf_counter()
            functions[name](index)
            durations[name].append(time.perf_counter() - start)
    return {name: np.asarray(values) for name, values in durations.items()}


def _summary_s(durations: np.ndarray) -> dict[str, float]:
    return {key.replace("_ms", "_s"): value / 1e3 for key, value in summarize_ms(durations).items()}


def _set_mode(variants: list[BenchedPolicy], train: bool) -> None:
    for variant in variants:
        variant.policy.train(train)
        if not train:
            variant.restore_acting_state()
            variant.policy.reset()


def measure_batched_chunks(
    variant: BenchedPolicy, sizes: tuple[int, ...], chunks: int, warmup: int
) -> dict[int, dict[str, float]]:
    """Chunk time of ``variant`` at each batch size, on batches of different observations, interleaved."""
    observations = variant.observations

    def batched(size: int) -> Callable[[int], Tensor]:
        def chunk(index: int) -> Tensor:
            picks = [observations[(index * size + k) % len(observations)] for k in range(size)]
            keys = [key for key, value in picks[0].items() if isinstance(value, Tensor)]
            return variant.policy.predict_action_chunk({key: torch.cat([p[key] for p in picks]) for key in keys})
        return chunk

    functions = {str(size): batched(size) for size in sizes}
    with torch.no_grad():
        for function in functions.values():
            for index in range(warmup):
                function(index)
        timings = time_round_robin(functions, chunks)
    single = float(np.median(timings[str(min(sizes))])) / min(sizes)
    return {
        size: {**_summary_s(timings[str(size)]), "per_env_s": float(np.median(timings[str(size)])) / size,
               "vs_separate_chunks": float(np.median(timings[str(size)])) / (size * single)}
        for size in sizes
    }


def measure(variants: list[BenchedPolicy], warmup: int, steps: int, chunks: int, seed: int) -> dict[str, dict]:
    """Warm up, then time preprocessing, training steps and action chunks of all variants, interleaved."""
    with torch.no_grad():
        for variant in variants:
            for index in range(warmup):
                variant.preprocess_step(index)
        preprocess = time_round_robin({v.name: v.preprocess_step for v in variants}, steps)
    _set_mode(variants, train=True)
    for variant in variants:
        for index in range(warmup):
            variant.train_step(index)
    torch.manual_seed(seed)
    train = time_round_robin({v.name: v.train_step for v in variants}, steps)
    _set_mode(variants, train=False)
    with torch.no_grad():
        for variant in variants:
            for index in range(warmup):
                variant.predict_chunk(index)
        torch.manual_seed(seed)
        chunk = time_round_robin({v.name: v.predict_chunk for v in variants}, chunks)
    return {
        name: {"preprocess": _summary_s(preprocess[name]), "train_step": _summary_s(train[name]),
               "chunk": _summary_s(chunk[name])}
        for name in train
    }


# ---------------------------------------------------------------------------- the run
def run_policy_benchmark(
    variants: list[str],
    batch_size: int = 16,
    steps: int = 20,
    chunks: int = 20,
    warmup: int = 3,
    frames: int = 48,
    num_points: int = 1024,
    env_state_points: int = 64,
    task: str = "PickCube-v0",
    dataset_repo_id: str | None = None,
    dataset_root: str | None = None,
    seed: int = 0,
    kadp_checkpoint: str | None = None,
    chunk_batch_sizes: tuple[int, ...] = (1, 4, 8),
) -> dict:
    """Build the shared data and every requested variant, time them together, return the figures.

    One function on purpose: it is the measurement protocol, read top to bottom; the order of
    the timed calls is part of what it measures.
    """
    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    unknown = sorted(set(variants) - set(known_variants()))
    if unknown:
        raise ValueError(f"unknown variants {unknown}; known: {known_variants()}")
    started = time.perf_counter()
    if dataset_repo_id is not None:
        episodes = load_dataset_episodes(dataset_repo_id, dataset_root, frames)
        source = {"dataset_repo_id": dataset_repo_id, "dataset_root": dataset_root}
    else:
        episodes = collect_env_episodes(task, frames, num_points, seed)
        source = {"task": task}
    shared = KADPConfig(device="cpu")
    num_points = int(episodes[0].clouds.shape[1])
    train = sample_batches(episodes, max(steps, warmup), batch_size, shared.n_obs_steps, shared.horizon, seed)
    single = sample_batches(episodes, max(chunks, warmup), 1, shared.n_obs_steps, shared.horizon, seed + 1)
    obs = [observation_only(batch, 0) for batch in single]
    built = [build_kadp(name, KADP_VARIANTS[name], num_points, train, obs, seed)
             for name in variants if name in KADP_VARIANTS]
    if kadp_checkpoint is not None:
        # The same diffusion settings as every other variant, its sampling steps included.
        built.append(load_trained_kadp(kadp_checkpoint, train, obs, shared.num_inference_steps))
    if REFERENCE in variants:
        convert = ReferenceInputs(episodes, env_state_points)
        built.append(build_reference(env_state_points, train, obs, seed, convert))
    timings = measure(built, warmup, steps, chunks, seed)
    kadp = next((v for v in built if v.name == "kadp"), None)
    training_parts = None if kadp is None else measure_training_parts(kadp, steps, warmup)
    batched_name, batched = None, {}
    acting = [v for v in built if v.name in (TRAINED, "kadp")]
    if acting and chunk_batch_sizes:
        target = acting[-1]  # the trained checkpoint when there is one (measure() left it acting)
        batched_name, batched = target.name, measure_batched_chunks(target, tuple(chunk_batch_sizes), chunks, warmup)
    rows = {}
    for variant in built:
        row = timings[variant.name]
        row["train_samples_per_s"] = batch_size / _with_preprocess_s(row)
        row["parameters"] = variant.parameter_count
        row["overrides"] = KADP_VARIANTS.get(variant.name, {})
        if variant.name == TRAINED:
            row["checkpoint"] = kadp_checkpoint
        rows[variant.name] = row
    return {
        "settings": {
            **source, "frames": sum(len(e) for e in episodes), "episodes": len(episodes),
            "num_points": num_points, "env_state_points": env_state_points if REFERENCE in variants else None,
            "batch_size": batch_size, "train_steps": steps, "chunks": chunks, "warmup": warmup,
            "threads": torch.get_num_threads(), "seed": seed, "preset": shared.preset,
            "down_dims": list(shared.down_dims), "horizon": shared.horizon, "n_obs_steps": shared.n_obs_steps,
            "n_action_steps": shared.n_action_steps, "num_inference_steps": shared.num_inference_steps,
        },
        "variants": rows,
        "batched_chunks": {"variant": batched_name, "by_batch_size": batched},
        "kadp_training_step_parts_s": training_parts,
        "ratios_vs_diffusion": _ratios(rows),
        "targets": {"ratio_vs_diffusion": TARGET_RATIO_VS_DIFFUSION, "chunk_latency_s": TARGET_CHUNK_LATENCY_S},
        "chunk_latency_vs_target": {
            name: row["chunk"]["median_s"] / TARGET_CHUNK_LATENCY_S for name, row in rows.items() if name != REFERENCE
        },
        "seconds": round(time.perf_counter() - started, 1),
    }


def _ratios(rows: dict[str, dict]) -> dict[str, dict]:
    """Median train-step (without / with preprocessing) and chunk time of each variant over the reference's.

    The target counts the training step with its preprocessing, since lerobot-train runs the
    preprocessor in its training loop. Empty without the reference.
    """
    if REFERENCE not in rows:
        return {}
    reference = rows[REFERENCE]
    ratios = {}
    for name, row in rows.items():
        if name == REFERENCE:
            continue
        train = row["train_step"]["median_s"] / reference["train_step"]["median_s"]
        with_preprocess = _with_preprocess_s(row) / _with_preprocess_s(reference)
        chunk = row["chunk"]["median_s"] / reference["chunk"]["median_s"]
        ratios[name] = {"train_step": train, "train_step_with_preprocess": with_preprocess, "chunk": chunk,
                        "meets_target": max(with_preprocess, chunk) <= TARGET_RATIO_VS_DIFFUSION}
    return ratios


def _with_preprocess_s(row: dict) -> float:
    return row["preprocess"]["median_s"] + row["train_step"]["median_s"]


def format_policy_table(figures: dict) -> str:
    settings = figures["settings"]
    source = settings.get("task") or settings.get("dataset_repo_id")
    lines = [
        f"kadp-bench policy: {source}, {settings['frames']} frames, {settings['num_points']} points, "
        f"batch {settings['batch_size']}, {settings['train_steps']} train steps / {settings['chunks']} chunks "
        f"per variant (interleaved), {settings['threads']} thread(s), preset {settings['preset']} "
        f"U-Net {tuple(settings['down_dims'])}, {settings['num_inference_steps']} DDIM steps",
        f"  {'variant':<12} {'prep s':>8} {'train step s':>13} {'p95':>8} {'samples/s':>10} {'chunk s':>9} "
        f"{'p95':>8} {'params':>10}",
    ]
    for name, row in figures["variants"].items():
        lines.append(
            f"  {name:<12} {row['preprocess']['median_s']:>8.4f} {row['train_step']['median_s']:>13.4f} "
            f"{row['train_step']['p95_s']:>8.4f} "
            f"{row['train_samples_per_s']:>10.1f} {row['chunk']['median_s']:>9.4f} {row['chunk']['p95_s']:>8.4f} "
            f"{row['parameters']:>10,}"
        )
    targets = figures["targets"]
    ratios = figures["ratios_vs_diffusion"]
    if ratios:
        lines.append(f"  vs {REFERENCE} (medians; target <= {targets['ratio_vs_diffusion']} for the training step "
                     "with its preprocessing and for the chunk; samples/s include preprocessing):")
        for name, ratio in ratios.items():
            lines.append(
                f"    {name:<12} train step x{ratio['train_step']:.2f} "
                f"(x{ratio['train_step_with_preprocess']:.2f} with preprocessing)  chunk x{ratio['chunk']:.2f}"
                + ("" if ratio["meets_target"] else "  above target")
            )
    batched = figures.get("batched_chunks") or {}
    if batched.get("by_batch_size"):
        lines.append(f"  {batched['variant']} chunk for B envs at once (B different observations; "
                     "ratio to B chunks of one):")
        for size, row in batched["by_batch_size"].items():
            lines.append(f"    B={size:<3} {row['median_s']:.3f} s  ({row['per_env_s']:.3f} s per env, "
                         f"x{row['vs_separate_chunks']:.2f} of {size} separate chunks)")
    parts = figures.get("kadp_training_step_parts_s")
    if parts:
        reference = figures["variants"].get(REFERENCE)
        lines += format_training_parts("kadp", parts, reference["train_step"]["median_s"] if reference else None)
    for name, ratio in figures["chunk_latency_vs_target"].items():
        lines.append(
            f"  {name:<12} chunk {figures['variants'][name]['chunk']['median_s']:.3f} s = x{ratio:.2f} the paper's "
            f"{targets['chunk_latency_s']} s (RTX 3090)"
        )
    return "\n".join(lines)
