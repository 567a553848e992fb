"""kadp-quickstart end to end on a tiny budget: demos -> lerobot-train -> lerobot-eval."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time

import pytest

from helpers.cli import run, run_entry_point, script


@pytest.mark.e2e
def test_quickstart_records_trains_evaluates_and_reports(tmp_path):
    out = tmp_path / "qs"
    done = run(
        script("kadp-quickstart"), "--episodes", "1", "--num-points", "64", "--steps", "2", "--seed", "3",
        "--batch-size", "2", "--eval-episodes", "1", "--output", str(out), timeout=900,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["task"] == "PickCube-v0" and result["eval_episodes"] == 1
    assert 0.0 <= result["success_rate_percent"] <= 100.0
    assert result["video"].endswith(".mp4")
    assert result["chunk_metrics"]["chunks"] >= 1 and result["chunk_metrics"]["command_ik_error_mm_mean"] < 1.0
    assert json.loads((out / "result.json").read_text()) == result
    # Contacts per evaluated episode come from the env's episode log, one line per seed.
    contacts = result["contacts"]
    assert contacts["episodes"] == 1 and [row[0] for row in contacts["per_episode"]] == [1000]
    assert contacts["episodes_with_arm_contact"] in (0, 1)
    model = out / "train" / "checkpoints" / "last" / "pretrained_model"
    assert (model / "model.safetensors").is_file()
    train_config = json.loads((model / "train_config.json").read_text())
    assert train_config["seed"] == 3
    assert train_config["optimizer"]["type"] == "kadp_adamw" and train_config["optimizer"]["lr"] == 1e-3
    assert result["learning_rate"] == 1e-3

    # A baseline on the same demonstrations: --data reuses them, --policy-arg reaches lerobot-train.
    baseline = tmp_path / "baseline"
    done = run(
        script("kadp-quickstart"), "--episodes", "1", "--num-points", "64", "--steps", "2", "--batch-size", "2",
        "--eval-episodes", "1", "--output", str(baseline), "--data", str(out / "data"),
        "--policy-arg=--policy.action_space=joint", "--lr", "5e-4", timeout=900,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert json.loads((out / "data" / "meta" / "info.json").read_text())["total_episodes"] == 1  # reused
    saved = json.loads((baseline / "train" / "checkpoints" / "last" / "pretrained_model" / "config.json").read_text())
    assert saved["action_space"] == "joint" and saved["optimizer_lr"] == 5e-4
    assert not (baseline / "data").exists()
    again = run(script("kadp-quickstart"), "--output", str(out), "--steps", "2")
    assert again.returncode == 2 and "--overwrite-training" in again.stderr


@pytest.mark.e2e
def test_a_killed_training_resumes_from_its_last_checkpoint_and_keeps_only_the_last(tmp_path):
    from lerobot_kadp.experiments.training_checkpoints import resumable_checkpoint

    out, steps = tmp_path / "qs", 60
    args = ("--episodes", "1", "--num-points", "64", "--steps", str(steps), "--checkpoint-every", "20",
            "--batch-size", "2", "--eval-episodes", "1", "--output", str(out))
    with (tmp_path / "killed.log").open("w") as log:
        first = subprocess.Popen([script("kadp-quickstart"), *args], stdout=log, stderr=subprocess.STDOUT,
                                 start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        deadline = time.monotonic() + 600
        while resumable_checkpoint(out / "train") is None:
            assert first.poll() is None and time.monotonic() < deadline, (tmp_path / "killed.log").read_text()[-3000:]
            time.sleep(0.05)
    finally:
        os.killpg(first.pid, signal.SIGKILL)  # lerobot-train and its data workers too
        first.wait()
    saved = resumable_checkpoint(out / "train")
    assert 20 <= saved.step < steps

    other = run_entry_point("kadp-quickstart", *args, "--seed", "7", "--resume-training")
    assert other.returncode == 2 and "--seed=7" in other.stderr and "--overwrite-training" in other.stderr

    done = run(script("kadp-quickstart"), *args, "--resume-training", timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert f"resuming the training of kadp (defaults) at step {saved.step} of {steps}" in done.stdout
    result = json.loads((out / "result.json").read_text())
    assert result["resumed_from_step"] == saved.step and result["steps"] == steps
    assert result["earlier_training_minutes"] is not None  # the killed launch's time, read from its log
    first_launch, resumed = (out / "train.log").read_text().split("--resume=true\n")  # one log, both launches
    assert f"step:{steps} " not in first_launch and f"step:{steps} " in resumed
    # The resumed launch continued from the saved step: it checkpointed only the steps after it.
    assert re.findall(r"Checkpoint policy after step (\d+)", resumed) == [
        str(step) for step in range(saved.step + 20, steps + 1, 20)]
    assert sorted(p.name for p in (out / "train" / "checkpoints").iterdir()) == [f"{steps:06d}", "last"]


@pytest.mark.e2e
@pytest.mark.timeout(1800)  # three CLI start-ups, each minutes long on a busy 2-core machine
def test_a_killed_evaluation_continues_after_its_last_finished_episode(tmp_path):
    out, episodes = tmp_path / "qs", 2
    # Joint actions: an untrained policy's nodes would cost the IK its every iteration, each step.
    args = ("--episodes", "1", "--num-points", "64", "--steps", "2", "--batch-size", "2",
            "--policy-arg=--policy.action_space=joint", "--eval-episodes", str(episodes), "--output", str(out),
            "--resume-training")
    episode_log = out / "eval_episodes.jsonl"
    with (tmp_path / "killed.log").open("w") as log:
        first = subprocess.Popen([script("kadp-quickstart"), *args], stdout=log, stderr=subprocess.STDOUT,
                                 start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        deadline = time.monotonic() + 1200
        while not (episode_log.is_file() and '"seed": 1000' in episode_log.read_text()):
            assert first.poll() is None and time.monotonic() < deadline, (tmp_path / "killed.log").read_text()[-3000:]
            time.sleep(0.05)
    finally:
        os.killpg(first.pid, signal.SIGKILL)  # lerobot-eval and its envs too
        first.wait()
    finished = len(episode_log.read_text().splitlines())
    assert 1 <= finished < episodes and not (out / "result.json").exists()

    done = run(script("kadp-quickstart"), *args, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert f"continuing the evaluation after its {finished} finished episodes of {episodes}" in done.stdout
    assert "resuming the training" not in done.stdout  # the finished training is only evaluated
    result = json.loads((out / "result.json").read_text())
    assert result["eval_launch_first_seeds"] == [1000, 1000 + finished]
    assert len(result["episode_successes"]) == episodes and result["contacts"]["episodes"] == episodes
    logged = [json.loads(line) for line in episode_log.read_text().splitlines()]
    assert sorted(r["seed"] for r in logged if r["seed"] is not None) == list(range(1000, 1000 + episodes))
    assert result["episode_successes"] == [r["success"] for r in sorted(logged, key=lambda r: r["seed"])]
    assert f"--seed={1000 + finished}" in (out / "eval.log").read_text()  # one log, both launches
    info = json.loads((out / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == episodes
    assert json.loads((out / "eval_progress.json").read_text())["finished"]  # a rerun evaluates anew


def test_quickstart_refuses_bad_flags_before_any_work(tmp_path):
    bad = run_entry_point("kadp-quickstart", "--output", str(tmp_path / "bad"), "--policy-arg=--steps=3")
    assert bad.returncode == 2 and "--policy.NAME=VALUE" in bad.stderr
    bad = run_entry_point("kadp-quickstart", "--output", str(tmp_path / "bad"), "--policy-arg=--policy.optimizer_lr=1")
    assert bad.returncode == 2 and "--lr" in bad.stderr
    bad = run_entry_point("kadp-quickstart", "--output", str(tmp_path / "bad"), "--task", "NoSuchTask-v0")
    assert bad.returncode == 2 and "unknown task 'NoSuchTask-v0'" in bad.stderr
    bad = run_entry_point("kadp-quickstart", "--output", str(tmp_path / "bad"), "--action-noise", "-0.1")
    assert bad.returncode == 2 and "--action-noise must be a finite standard deviation >= 0" in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_reusing_a_training_killed_midway_is_refused_naming_resume(tmp_path):
    from helpers.training_runs import write_checkpoint

    write_checkpoint(tmp_path / "qs" / "train", 1000, steps=4000)
    refused = run_entry_point("kadp-quickstart", "--output", str(tmp_path / "qs"), "--reuse-training")
    assert refused.returncode == 2
    assert "stopped at step 1000" in refused.stderr and "--resume-training" in refused.stderr


@pytest.mark.e2e
def test_experiment_grid_runs_each_cell_once_and_reports(tmp_path):
    """kadp-experiment: one cell of the 5-demo protocol through the real CLIs, its result, the report, a skip."""
    out = tmp_path / "grid"
    args = (script("kadp-experiment"), "run", "--output", str(out), "--tasks", "PickCube5-v0", "--variants", "DP3-Joint",
            "--seeds", "4", "--steps", "2", "--episodes", "1", "--eval-episodes", "1", "--no-progress")
    done = run(*args, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    result = json.loads((out / "results" / "PickCube5-v0__dp3_joint__seed4.json").read_text())
    assert result["variant"] == "DP3-Joint"
    # The 5-demo protocol's row was measured at 10 DDIM steps: its recipe keeps them.
    assert result["policy_args"] == ["--policy.num_inference_steps=10", "--policy.action_space=joint"]
    assert result["train_seed"] == 4 and result["steps"] == 2 and result["episodes"] == 1
    assert len(result["episode_successes"]) == 1 and result["eval_seeds"] == [1000, 1000]
    assert result["wall_minutes"] > 0 and result["training_samples_per_s"] > 0
    run_dir = out / "PickCube5-v0" / "PickCube5-v0__dp3_joint__seed4"
    saved = json.loads((run_dir / "train" / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text())
    assert saved["seed"] == 4 and saved["steps"] == 2
    assert json.loads((out / "PickCube5-v0" / "data" / "kadp_collect.json").read_text())["settings"]["placement"] == "demo5"
    assert "'placement': 'eval25'" in (run_dir / "eval.log").read_text()  # evaluated on the 25-position grid
    report = (out / "results.md").read_text()
    assert "| PickCube5-v0 | DP3-Joint |" in report and (out / "success.png").is_file()
    row = next(line for line in report.splitlines() if line.startswith("| PickCube5-v0 | DP3-Joint |"))
    assert f"| {result['contacts']['episodes_with_arm_contact']}/1 |" in row  # arm-scene contacts, per episode
    assert "heatmap_PickCube5-v0.png" in report and (out / "heatmap_PickCube5-v0.png").is_file()
    again = run(*args, timeout=300)
    assert again.returncode == 0 and "1 of 1 runs already finished; 0 to go" in again.stdout
    # An evaluation lost after training (its result removed) is redone without training again.
    weights = run_dir / "train" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors"
    trained_at = weights.stat().st_mtime_ns
    (out / "results" / "PickCube5-v0__dp3_joint__seed4.json").unlink()
    redone = run(*args, "--reuse-training", timeout=600)
    assert redone.returncode == 0, redone.stdout[-3000:] + redone.stderr[-3000:]
    assert "--reuse-training" in redone.stdout and weights.stat().st_mtime_ns == trained_at
    reevaluated = json.loads((out / "results" / "PickCube5-v0__dp3_joint__seed4.json").read_text())
    assert reevaluated["reused_training"] and reevaluated["episode_successes"] == result["episode_successes"]
    bad = run(script("kadp-experiment"), "run", "--output", str(out), "--tasks", "NoSuchTask-v0")
    assert bad.returncode == 2 and "unknown tasks" in bad.stderr


def test_the_put_cube_recipe_trains_in_a_box_around_the_task_and_the_config_reads_it():
    """The recipe's workspace flags are ones lerobot-train's KADP config parses into its box."""
    import draccus

    from lerobot_kadp.policy.configuration_kadp import KADPConfig
    from lerobot_kadp.experiments.recipes import RECIPES

    flags = RECIPES["PutCubeInCabinet-v0"].policy_flags()
    assert flags == ["--policy.num_inference_steps=10",  # its published row's sampling, not re-measured at 3
                     "--policy.workspace_low=[0.2,-0.35,-0.1]", "--policy.workspace_high=[0.9,0.35,0.6]"]
    assert RECIPES["PushButtonElbow-v0"].policy_flags() == []  # the arm's whole reach, the preset's DDIM steps
    config = draccus.parse(KADPConfig, args=[flag.replace("--policy.", "--") for flag in flags])
    assert config.workspace_low == (0.2, -0.35, -0.1) and config.workspace_high == (0.9, 0.35, 0.6)
    assert config.num_inference_steps == 10 and KADPConfig().num_inference_steps == 3  # the cpu preset's


def test_a_recipe_setting_the_user_gives_is_the_users():
    from lerobot_kadp.cli.quickstart import _parser, _policy_flags, _settle_arguments

    args = _settle_arguments(_parser(), ["--task", "PutCubeInCabinet-v0",
                                         "--policy-arg=--policy.num_inference_steps=5"])
    flags = _policy_flags(args, "PutCubeInCabinet-v0")
    assert "--policy.num_inference_steps=10" not in flags and "--policy.workspace_low=[0.2,-0.35,-0.1]" in flags
    args = _settle_arguments(_parser(), ["--task", "PutCubeInCabinet-v0", "--policy-arg=--policy.workspace_low=[0,0,0]"])
    flags = _policy_flags(args, "PutCubeInCabinet-v0")
    assert flags == ["--policy.num_inference_steps=10"]  # the user's box replaces the recipe's, both corners

def test_a_policy_that_reads_the_cameras_trains_on_the_recipes_camera_budget(tmp_path):
    """Recording cameras for a policy that reads them gives the camera cells' budget; reading
    the cloud only, or no cameras, keeps the task's own; the user's --steps / --batch-size win."""
    from lerobot_kadp.cli.quickstart import _parser, _settle_arguments
    from lerobot_kadp.experiments.recipes import RECIPES

    recipe = RECIPES["PushButtonElbow-v0"]
    assert (recipe.camera_steps, recipe.camera_batch_size) != (recipe.steps, recipe.batch_size)

    def budget(*flags: str) -> tuple[int, int]:
        args = _settle_arguments(_parser(), ["--task", "PushButtonElbow-v0", "--output", str(tmp_path), *flags])
        return args.steps, args.batch_size

    cameras = ("--cameras", "front,wrist")
    camera_budget, cloud_budget = (recipe.camera_steps, recipe.camera_batch_size), (recipe.steps, recipe.batch_size)
    assert budget(*cameras, "--policy-arg=--policy.observation=cameras") == camera_budget
    assert budget(*cameras) == camera_budget  # KADP reads both the cloud and the cameras
    assert budget(*cameras, "--policy-arg=--policy.type=act") == camera_budget
    assert budget(*cameras, "--policy-arg=--policy.observation=pointcloud") == cloud_budget
    assert budget() == cloud_budget
    assert budget(*cameras, "--steps", "50") == (50, recipe.camera_batch_size)
    assert budget(*cameras, "--batch-size", "4") == (recipe.camera_steps, 4)


def test_a_policy_that_reads_cameras_records_the_recipes_cameras_unless_told_otherwise(tmp_path):
    """Without --cameras, a camera policy records the task's fixed camera and the wrist camera
    (the cameras its comparison cells read); a cloud policy records none; '' and a list are the user's."""
    from lerobot_kadp.cli.quickstart import _parser, _settle_arguments
    from lerobot_kadp.experiments.recipes import recorded_cameras

    def cameras(task: str, *flags: str) -> tuple[str, ...]:
        return _settle_arguments(_parser(), ["--task", task, "--output", str(tmp_path), *flags]).cameras

    assert cameras("PushButtonElbow-v0", "--policy-arg=--policy.observation=cameras") == ("front", "wrist")
    assert cameras("PutCubeInCabinet-v0", "--policy-arg=--policy.observation=both") == recorded_cameras(
        "PutCubeInCabinet-v0")
    assert cameras("SO101PickCube-v0", "--policy-arg=--policy.type=act") == ("workspace", "wrist")
    assert cameras("PushButtonElbow-v0") == ()
    assert cameras("PushButtonElbow-v0", "--policy-arg=--policy.observation=pointcloud") == ()
    assert cameras("PushButtonElbow-v0", "--policy-arg=--policy.type=act", "--cameras", "top") == ("top",)
    assert cameras("PushButtonElbow-v0", "--policy-arg=--policy.observation=cameras", "--cameras", "") == ()



def test_the_quickstart_reads_batches_with_lerobots_workers_but_leaves_a_core_to_training():
    from lerobot.configs.train import TrainPipelineConfig

    from lerobot_kadp.cli.quickstart import LEROBOT_NUM_WORKERS, default_num_workers

    assert LEROBOT_NUM_WORKERS == TrainPipelineConfig.__dataclass_fields__["num_workers"].default
    assert default_num_workers(2) == 1 and default_num_workers(1) == 1 and default_num_workers(None) == 1
    assert default_num_workers(3) == 2 and default_num_workers(16) == LEROBOT_NUM_WORKERS


def test_a_resumed_runs_log_gives_the_minutes_of_its_earlier_launches(tmp_path):
    from lerobot_kadp.cli.quickstart import _earlier_launches_minutes

    log = tmp_path / "train.log"
    log.write_text("$ lerobot-train --steps=60\nINFO 2026-12-22 00:50:58 ot_train.py:272 {...}\n"
                   "Training: 33%|###| 20/60 INFO 2026-12-22 00:53:28 ot_train.py:687 Checkpoint policy after step 20\n")
    assert _earlier_launches_minutes(log) is None  # one launch: nothing earlier
    with log.open("a") as handle:
        handle.write("$ lerobot-train --config_path=x --resume=true\nINFO 2026-12-22 09:00:00 ot_train.py:272 {...}\n")
    assert _earlier_launches_minutes(log) == 2.5
