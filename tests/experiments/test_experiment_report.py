"""kadp-experiment's table: each figure lands in its own column, averaged over the cell's seeds."""

from __future__ import annotations

import pytest

from lerobot_kadp.experiments.grid import results_table, seed_spread


def _result(variant: str, seed: int, success: float, chunk_metrics: dict | None) -> dict:
    return {
        "experiment_task": "PushButtonElbow-v0", "variant": variant, "train_seed": seed,
        "success_rate_percent": success, "eval_episodes": 50, "chunk_metrics": chunk_metrics,
        "training_samples_per_s": 60.0, "contacts": {"episodes": 50, "episodes_with_arm_contact": seed - 1000},
    }


def _metrics(commanded: float, predicted: float) -> dict:
    return {"command_ik_error_mm_mean": commanded, "prediction_ik_error_mm_mean": predicted,
            "inference_s_per_chunk_median": 0.05}


def _row(table: str, variant: str) -> list[str]:
    line = next(line for line in table.splitlines() if line.startswith(f"| PushButtonElbow-v0 | {variant} |"))
    return [cell.strip() for cell in line.strip("|").split("|")]


def test_commanded_and_predicted_ik_errors_are_separate_columns_averaged_over_seeds():
    table = results_table([
        _result("KADP", 1000, 92.0, _metrics(2e-5, 2.6)),
        _result("KADP", 1001, 96.0, _metrics(4e-5, 2.2)),
        _result("KADP w/o KC", 1000, 92.0, _metrics(2.7, 2.7)),
        _result("DP3-Joint", 1000, 96.0, {"inference_s_per_chunk_median": 0.04}),
    ])
    header = [cell.strip() for cell in table.splitlines()[0].strip("|").split("|")]
    commanded, predicted = header.index("IK error mm (commanded)"), header.index("IK error mm (prediction)")
    kadp = _row(table, "KADP")
    assert len(kadp) == len(header)
    assert kadp[header.index("success % (mean ± std)")] == "94 ± 3" and kadp[header.index("per seed")] == "92, 96"
    assert float(kadp[commanded]) == 3e-5 and float(kadp[predicted]) == 2.4
    assert kadp[header.index("episodes with arm-scene contact")] == "1/100"
    assert _row(table, "KADP w/o KC")[commanded] == "2.7"
    joint = _row(table, "DP3-Joint")
    assert joint[commanded] == "-" and joint[predicted] == "-"  # no IK in joint space
    # Variants follow the grid's order, not the alphabet.
    rows = [line.split("|")[2].strip() for line in table.splitlines()[2:]]
    assert rows == ["KADP", "DP3-Joint", "KADP w/o KC"]


def test_the_spread_over_seeds_is_the_sample_standard_deviation_in_table_and_chart():
    """Two seeds at 60% and 96%: the sample std is 25.5 points (the population std would say 18)."""
    mean, spread = seed_spread([60.0, 96.0])
    assert mean == 78.0 and spread == pytest.approx(25.456, abs=1e-3)
    assert seed_spread([92.0]) == (92.0, 0.0)
    table = results_table([_result("DP3-Joint", 1000, 60.0, None), _result("DP3-Joint", 1001, 96.0, None)])
    assert _row(table, "DP3-Joint")[2] == "78 ± 25"
