"""``kadp-bench policy``: KADP's training and sampling cost against LeRobot's Diffusion Policy.

The paper's claim that KADP costs about what a plain diffusion policy costs only means
something when both run in the same process, on the same inputs, under the same machine
noise. So every variant here is built with the same diffusion settings (horizon 8, 2
observation steps, 4 executed actions, 100 training / 10 DDIM steps) and the same U-Net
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
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_kadp.benchmarks.timing import summarize_ms
from lerobot_kadp.feature_keys import POINTCLOUD_KEY

KADP_VARIANTS: dict[str, dict[str, Any]] = {
    "kadp": {},
    "kadp_eager": {"traced_inference": False},
    "kadp_no_kc": {"kinematic_constraints": False},
    "joint": {"action_space": "joint"},
    "ee": {"action_space": "ee"},
    "erj": {"action_space": "erj"},
}
"""KADP variant name -> ``KADPConfig`` overrides (preset ``cpu`` unless overridden)."""

REFERENCE = "diffusion"
"""LeRobot's own Diffusion Policy, the baseline every ratio is taken against."""

TRAINED = "kadp_trained"
"""A trained KADP checkpoint (``--kadp-checkpoint``): its chunks cost what a deployed policy's do,
since the IK's iteration count depends on the predictions."""

CHECKPOINT_FILES = ("config.json", "model.safetensors")
"""What a saved policy folder (``.../checkpoints/last/pretrained_model``) must hold."""


def missing_checkpoint_files(folder: str) -> list[str]:
    """The files of :data:`CHECKPOINT_FILES` that ``folder`` lacks (empty: it can be loaded)."""
    from pathlib import Path

    return [name for name in CHECKPOINT_FILES if not (Path(folder) / name).is_file()]

TARGET_RATIO_VS_DIFFUSION = 1.5
TARGET_CHUNK_LATENCY_S = 0.13
"""The paper's KADP latency per action chunk (RTX 3090); CPU figures are for comparison only."""



def known_variants() -> list[str]:
    return [*KADP_VARIANTS, REFERENCE]


# ---------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Episode:
    """Consecutive frames of one episode: states (T, 8), clouds (T, P, 3), actions (T, 8)."""

    states: np.ndarray
    clouds: np.ndarray
    actions: np.ndarray

    def __len__(self) -> int:
        return len(self.states)


def collect_env_episodes(task: str, frames: int, num_points: int, seed: int) -> list[Episode]:
    """Run the task's scripted expert until ``frames`` frames exist (new episode at each end).

    Real observations matter: the IK of KADP's sampling warm-starts from the observed
    configuration, and random joints or clouds would not cost what the task costs.
    """
    import gymnasium as gym

    import gym_kadp  # noqa: F401  (registers the tasks)
    from gym_kadp.experts.registry import make_expert

    env = gym.make(f"gym_kadp/{task}", num_points=num_points)
    expert = make_expert(task)
    episodes, remaining = [], frames
    try:
        while remaining > 0:
            episode = _expert_episode(env, expert, seed + len(episodes), remaining)
            episodes.append(episode)
            remaining -= len(episode)
    finally:
        env.close()
    return episodes


def _expert_episode(env, expert, seed: int, max_frames: int) -> Episode:
    observation, _ = env.reset(seed=seed)
    expert.reset(env)
    states, clouds, actions = [], [], []
    while len(actions) < max_frames:
        action = expert.act(observation)
        states.append(observation["agent_pos"])
        clouds.append(observation["pointcloud"])
        actions.append(action)
        observation, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return Episode(*(np.asarray(x, dtype=np.float32) for x in (states, clouds, actions)))


def load_dataset_episodes(repo_id: str, root: str | None, frames: int) -> list[Episode]:
    """The first ``frames`` frames of a recorded LeRobotDataset (``kadp-collect`` layout), by episode."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(repo_id, root=root)
    missing = {OBS_STATE, POINTCLOUD_KEY, ACTION} - set(dataset.features)
    if missing:
        raise ValueError(f"dataset {repo_id!r} lacks {sorted(missing)}; it has {sorted(dataset.features)}")
    grouped: dict[int, list[dict]] = {}
    for index in range(min(frames, len(dataset))):
        item = dataset[index]
        grouped.setdefault(int(item["episode_index"]), []).append(item)
    return [
        Episode(*(np.stack([item[key].numpy() for item in items]).astype(np.float32)
                  for key in (OBS_STATE, POINTCLOUD_KEY, ACTION)))
        for items in grouped.values()
    ]


def sample_batches(
    episodes: list[Episode], count: int, batch_size: int, n_obs_steps: int, horizon: int, seed: int
) -> list[dict[str, Tensor]]:
    """``count`` raw batches of windows, as LeRobot's delta indices lay them out.

    A window starting at frame s holds the observations s .. s + n_obs_steps - 1 and the
    actions s .. s + horizon - 1 (the chunk starts at the oldest observation). Windows
    never cross an episode, so no action padding is needed (``action_is_pad`` all False).
    """
    starts = [(e, s) for e, episode in enumerate(episodes) for s in range(len(episode) - horizon + 1)]
    if not starts:
        longest = max((len(e) for e in episodes), default=0)
        raise ValueError(f"need an episode of at least horizon={horizon} frames; the longest has {longest}")
    rng = np.random.default_rng(seed)
    batches = []
    for _ in range(count):
        picks = [starts[i] for i in rng.integers(len(starts), size=batch_size)]
        batches.append(_window_batch(episodes, picks, n_obs_steps, horizon))
    return batches


def _window_batch(episodes: list[Episode], picks: list[tuple[int, int]], n_obs: int, horizon: int) -> dict:
    def stack(field: str, length: int) -> Tensor:
        return torch.from_numpy(np.stack([getattr(episodes[e], field)[s : s + length] for e, s in picks]))

    return {
        OBS_STATE: stack("states", n_obs),
        POINTCLOUD_KEY: stack("clouds", n_obs),
        ACTION: stack("actions", horizon),
        "action_is_pad": torch.zeros(len(picks), horizon, dtype=torch.bool),
    }


# ---------------------------------------------------------------------------- variants
@dataclass
class BenchedPolicy:
    """One variant: its policy, its optimizer, its preprocessing and its view of the shared batches.

    ``raw_train_batches`` / ``raw_observations`` are the shared raw batches; ``preprocess``
    turns one into what the policy reads, and the timed calls use its results.
    """

    name: str
    policy: torch.nn.Module
    optimizer: torch.optim.Optimizer
    grad_clip_norm: float
    raw_train_batches: list[dict[str, Tensor]]
    raw_observations: list[dict[str, Tensor]]
    preprocess: Callable[[dict[str, Tensor]], dict[str, Tensor]]
    acting_state: dict[str, Tensor] | None = None
    """Weights to act with, restored before chunks are timed (a checkpoint's, untouched by the timed training)."""

    def __post_init__(self) -> None:
        self.train_batches = [self.preprocess(batch) for batch in self.raw_train_batches]
        self.observations = [self.preprocess(batch) for batch in self.raw_observations]

    def preprocess_step(self, index: int) -> dict[str, Tensor]:
        return self.preprocess(self.raw_train_batches[index % len(self.raw_train_batches)])

    def restore_acting_state(self) -> None:
        if self.acting_state is not None:
            self.policy.load_state_dict(self.acting_state)

    def train_step(self, index: int) -> None:
        loss, _ = self.policy.forward(self.train_batches[index % len(self.train_batches)])
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self._parameters, self.grad_clip_norm)
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        if hasattr(self.policy, "update"):  # what lerobot-train does after each step (KADP: its EMA)
            self.policy.update()

    def predict_chunk(self, index: int) -> Tensor:
        return self.policy.predict_action_chunk(self.observations[index % len(self.observations)])

    @property
    def _parameters(self) -> list[torch.nn.Parameter]:
        return [p for group in self.optimizer.param_groups for p in group["params"]]

    @property
    def parameter_count(self) -> int:
        return sum(p.numel() for p in self._parameters)


def preset_optimizer(policy, config) -> tuple[torch.optim.Optimizer, float]:
    """(optimizer, gradient-clip norm) of the policy's training preset, as lerobot-train builds them."""
    preset = config.get_optimizer_preset()
    return preset.build(policy.get_optim_params()), preset.grad_clip_norm


def _observation_only(batch: dict[str, Tensor], index: int) -> dict[str, Tensor]:
    """Sample ``index`` of a batch as a batch of one, observations only."""
    return {k: v[index : index + 1] for k, v in batch.items() if k.startswith("observation.")}


def build_kadp(name: str, overrides: dict[str, Any], num_points: int, train: list[dict], obs: list[dict],
               seed: int) -> BenchedPolicy:
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_kadp.policy.configuration_kadp import KADPConfig
    from lerobot_kadp.policy.modeling_kadp import KADPPolicy

    config = KADPConfig(
        device="cpu",
        input_features={
            OBS_STATE: PolicyFeature(FeatureType.STATE, (8,)),
            POINTCLOUD_KEY: PolicyFeature(FeatureType.ENV, (num_points, 3)),
        },
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
        **overrides,
    )
    torch.manual_seed(seed)
    policy = KADPPolicy(config)
    return BenchedPolicy(name, policy, *preset_optimizer(policy, config), train, obs, kadp_preprocessing(config))


def kadp_preprocessing(config) -> Callable[[dict[str, Tensor]], dict[str, Tensor]]:
    """Batch -> batch through KADP's saved preprocessor step for ``config``, as the pipeline runs it."""
    from lerobot.processor.converters import batch_to_transition, transition_to_batch

    from lerobot_kadp.policy.processor_kadp import KADPArmFeaturesProcessorStep

    step = KADPArmFeaturesProcessorStep.from_config(config)

    def preprocess(batch: dict[str, Tensor]) -> dict[str, Tensor]:
        return transition_to_batch(step(batch_to_transition(batch)))

    return preprocess


def load_trained_kadp(checkpoint: str, train: list[dict], obs: list[dict]) -> BenchedPolicy:
    """A saved KADP policy (a ``pretrained_model`` folder), timed like the other variants.

    Its training steps use its own optimizer preset; its chunks are timed with the
    checkpoint's weights, restored after the timed training steps have changed them.
    """
    import copy

    from lerobot_kadp.policy.modeling_kadp import KADPPolicy

    missing = missing_checkpoint_files(checkpoint)
    if missing:
        raise ValueError(f"{checkpoint} must be a saved KADP policy folder; missing {missing}")
    policy = KADPPolicy.from_pretrained(checkpoint)
    policy.config.device = "cpu"
    policy.to("cpu")
    state = copy.deepcopy(policy.state_dict())
    return BenchedPolicy(TRAINED, policy, *preset_optimizer(policy, policy.config), train, obs,
                         kadp_preprocessing(policy.config), acting_state=state)


def reference_config_kwargs(kadp_config) -> dict[str, Any]:
    """DiffusionConfig settings that mirror a KADP config: same schedules, sizes and chunking."""
    return {
        "n_obs_steps": kadp_config.n_obs_steps,
        "horizon": kadp_config.horizon,
        "n_action_steps": kadp_config.n_action_steps,
        "down_dims": tuple(kadp_config.down_dims),
        "kernel_size": kadp_config.kernel_size,
        "n_groups": kadp_config.n_groups,
        "diffusion_step_embed_dim": 64,  # KADP's U-Net step embedding width
        "num_train_timesteps": kadp_config.num_train_timesteps,
        "num_inference_steps": kadp_config.num_inference_steps,
        "beta_schedule": kadp_config.beta_schedule,
        "noise_scheduler_type": "DDIM",
        "pretrained_backbone_weights": None,  # no images: nothing to download
    }


def build_reference(env_points: int, train: list[dict], obs: list[dict], seed: int,
                    preprocess: Callable[[dict[str, Tensor]], dict[str, Tensor]]) -> BenchedPolicy:
    """LeRobot's DiffusionPolicy on normalised state + flattened, downsampled cloud."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    config = DiffusionConfig(
        device="cpu",
        input_features={
            OBS_STATE: PolicyFeature(FeatureType.STATE, (8,)),
            OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (env_points * 3,)),
        },
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (8,))},
        **reference_config_kwargs(KADPConfig(device="cpu")),
    )
    torch.manual_seed(seed)
    policy = DiffusionPolicy(config)
    return BenchedPolicy(REFERENCE, policy, *preset_optimizer(policy, config), train, obs, preprocess)


class ReferenceInputs:
    """Turns the shared raw batches into what LeRobot's diffusion policy reads after its processors.

    Min/max statistics (to [-1, 1], LeRobot's MIN_MAX) come from all the frames used, as
    a dataset's statistics would; the cloud is downsampled to fixed, evenly spread indices.
    """

    def __init__(self, episodes: list[Episode], env_points: int) -> None:
        num_points = episodes[0].clouds.shape[1]
        if not 1 <= env_points <= num_points:
            raise ValueError(f"--env-state-points must be in [1, {num_points}], got {env_points}")
        self.indices = torch.from_numpy(np.linspace(0, num_points - 1, env_points).round().astype(np.int64))
        states = np.concatenate([e.states for e in episodes])
        actions = np.concatenate([e.actions for e in episodes])
        clouds = np.concatenate([e.clouds[:, self.indices.numpy()].reshape(len(e), -1) for e in episodes])
        self.stats = {key: (torch.from_numpy(x.min(0)), torch.from_numpy(x.max(0)))
                      for key, x in ((OBS_STATE, states), (ACTION, actions), (OBS_ENV_STATE, clouds))}

    def _normalise(self, key: str, x: Tensor) -> Tensor:
        low, high = self.stats[key]
        return (x - low) / (high - low).clamp(min=1e-8) * 2.0 - 1.0

    def __call__(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        cloud = batch[POINTCLOUD_KEY][:, :, self.indices].flatten(-2)
        converted = {
            OBS_STATE: self._normalise(OBS_STATE, batch[OBS_STATE]),
            OBS_ENV_STATE: self._normalise(OBS_ENV_STATE, cloud),
        }
        if ACTION in batch:
            converted[ACTION] = self._normalise(ACTION, batch[ACTION])
            converted["action_is_pad"] = batch["action_is_pad"]
        return converted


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
    """Build the shared data and every requested variant, time them together, return the figures."""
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
    obs = [_observation_only(batch, 0) for batch in single]
    built = [build_kadp(name, KADP_VARIANTS[name], num_points, train, obs, seed)
             for name in variants if name in KADP_VARIANTS]
    if kadp_checkpoint is not None:
        built.append(load_trained_kadp(kadp_checkpoint, train, obs))
    if REFERENCE in variants:
        convert = ReferenceInputs(episodes, env_state_points)
        built.append(build_reference(env_state_points, train, obs, seed, convert))
    timings = measure(built, warmup, steps, chunks, seed)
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
    for name, ratio in figures["chunk_latency_vs_target"].items():
        lines.append(
            f"  {name:<12} chunk {figures['variants'][name]['chunk']['median_s']:.3f} s = x{ratio:.2f} the paper's "
            f"{targets['chunk_latency_s']} s (RTX 3090)"
        )
    return "\n".join(lines)
