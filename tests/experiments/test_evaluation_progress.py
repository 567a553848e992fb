"""What an interrupted evaluation finished, whether to continue it, and its one eval_info.json."""

from __future__ import annotations

import json
import os

import pytest

from lerobot_kadp.experiments.evaluation_progress import (
    EvaluationPlan,
    combined_eval_info,
    finished_prefix,
    interrupted_plan,
    logged_episodes,
    rendered_episodes,
    write_progress,
)


def make_plan(tmp_path, episodes=5):
    policy = tmp_path / "pretrained_model"
    policy.mkdir(exist_ok=True)
    (policy / "model.safetensors").write_bytes(b"weights")
    return EvaluationPlan.of(policy, ["--env.type=kadp"], 1000, episodes)


def episode_line(seed, success):
    return json.dumps({"seed": seed, "steps": 40, "success": success, "arm_scene_contact_steps": 0,
                       "robot_scene_contact_steps": 0}) + "\n"


def test_a_line_cut_by_a_kill_is_dropped_and_the_next_launch_starts_on_a_new_line(tmp_path):
    log = tmp_path / "eval_episodes.jsonl"
    log.write_text(episode_line(1000, True) + episode_line(1001, False) + '{"seed": 1002, "ste')
    episodes = logged_episodes(log)
    assert sorted(episodes) == [1000, 1001] and episodes[1001]["success"] is False
    with log.open("a") as stream:  # what the continuation's env appends
        stream.write(episode_line(1002, True))
    assert sorted(logged_episodes(log)) == [1000, 1001, 1002]


def test_only_the_unbroken_run_of_seeds_from_the_first_counts_as_finished(tmp_path):
    plan = make_plan(tmp_path)
    # Seed 1002 never finished (a batch of envs was killed), 1003 did, and an unseeded autoreset episode.
    episodes = {1000: {}, 1001: {}, 1003: {}, None: {}}
    assert finished_prefix(plan, episodes) == 2
    assert finished_prefix(plan, {}) == 0
    assert finished_prefix(plan, {seed: {} for seed in range(990, 1010)}) == 5


def test_only_an_unfinished_evaluation_of_the_same_weights_is_continued(tmp_path):
    plan = make_plan(tmp_path)
    assert interrupted_plan(tmp_path) is None
    write_progress(tmp_path, plan, finished=False)
    assert interrupted_plan(tmp_path) == plan
    write_progress(tmp_path, plan, finished=True)
    assert interrupted_plan(tmp_path) is None  # a finished evaluation is run again from the start
    write_progress(tmp_path, plan, finished=False)
    weights = tmp_path / "pretrained_model" / "model.safetensors"
    os.utime(weights, ns=(weights.stat().st_atime_ns, weights.stat().st_mtime_ns + 10**9))  # retrained in place
    assert interrupted_plan(tmp_path) != make_plan(tmp_path) == EvaluationPlan.of(
        tmp_path / "pretrained_model", ["--env.type=kadp"], 1000, 5)
    assert make_plan(tmp_path, episodes=6) != make_plan(tmp_path)


def test_the_launches_make_one_eval_info_in_seed_order(tmp_path):
    plan = make_plan(tmp_path)
    earlier = {1000: {"success": True}, 1001: {"success": False}}
    last_launch = {  # lerobot-eval's file for seeds 1002-1004
        "per_task": [{"task": "PickCube-v0", "metrics": {"successes": [True, True, False]}}],
        "overall": {"pc_success": 66.7, "video_paths": ["eval/from_seed_1002/videos/t_0/eval_episode_1.mp4"]},
    }
    info = combined_eval_info(plan, earlier, last_launch, 1002)
    assert info["per_task"][0]["metrics"]["successes"] == [True, False, True, True, False]
    assert info["overall"]["pc_success"] == pytest.approx(60.0) and info["overall"]["n_episodes"] == 5
    assert info["launch_first_seeds"] == [1000, 1002]
    # The video of the continuation's second episode is the evaluation's fourth (seed 1003).
    assert {i: p.name for i, p in rendered_episodes(info).items()} == {3: "eval_episode_1.mp4"}
    with pytest.raises(RuntimeError, match="scored 4 episodes, not 5"):
        combined_eval_info(plan, {1000: {"success": True}}, last_launch, 1001)
    logged_only = combined_eval_info(plan, {seed: {"success": seed % 2 == 0} for seed in plan.seeds}, None, 1005)
    assert logged_only["overall"]["pc_success"] == pytest.approx(60.0) and rendered_episodes(logged_only) == {}
    assert logged_only["launch_first_seeds"] == [1000]  # no launch ran after the one that logged them all


def test_lerobot_evals_own_video_names_give_the_episode(tmp_path):
    info = {"overall": {"video_paths": ["v/t_0/eval_episode_0.mp4", "v/t_0/eval_episode_2.mp4"]}}
    assert {i: p.name for i, p in rendered_episodes(info).items()} == {0: "eval_episode_0.mp4", 2: "eval_episode_2.mp4"}
