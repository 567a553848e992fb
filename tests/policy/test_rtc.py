"""Real-time chunking: the new chunk's first ``inference_delay`` actions follow the last chunk's leftover.

Unit tests run the tiny policies of every action space in-process; the e2e test runs
LeRobot's real ``lerobot-rollout --inference.type=rtc`` on kadp_sim.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported

from helpers.cli import run
from helpers.pinned_inputs import VARIANTS, fixed_observation, make_tiny_policy
from lerobot.rollout.inference.rtc import supports_rtc_inference

from lerobot_kadp.kinematics.command_limits import safe_joint_chunk
from lerobot_kadp.policy.modeling_kadp import KADPPolicy
from lerobot_kadp.policy.rtc_inpainting import prefix_from_leftover, release_weights

IK_TOLERANCE = 1e-4
"""radians: the held steps come back from an IK warm-started at the leftover's own joints."""
GRIPPER_PATTERN = torch.tensor([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 1.0, 0.0]])
"""Gripper commands (B=2, 4 steps) the leftover carries, unlike what the untrained policy samples."""


@pytest.fixture(scope="module", params=sorted(VARIANTS))
def policy(request) -> KADPPolicy:
    return make_tiny_policy(**VARIANTS[request.param]).eval()


def chunk(policy: KADPPolicy, seed: int = 3, **rtc) -> torch.Tensor:
    return policy.predict_action_chunk(fixed_observation(policy), generator=torch.Generator().manual_seed(seed), **rtc)


def leftover(policy: KADPPolicy) -> torch.Tensor:
    """Another plan from the same observation (other noise), with a gripper pattern: (2, 4, 8)."""
    other = chunk(policy, seed=7)
    other[..., -1] = GRIPPER_PATTERN
    return other


def current_joints(policy: KADPPolicy) -> torch.Tensor:
    return fixed_observation(policy)["observation.state"][:, -1, :7]


def limits(policy: KADPPolicy) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return policy._lower, policy._upper, policy._max_step


def held_as_commands(policy: KADPPolicy, rows: torch.Tensor) -> torch.Tensor:
    """Leftover joint rows (B, d, 7) after the safety rule, chained from their own first row
    (the command due next), as the policy chains an RTC chunk."""
    lower, upper, max_step = limits(policy)
    return safe_joint_chunk(rows, lower, upper, max_step, reference=rows[:, 0])


def assert_safe(policy: KADPPolicy, actions: torch.Tensor, reference: torch.Tensor) -> None:
    """Finite, inside the joint limits, each step within one period's speed limit of the
    last, the first of ``reference`` (B, 7)."""
    lower, upper, max_step = limits(policy)
    arm = actions[..., :7]
    assert torch.isfinite(actions).all()
    assert (arm >= lower - 1e-6).all() and (arm <= upper + 1e-6).all()
    steps = torch.diff(torch.cat([reference[:, None], arm], dim=1), dim=1).abs()
    assert (steps <= max_step + 1e-5).all()
    assert set(actions[..., -1].flatten().tolist()) <= {0.0, 1.0}


def test_lerobot_rollout_accepts_kadp_for_real_time_chunking(policy):
    assert policy.supports_rtc() and supports_rtc_inference(policy)


def test_the_default_arguments_give_todays_chunk_bit_for_bit(policy):
    today = chunk(policy)
    assert today.shape[1] == policy.config.n_action_steps
    # LeRobot's RTC engine always passes both arguments: the chunk then runs to the horizon's
    # end, and its first n_action_steps rows are today's, bit for bit, when there is nothing
    # to follow: no leftover, no delay, or a leftover of LeRobot's zero padding only.
    length = policy.config.horizon - policy.config.n_obs_steps + 1
    for delay, previous in ((0, None), (0, leftover(policy)), (2, torch.zeros(10, 8))):
        real_time = chunk(policy, inference_delay=delay, prev_chunk_left_over=previous)
        assert real_time.shape[1] == length == policy.rtc_chunk_length
        assert torch.equal(real_time[:, : today.shape[1]], today)


@pytest.mark.parametrize("delay", [1, 2, 4])
def test_the_first_delay_actions_follow_the_leftover(policy, delay):
    previous = leftover(policy)
    today = chunk(policy)
    assert (today[:, :delay, :7] - previous[:, :delay, :7]).abs().max() > 0.05  # a plan of its own
    new = chunk(policy, inference_delay=delay, prev_chunk_left_over=previous)
    torch.testing.assert_close(new[:, :delay, :7], held_as_commands(policy, previous[:, :delay, :7]),
                               atol=IK_TOLERANCE, rtol=0)
    assert torch.equal(new[:, :delay, 7], previous[:, :delay, 7])
    assert new.shape[1] == policy.rtc_chunk_length
    assert_safe(policy, new, reference=previous[:, 0, :7])
    assert_safe(policy, today, reference=current_joints(policy))


def test_a_padded_or_short_leftover_holds_its_last_real_row(policy):
    """LeRobot pads the leftover with zero rows to ``execution_horizon``: the robot ran out of
    commands and held its last one, so that one is held over the rest of the delay."""
    previous = leftover(policy)[:1, :1]  # one real row, batch 1
    padded = torch.cat([previous[0], torch.zeros(9, 8)])  # (10, 8), as LeRobot passes it
    observation = {key: value[:1] for key, value in fixed_observation(policy).items()}
    new = policy.predict_action_chunk(observation, generator=torch.Generator().manual_seed(3),
                                      inference_delay=3, prev_chunk_left_over=padded)
    torch.testing.assert_close(new[:, :3, :7], held_as_commands(policy, previous[:, [0, 0, 0], :7]),
                               atol=IK_TOLERANCE, rtol=0)
    assert new[0, :3, 7].tolist() == [previous[0, 0, 7].item()] * 3


def test_the_release_ramp_hands_over_to_the_new_plan_over_delay_more_steps():
    # Horizon 8, first executable step 1, delay 2, a leftover of 4 rows.
    torch.testing.assert_close(release_weights(2, 4, 1, 8), torch.tensor([0, 1, 1, 2 / 3, 1 / 3, 0, 0, 0]))
    # The leftover ends first: the ramp stops with it.
    torch.testing.assert_close(release_weights(2, 3, 1, 8), torch.tensor([0, 1, 1, 2 / 3, 0, 0, 0, 0]))
    prefix = prefix_from_leftover(
        torch.ones(4, 8), 2, batch_size=1, horizon=8, first_executed=1, chunk_length=4,
        lower=-torch.ones(7), upper=torch.ones(7),
    )
    assert prefix is not None and prefix.held == range(1, 3)
    clean, target = torch.zeros(1, 8, 3), torch.ones(1, 8, 3)
    blended = prefix.blend(clean, target)[0, :, 0]
    torch.testing.assert_close(blended, torch.tensor([0, 1, 1, 2 / 3, 1 / 3, 0, 0, 0]))


def test_bad_rtc_inputs_say_what_was_expected():
    policy = make_tiny_policy().eval()
    good = leftover(policy)
    with pytest.raises(ValueError, match=r"prev_chunk_left_over must have shape \(T, 8\) or \(2, T, 8\).*got \(4, 5\)"):
        chunk(policy, inference_delay=1, prev_chunk_left_over=torch.zeros(4, 5))
    with pytest.raises(ValueError, match=r"\(T, 8\) or \(2, T, 8\).*got \(3, 4, 8\)"):
        chunk(policy, inference_delay=1, prev_chunk_left_over=torch.zeros(3, 4, 8))
    with pytest.raises(ValueError, match=r"got \(2, 0, 8\)"):
        chunk(policy, inference_delay=1, prev_chunk_left_over=good[:, :0])
    longest = policy.rtc_chunk_length
    with pytest.raises(ValueError, match=rf"inference_delay must be in \[0, {longest}\] \(the actions one chunk.*got {longest + 1}"):
        chunk(policy, inference_delay=longest + 1, prev_chunk_left_over=good)
    with pytest.raises(ValueError, match=rf"inference_delay must be in \[0, {longest}\].*got -1"):
        chunk(policy, inference_delay=-1)
    with pytest.raises(TypeError, match=r"inference_delay must be an integer number of control steps, got 1.5"):
        chunk(policy, inference_delay=1.5, prev_chunk_left_over=good)
    with pytest.raises(ValueError, match=r"must be finite; got NaN or inf"):
        chunk(policy, inference_delay=1, prev_chunk_left_over=torch.full((4, 8), float("nan")))
    with pytest.raises(TypeError, match=r"must be a torch.Tensor"):
        chunk(policy, inference_delay=1, prev_chunk_left_over=good.numpy())


# ---------------------------------------------------------------------------- lerobot-rollout
RTC_ROLLOUT = r"""
import atexit, json, sys
from lerobot.rollout.robot_wrapper import ThreadSafeRobot
from lerobot.scripts import lerobot_rollout
from lerobot_kadp.policy.modeling_kadp import KADPPolicy

# Watch, without changing anything: every chunk the RTC thread asks for, every command sent.
record = {"chunks": [], "commands": []}
predict, send = KADPPolicy.predict_action_chunk, ThreadSafeRobot.send_action

def predict_action_chunk(self, batch, *args, **kwargs):
    out = predict(self, batch, *args, **kwargs)
    left = kwargs.get("prev_chunk_left_over")
    record["chunks"].append({
        "delay": kwargs.get("inference_delay"), "leftover": None if left is None else left.tolist(),
        "chunk": out.tolist(),
    })
    return out

def send_action(self, action):
    record["commands"].append({key: float(value) for key, value in action.items()})
    return send(self, action)

KADPPolicy.predict_action_chunk, ThreadSafeRobot.send_action = predict_action_chunk, send_action
atexit.register(lambda: json.dump(record, open(RECORD, "w")))
sys.argv = ["lerobot-rollout", *sys.argv[2:]]  # python -c DRIVER -- ARGS...
lerobot_rollout.main()
"""


@pytest.fixture(scope="module")
def rtc_checkpoint(tmp_path_factory) -> Path:
    """A tiny untrained KADP checkpoint (horizon 16, 8 actions a chunk, so that a shared CPU's
    inference delay fits one chunk), with its pipelines, and its kadp_sim depth-step copy."""
    from lerobot_kadp.policy.processor_kadp import make_kadp_pre_post_processors
    from lerobot_kadp.robots.kadp_sim.config_kadp_sim import KADPSimRobotConfig
    from lerobot_kadp.robots.kadp_sim.kadp_sim import add_sim_depth_step

    root = tmp_path_factory.mktemp("rtc_checkpoint")
    policy = make_tiny_policy(horizon=16, n_action_steps=8)
    policy.save_pretrained(root / "pretrained_model")
    for pipeline in make_kadp_pre_post_processors(policy.config):
        pipeline.save_pretrained(root / "pretrained_model")
    return add_sim_depth_step(root / "pretrained_model", root / "deploy", KADPSimRobotConfig(task="PickCube-v0"))


@pytest.mark.e2e
def test_lerobot_rollout_with_rtc_runs_kadp_on_kadp_sim(rtc_checkpoint, tmp_path):
    """The real lerobot-rollout, RTC engine: 16 steps; every chunk with a delay follows its leftover."""
    import gym_kadp  # noqa: F401  (registers the tasks)
    import gymnasium as gym

    record_file = tmp_path / "record.json"
    done = run(
        sys.executable, "-c", RTC_ROLLOUT.replace("RECORD", repr(str(record_file))), "--",
        "--strategy.type=base", "--inference.type=rtc", "--inference.rtc.execution_horizon=8",
        "--robot.type=kadp_sim", "--robot.task=PickCube-v0", "--robot.seed=3", "--robot.episode_steps=16",
        "--robot.num_episodes=1", f"--robot.calibration_dir={tmp_path / 'calibration'}",
        f"--policy.path={rtc_checkpoint}", "--fps=5", "--duration=120", "--device=cpu",
        "--return_to_initial_position=false", timeout=400,
    )
    output = done.stdout + done.stderr
    assert done.returncode == 0, output[-5000:]
    assert "Rollout finished" in output and "RTC inference error" not in output, output[-5000:]
    record = json.loads(record_file.read_text())

    env = gym.make("gym_kadp/PickCube-v0", disable_env_checker=True)
    lower, upper = env.unwrapped.joint_lower, env.unwrapped.joint_upper
    env.close()
    commands = np.array([[c[f"joint{i}.pos"] for i in range(1, 8)] + [c["gripper_close.pos"]] for c in record["commands"]])
    assert len(commands) >= 16 and np.isfinite(commands).all()
    assert np.all(commands[:, :7] >= lower - 1e-6) and np.all(commands[:, :7] <= upper + 1e-6)
    assert set(commands[:, 7]) <= {0.0, 1.0}

    policy = KADPPolicy.from_pretrained(rtc_checkpoint)
    followed = 0
    for call in record["chunks"]:
        delay, chunk_rows = call["delay"], torch.tensor(call["chunk"])
        if call["leftover"] is None or delay == 0:
            continue
        rows = torch.tensor(call["leftover"])
        real = int((rows != 0).any(dim=-1).nonzero().max()) + 1 if (rows != 0).any() else 0
        if real == 0:
            continue
        held = rows[[min(i, real - 1) for i in range(delay)]]
        expected = held_as_commands(policy, held[None, :, :7])
        torch.testing.assert_close(chunk_rows[0, :delay, :7], expected[0], atol=IK_TOLERANCE, rtol=0)
        assert torch.equal(chunk_rows[0, :delay, 7], held[:, 7])
        followed += 1
    delays = [call["delay"] for call in record["chunks"]]
    print(f"\nRTC rollout: {len(record['chunks'])} chunks, delays {delays}, {len(commands)} commands")
    assert followed >= 1, delays


# ---------------------------------------------------------------------------- kadp-bench rtc
def test_the_probe_tells_jumps_at_chunk_boundaries_from_those_within():
    from lerobot_kadp.benchmarks.rtc import EpisodeTrace, smoothness

    # One joint: hold (0), the first chunk from step 1 (start), a new chunk at step 4 that jumps by 0.5.
    q = [0.0, 0.0, 0.1, 0.2, 0.7, 0.8, 0.9, 1.0]
    trace = EpisodeTrace(commands=[np.array([v]) for v in q], boundaries=[False, True, False, False, True] + [False] * 3)
    trace.first_policy_step = 1
    figures = smoothness([trace], period=0.1)
    assert figures["jump_boundary"] == {"max": pytest.approx(0.5), "mean": pytest.approx(0.5), "count": 1}
    assert figures["jump_within"]["max"] == pytest.approx(0.1) and figures["jump_within"]["count"] == 5
    # Jerk windows ending at steps 4..6 contain the boundary; the one ending at 7 does not.
    assert figures["jerk_boundary"]["count"] == 3 and figures["jerk_within"]["count"] == 1
    assert figures["jerk_boundary"]["max"] == pytest.approx(0.8 / 0.1**3)
    assert figures["jerk_within"]["max"] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.e2e
def test_kadp_bench_rtc_runs_sync_and_rtc_on_kadp_sim(rtc_checkpoint, tmp_path, capsys):
    from lerobot_kadp.cli.bench import main

    output = tmp_path / "rtc.json"
    assert main(["--output", str(output), "rtc", "--checkpoint", str(rtc_checkpoint), "--episodes", "1",
                 "--episode-steps", "6", "--delays", "0", "2"]) == 0
    figures = json.loads(output.read_text())
    assert [(row["mode"], row["delay"]) for row in figures["results"]] == [("sync", 0), ("sync", 2), ("rtc", 0), ("rtc", 2)]
    for row in figures["results"]:
        assert row["mean_steps"] == 6 and 0 <= row["success_rate"] <= 1 and row["chunks"] >= 1
    with pytest.raises(SystemExit):
        main(["rtc", "--checkpoint", str(rtc_checkpoint), "--delays", "16"])
    assert "delays must be in [0, 15]" in capsys.readouterr().err  # horizon 16 from its second step on
