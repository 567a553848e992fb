"""The command each grid cell runs: the variant's flags, and the demonstrations it shares."""

from __future__ import annotations

from pathlib import Path

from lerobot_kadp.experiments.grid import Cell, data_folder, grid, quickstart_command
from lerobot_kadp.experiments.recipes import CAMERA_VARIANTS, VARIANTS, recorded_cameras


def test_point_cloud_and_camera_variants_share_the_same_episodes_in_two_recordings(tmp_path):
    cloud = Cell("PushButtonElbow-v0", "KADP", 1000)
    act = Cell("PushButtonElbow-v0", "LeRobot-ACT", 1000)
    assert data_folder(tmp_path, cloud) == tmp_path / "PushButtonElbow-v0" / "data"
    assert data_folder(tmp_path, act) == tmp_path / "PushButtonElbow-v0" / "data_cameras"
    command = quickstart_command(tmp_path, act, {"steps": 10, "batch_size": 8})
    assert command[command.index("--batch-size") + 1] == "8"
    assert Path(command[0]).name == "kadp-quickstart"
    assert command[command.index("--cameras") + 1] == "front,wrist"
    assert command[command.index("--data") + 1] == str(data_folder(tmp_path, act))
    assert "--policy-arg=--policy.type=act" in command and command[command.index("--steps") + 1] == "10"
    assert "--cameras" not in quickstart_command(tmp_path, cloud, {})
    noisy = quickstart_command(tmp_path, act, {"action_noise": 0.03})
    assert noisy[noisy.index("--action-noise") + 1] == "0.03"
    # A cell run again continues the training its killed launch left (same command), else replaces it.
    assert {"--resume-training", "--overwrite-training"} <= set(command) and "--reuse-training" not in command


def test_the_fixed_camera_variants_read_the_camera_their_task_records():
    """Where the front camera does not show the objects (hidden, or too small), the recording and the policy take another."""
    assert recorded_cameras("PushButtonElbow-v0") == ("front", "wrist")
    assert recorded_cameras("PutCubeInCabinet-v0") == ("workspace", "wrist")
    assert recorded_cameras("SO101PickCube-v0") == ("workspace", "wrist")
    for task, camera in (("PushButtonElbow-v0", "front"), ("PutCubeInCabinet-v0", "workspace"),
                         ("SO101PushButtonElbow-v0", "workspace")):
        for variant in ("KADP-RGB-Front", "Joint-RGB-Front"):
            command = quickstart_command(Path("grid"), Cell(task, variant, 1000), {})
            assert command[command.index("--cameras") + 1] == f"{camera},wrist"
            assert f"--policy-arg=--policy.cameras=[{camera}]" in command
            assert not any("{" in arg for arg in command)


def test_every_camera_variant_is_a_known_variant_and_the_grid_accepts_it():
    assert CAMERA_VARIANTS <= set(VARIANTS)
    cells = grid(["PushButtonElbow-v0"], sorted(CAMERA_VARIANTS), [1000, 1001])
    assert len(cells) == 2 * len(CAMERA_VARIANTS)
    assert {c.variant for c in cells} == CAMERA_VARIANTS


def test_the_lerobot_variants_flags_are_valid_settings_of_lerobots_own_policies():
    """Each LeRobot variant's flags build LeRobot's config (its own checks run), with the settings asked for."""
    import draccus
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    configs = {"act": ACTConfig, "diffusion": DiffusionConfig}
    for name, flags in VARIANTS.items():
        if not name.startswith("LeRobot-"):
            continue
        policy_type = next(flag.split("=", 1)[1] for flag in flags if flag.startswith("--policy.type="))
        args = [flag.replace("--policy.", "--") for flag in flags if not flag.startswith("--policy.type=")]
        config = draccus.parse(configs[policy_type], args=args)
        for flag in args:
            key, value = flag.removeprefix("--").split("=", 1)
            assert str(getattr(config, key)).replace(" ", "").strip("()[]") == value.strip("[]"), (name, key)


def test_publish_copies_results_report_and_charts_whole(tmp_path):
    import json
    import shutil

    from helpers.cli import run, run_entry_point, script

    committed = sorted((Path(__file__).resolve().parents[2] / "docs/results/experiment/results").glob(
        "PushButtonElbow-v0__*.json"))[:3]
    grid_folder, dest = tmp_path / "grid", tmp_path / "docs"
    (grid_folder / "results").mkdir(parents=True)
    for result in committed:
        shutil.copy(result, grid_folder / "results" / result.name)
    done = run(script("kadp-experiment"), "publish", "--output", str(grid_folder), "--dest", str(dest))
    assert done.returncode == 0, done.stderr[-2000:]
    assert sorted(p.name for p in (dest / "results").iterdir()) == [p.name for p in committed]
    assert json.loads((dest / "results" / committed[0].name).read_text()) == json.loads(committed[0].read_text())
    assert "PushButtonElbow-v0" in (dest / "results.md").read_text() and (dest / "success.png").is_file()
    assert not list(dest.rglob("*.partial"))
    assert f"copied {len(committed)} results, 0 strips" in done.stdout
    refused = run_entry_point("kadp-experiment", "publish", "--output", str(tmp_path / "nothing"), "--dest", str(dest))
    assert refused.returncode == 2 and "not a kadp-experiment grid" in refused.stderr


def test_reusing_a_cells_training_needs_the_run_to_have_finished(tmp_path):
    """A training killed midway is resumed, not evaluated as if it had finished."""
    from helpers.training_runs import write_checkpoint

    cell = Cell("PushButtonElbow-v0", "KADP", 1000)
    train_dir = tmp_path / cell.task / cell.name / "train"
    write_checkpoint(train_dir, 2000, steps=4000)
    assert "--reuse-training" not in quickstart_command(tmp_path, cell, {}, reuse_training=True)
    write_checkpoint(train_dir, 4000, steps=4000)
    assert "--reuse-training" in quickstart_command(tmp_path, cell, {}, reuse_training=True)
