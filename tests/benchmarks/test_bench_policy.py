"""kadp-bench policy through its real CLI, on tiny settings: figures for every variant, clear errors.

Timings are never compared against thresholds here (shared, noisy machines): only that
every figure exists, is finite and positive, and that the ratios are the ones asked for.
"""

from __future__ import annotations

import pytest

import json
import math

from helpers.cli import run, run_entry_point, script
from helpers.cli import collect

from lerobot_kadp.benchmarks.policy_variants import KADP_VARIANTS, REFERENCE, known_variants
from lerobot_kadp.benchmarks.train_step_parts import PARTS

TINY = ("--steps", "2", "--chunks", "2", "--warmup", "1", "--batch-size", "2", "--frames", "12")


def positive_finite(value: float) -> bool:
    return isinstance(value, float) and math.isfinite(value) and value > 0


def assert_variant_figures(row: dict) -> None:
    for phase in ("preprocess", "train_step", "chunk"):
        assert positive_finite(row[phase]["median_s"]) and positive_finite(row[phase]["p95_s"]), phase
        assert row[phase]["p95_s"] >= row[phase]["median_s"]
    assert positive_finite(row["train_samples_per_s"])
    assert row["parameters"] > 0


@pytest.mark.e2e
def test_every_variant_gets_figures_and_ratios_against_diffusion(tmp_path):
    out = tmp_path / "policy.json"
    done = run(
        script("kadp-bench"), "--json", "--output", str(out), "policy", *TINY,
        "--num-points", "128", "--env-state-points", "16",
    )
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert json.loads(out.read_text()) == figures
    assert list(figures["variants"]) == known_variants()
    for row in figures["variants"].values():
        assert_variant_figures(row)
    assert sorted(figures["ratios_vs_diffusion"]) == sorted(KADP_VARIANTS)
    reference = figures["variants"][REFERENCE]
    for name, ratio in figures["ratios_vs_diffusion"].items():
        assert positive_finite(ratio["train_step"]) and positive_finite(ratio["chunk"])
        row = figures["variants"][name]
        with_preprocess = (row["preprocess"]["median_s"] + row["train_step"]["median_s"]) / (
            reference["preprocess"]["median_s"] + reference["train_step"]["median_s"])
        assert math.isclose(ratio["train_step_with_preprocess"], with_preprocess)
        assert math.isclose(row["train_samples_per_s"],
                            2 / (row["preprocess"]["median_s"] + row["train_step"]["median_s"]))
        assert ratio["meets_target"] == (max(with_preprocess, ratio["chunk"]) <= 1.5)
    assert sorted(figures["chunk_latency_vs_target"]) == sorted(KADP_VARIANTS)
    assert all(positive_finite(r) for r in figures["chunk_latency_vs_target"].values())
    assert figures["targets"] == {"ratio_vs_diffusion": 1.5, "chunk_latency_s": 0.13}
    settings = figures["settings"]
    assert settings["num_points"] == 128 and settings["env_state_points"] == 16 and settings["batch_size"] == 2
    batched = figures["batched_chunks"]
    assert batched["variant"] == "kadp" and sorted(batched["by_batch_size"], key=int) == ["1", "4", "8"]
    for size, row in batched["by_batch_size"].items():
        assert positive_finite(row["median_s"]) and math.isclose(row["per_env_s"], row["median_s"] / int(size))
    assert math.isclose(batched["by_batch_size"]["1"]["vs_separate_chunks"], 1.0)
    parts = figures["kadp_training_step_parts_s"]
    assert list(parts) == ["whole_step", *PARTS, "rest"]
    assert all(positive_finite(parts[name]) for name in ("whole_step", *PARTS))
    assert math.isclose(parts["rest"], parts["whole_step"] - sum(parts[name] for name in PARTS))


@pytest.mark.e2e
def test_a_recorded_dataset_and_a_subset_of_variants(tmp_path):
    root = tmp_path / "pick"
    assert collect(root, "--episodes", "1").returncode == 0
    done = run(
        script("kadp-bench"), "policy", *TINY, "--variants", "kadp", REFERENCE,
        "--dataset-repo-id", "local/test_pick", "--dataset-root", str(root),
    )
    assert done.returncode == 0, done.stderr
    table = done.stdout
    assert "local/test_pick" in table and "128 points" in table
    assert "kadp " in table and "diffusion" in table and "joint" not in table
    assert "vs diffusion" in table and "the paper's 0.13 s" in table
    assert "prep s" in table and "with preprocessing" in table


def test_the_training_step_table_gives_each_part_its_share_of_the_step_and_of_diffusions():
    from lerobot_kadp.benchmarks.train_step_parts import format_training_parts

    medians = {"whole_step": 0.2, "observation_encoder": 0.05, "denoiser": 0.1, "forward_process": 0.01,
               "optimizer": 0.02, "rest": 0.02}
    lines = format_training_parts("kadp", medians, reference_step_s=0.1)
    encoder = next(line for line in lines if "observation_encoder" in line).split()
    assert encoder[1:] == ["50.0", "25%", "50%", "of", "diffusion's"]
    assert len(lines) == 1 + len(PARTS) + 2


def test_unknown_variant_names_the_known_ones():
    done = run_entry_point("kadp-bench", "policy", "--variants", "kadp", "dp4")
    assert done.returncode == 2
    assert "dp4" in done.stderr
    for name in known_variants():
        assert name in done.stderr


def _saved_kadp(folder) -> dict:
    """A real KADP policy folder as lerobot-train writes it (config.json + model.safetensors)."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_kadp.policy.configuration_kadp import KADPConfig
    from lerobot_kadp.policy.modeling_kadp import KADPPolicy

    config = KADPConfig(
        device="cpu",
        input_features={
            "observation.state": PolicyFeature(FeatureType.STATE, (8,)),
            "observation.pointcloud": PolicyFeature(FeatureType.ENV, (128, 3)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (8,))},
    )
    torch.manual_seed(5)
    policy = KADPPolicy(config)
    policy.save_pretrained(folder)
    return {k: v.clone() for k, v in policy.state_dict().items()}


@pytest.mark.e2e
def test_a_trained_checkpoint_is_timed_with_its_own_weights(tmp_path):
    import torch

    from lerobot_kadp.benchmarks.policy import measure
    from lerobot_kadp.benchmarks.policy_batches import collect_env_episodes, sample_batches
    from lerobot_kadp.benchmarks.policy_variants import TRAINED, load_trained_kadp

    saved = _saved_kadp(tmp_path / "model")
    done = run(
        script("kadp-bench"), "--json", "policy", *TINY, "--num-points", "128", "--env-state-points", "16",
        "--variants", "kadp", REFERENCE, "--kadp-checkpoint", str(tmp_path / "model"),
    )
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert list(figures["variants"]) == ["kadp", TRAINED, REFERENCE]
    assert_variant_figures(figures["variants"][TRAINED])
    assert figures["variants"][TRAINED]["checkpoint"] == str(tmp_path / "model")
    assert sorted(figures["ratios_vs_diffusion"]) == sorted(["kadp", TRAINED])

    # The timed training steps change the weights; the chunks are timed with the checkpoint's.
    episodes = collect_env_episodes("PickCube-v0", 12, 128, 0)
    train = sample_batches(episodes, 2, 2, 2, 8, 0)
    obs = [{k: v[:1] for k, v in b.items() if k.startswith("observation.")} for b in train]
    variant = load_trained_kadp(str(tmp_path / "model"), train, obs)
    variant.policy.train(True)
    variant.train_step(0)
    assert any(not torch.equal(variant.policy.state_dict()[k], saved[k]) for k in saved)
    measure([variant], warmup=1, steps=2, chunks=1, seed=0)
    restored = variant.policy.state_dict()
    assert all(torch.equal(restored[k], saved[k]) for k in saved)


def test_a_folder_without_a_saved_policy_is_rejected_before_any_work(tmp_path):
    done = run_entry_point("kadp-bench", "policy", "--kadp-checkpoint", str(tmp_path))
    assert done.returncode == 2
    assert "config.json" in done.stderr and "pretrained_model" in done.stderr
