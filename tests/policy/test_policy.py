"""KADPPolicy, its config and processors; and the policy through lerobot-train / lerobot-eval."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_kadp.policy.configuration_kadp import POINTCLOUD_KEY, KADPConfig
from lerobot_kadp.errors import SettingError
from lerobot_kadp.policy.modeling_kadp import KADPPolicy
from lerobot_kadp.policy.processor_kadp import KADPActionSafetyProcessorStep, make_kadp_pre_post_processors

from helpers.cli import run, script

from helpers.policy_batches import BATCH, NUM_POINTS, features, make_policy, observation, training_batch


@pytest.fixture(scope="module")
def policy() -> KADPPolicy:
    return make_policy()


def assert_safe_actions(actions: torch.Tensor, panda) -> None:
    assert actions.shape == (BATCH, 4, 8)  # n_action_steps executable actions, 7 joints + gripper
    assert torch.isfinite(actions).all()
    joints = actions[..., :7].numpy()
    assert np.all(joints >= panda.lower - 1e-6) and np.all(joints <= panda.upper + 1e-6)
    assert set(actions[..., 7].unique().tolist()) <= {0.0, 1.0}


# ---------------------------------------------------------------------------- training
def test_forward_returns_a_finite_scalar_loss_with_gradients(policy, panda):
    policy.train()
    policy.zero_grad()
    loss, info = policy.forward(training_batch(panda))
    assert loss.ndim == 0 and torch.isfinite(loss)
    assert info["loss"] == pytest.approx(loss.item())
    assert info["loss_x1000"] == pytest.approx(1000 * loss.item())
    assert 0.0 < info["node_error_mm"] <= info["node_error_mm_worst"]
    loss.backward()
    for name in ("model.unet", "model.observation_encoder.point_encoder", "model.observation_encoder.state_encoder"):
        grads = [p.grad for n, p in policy.named_parameters() if n.startswith(name)]
        assert grads and all(g is not None and torch.isfinite(g).all() for g in grads), name
        assert any(g.abs().sum() > 0 for g in grads), name


def test_per_sample_loss_and_padding_mask(panda):
    policy = make_policy(do_mask_loss_for_padding=True)
    batch = training_batch(panda)
    torch.manual_seed(1)
    per_sample, _ = policy.forward(batch, reduction="none")
    assert per_sample.shape == (BATCH,) and torch.isfinite(per_sample).all()
    batch["action_is_pad"][:, 4:] = True
    batch["action"][:, 4:, :7] = 100.0  # garbage in padded steps must not reach the loss
    torch.manual_seed(1)
    masked, _ = policy.forward(batch, reduction="none")
    assert torch.isfinite(masked).all() and masked.max() < 10


VARIANTS = [
    {"kinematic_constraints": False},
    {"action_space": "joint"},
    {"action_space": "ee"},
    {"action_space": "erj"},
    {"nodes": "node5"},
]


@pytest.mark.parametrize("overrides", VARIANTS, ids=lambda o: "-".join(f"{k}={v}" for k, v in o.items()))
def test_every_variant_trains(panda, overrides):
    policy = make_policy(**overrides)
    loss, _ = policy.forward(training_batch(panda))
    assert torch.isfinite(loss), overrides
    loss.backward()
    assert all(torch.isfinite(p.grad).all() for p in policy.model.unet.parameters() if p.grad is not None)


@pytest.mark.parametrize(("action_space", "dim"), [("node", 8 * 3), ("joint", 7), ("ee", 9), ("erj", 10)])
def test_state_and_action_follow_the_action_space(panda, action_space, dim):
    """Baselines differ only in the representation: its size sets the state and action width."""
    policy = make_policy(action_space=action_space)
    assert policy.action_space.dim == dim and policy.action_space.name == action_space
    _, states, _ = policy._observation_inputs(observation(panda))
    assert states.shape == (BATCH, 2, dim + 1)
    if action_space != "node":
        assert policy.noise_shape(BATCH) == (BATCH, 8, dim + 1)


def test_erj_carries_the_configured_redundant_joint(panda):
    """ERJ's last arm feature is the redundant joint, limit-normalised (joint 3 here)."""
    policy = make_policy(action_space="erj", redundant_joint=3)
    batch = observation(panda)
    _, states, joints = policy._observation_inputs(batch)
    lower, upper = panda.lower[2], panda.upper[2]
    expected = (joints[..., 2] - (upper + lower) / 2) / ((upper - lower) / 2)
    torch.testing.assert_close(states[..., 9], expected.float(), rtol=0, atol=1e-5)


def test_weight_average_is_updated_by_lerobot_trains_hook_and_acts(panda):
    from lerobot_kadp.policy.ema import ema_decay

    assert ema_decay(0) == 0.0 and 0.0 < ema_decay(10) < ema_decay(1000) <= 0.9999
    policy = make_policy(ema_update_every=1)
    names = {name for name, p in policy.named_parameters() if any(p is q for q in policy.get_optim_params())}
    assert names and not any(name.startswith("model.ema_") for name in names)
    assert any(name.startswith("model.ema_") for name, _ in policy.named_parameters())
    obs = observation(panda)
    noise = torch.randn(policy.noise_shape(BATCH), generator=torch.Generator().manual_seed(0))
    policy.eval()
    before = policy.predict_action_chunk(dict(obs), noise=noise)  # no update yet: the live weights act
    start = next(policy.model.ema_unet.parameters()).detach().clone()
    with torch.no_grad():
        for parameter in policy.model.unet.parameters():
            parameter.add_(0.01)
    policy.update()  # first update: decay 1 - 2 ** -0.75, the average moves most of the way
    decay = ema_decay(1)
    live, averaged = next(policy.model.unet.parameters()), next(policy.model.ema_unet.parameters())
    torch.testing.assert_close(averaged, decay * start + (1 - decay) * live)
    after_update = policy.predict_action_chunk(dict(obs), noise=noise)
    with torch.no_grad():
        for parameter in policy.model.unet.parameters():
            parameter.add_(1.0)  # later live changes do not act until the next update
    torch.testing.assert_close(policy.predict_action_chunk(dict(obs), noise=noise), after_update, rtol=0, atol=0)
    assert not torch.equal(before, after_update) and 0 < decay < 1
    assert int(policy.model.ema_updates) == 1


def test_weight_average_folded_every_few_steps_spans_the_steps_in_between(panda):
    """Every ``ema_update_every`` steps, with the product of the per-step decays: the
    per-step average exactly, for weights that held still over the window."""
    from lerobot_kadp.policy.ema import ema_decay, window_decay

    every = 3
    policy = make_policy(ema_update_every=every)
    reference = make_policy(ema_update_every=1)
    reference.load_state_dict(policy.state_dict())
    obs = observation(panda)
    noise = torch.randn(policy.noise_shape(BATCH), generator=torch.Generator().manual_seed(1))
    policy.eval()
    start = [p.detach().clone() for p in policy.model.ema_unet.parameters()]
    with torch.no_grad():
        for network in (policy.model.unet, reference.model.unet):
            for parameter in network.parameters():
                parameter.add_(0.01)
    for _ in range(1, every):
        policy.update()
        reference.update()
        assert all(torch.equal(a, b) for a, b in zip(policy.model.ema_unet.parameters(), start))
    live_acts = policy.predict_action_chunk(dict(obs), noise=noise)  # nothing folded yet: the live weights act
    policy.update()
    reference.update()
    assert int(policy.model.ema_updates) == every
    for averaged, per_step in zip(policy.model.ema_unet.parameters(), reference.model.ema_unet.parameters()):
        torch.testing.assert_close(averaged, per_step, rtol=1e-5, atol=1e-6)
    assert not torch.equal(live_acts, policy.predict_action_chunk(dict(obs), noise=noise))
    assert window_decay(7, 3) == pytest.approx(ema_decay(5) * ema_decay(6) * ema_decay(7))
    with pytest.raises(ValueError, match="window"):
        window_decay(7, 0)


# ---------------------------------------------------------------------------- sampling
def test_predict_action_chunk_is_safe_and_kinematically_consistent(policy, panda):
    """Random weights, random inputs: joints inside limits, finite, IK error near zero with KC."""
    policy.eval()
    actions = policy.predict_action_chunk(observation(panda), generator=torch.Generator().manual_seed(0))
    assert_safe_actions(actions, panda)
    assert policy.last_command_ik_error_mm.shape == policy.last_prediction_ik_error_mm.shape == (BATCH,)
    assert policy.last_command_ik_error_mm.max() < 1.0  # < 1e-3 m: the nodes are FK of the joints
    # Random weights predict nodes no configuration has: the paper's IK error says so.
    assert policy.last_prediction_ik_error_mm.min() > 1.0


def test_without_constraints_the_ik_error_is_reported_and_actions_stay_safe(panda):
    policy = make_policy(kinematic_constraints=False).eval()
    actions = policy.predict_action_chunk(observation(panda), generator=torch.Generator().manual_seed(0))
    assert_safe_actions(actions, panda)
    assert policy.last_prediction_ik_error_mm.min() > 1.0  # random nodes are not a configuration
    # Without constraints the commands are the IK of the prediction itself: the two figures agree.
    torch.testing.assert_close(policy.last_command_ik_error_mm, policy.last_prediction_ik_error_mm)


def test_joint_space_baseline_samples_safe_actions(panda):
    policy = make_policy(action_space="joint").eval()
    assert_safe_actions(policy.predict_action_chunk(observation(panda)), panda)
    assert policy.last_prediction_ik_error_mm is None and policy.last_command_ik_error_mm is None  # no IK


@pytest.mark.parametrize("action_space", ["ee", "erj"])
def test_end_effector_baselines_solve_ik_to_safe_joints(panda, action_space):
    policy = make_policy(action_space=action_space).eval()
    actions = policy.predict_action_chunk(observation(panda), generator=torch.Generator().manual_seed(0))
    assert_safe_actions(actions, panda)
    errors = policy.last_prediction_ik_error_mm
    assert errors.shape == (BATCH,) and torch.isfinite(errors).all() and (errors >= 0.0).all()


def test_chunk_metrics_are_recorded_and_logged_when_evaluation_ends(panda, caplog):
    policy = make_policy(kinematic_constraints=False).eval()
    for seed in range(2):
        policy.predict_action_chunk(observation(panda, seed), generator=torch.Generator().manual_seed(seed))
    summary = policy.chunk_metrics.summary()
    assert summary["chunks"] == 2
    assert summary["prediction_ik_error_mm_mean"] > 1.0 and summary["inference_s_per_chunk_median"] > 0.0
    assert summary["command_ik_error_mm_mean"] == pytest.approx(summary["prediction_ik_error_mm_mean"])
    with caplog.at_level("INFO", logger="lerobot_kadp.policy.chunk_metrics"):
        policy.train(False)  # what lerobot-eval does once every episode has run
    line = next(r.getMessage() for r in caplog.records if "chunk metrics" in r.getMessage())
    logged = json.loads(line.split("chunk metrics: ", 1)[1])
    assert logged == summary
    assert len(policy.chunk_metrics) == 0


@pytest.mark.parametrize("action_space", ["node", "joint", "ee"])
def test_chunks_are_rate_limited_from_the_current_joints(panda, action_space):
    policy = make_policy(action_space=action_space, kinematic_constraints=False).eval()
    batch = observation(panda)
    actions = policy.predict_action_chunk(batch, generator=torch.Generator().manual_seed(0))
    assert_safe_actions(actions, panda)
    max_step = torch.as_tensor(panda.velocity_limits, dtype=torch.float32) / policy.config.command_rate
    path = torch.cat([batch["observation.state"][:, -1:, :7], actions[..., :7]], dim=1)
    assert (path.diff(dim=1).abs() <= max_step + 1e-6).all()


def test_same_noise_gives_the_same_chunk_and_wrong_noise_is_rejected(policy, panda):
    policy.eval()
    noise = torch.randn(policy.noise_shape(BATCH), generator=torch.Generator().manual_seed(3))
    first = policy.predict_action_chunk(observation(panda), noise=noise)
    second = policy.predict_action_chunk(observation(panda), noise=noise)
    torch.testing.assert_close(first, second, rtol=0, atol=0)
    with pytest.raises(ValueError, match="noise must have shape"):
        policy.predict_action_chunk(observation(panda), noise=torch.zeros(BATCH, 8, 3))


def test_select_action_executes_exactly_the_predicted_chunk_in_order(policy, panda):
    """One chunk per n_action_steps, the actions predict_action_chunk returns; reset() starts over."""
    policy.eval()
    policy.reset()
    single = {key: value[:, -1] for key, value in observation(panda, seed=5).items()}  # env steps: no time axis
    # A fresh queue repeats the first observation T_o times.
    obs = {key: torch.stack([value, value], dim=1) for key, value in single.items()}
    noise = torch.randn(policy.noise_shape(BATCH), generator=torch.Generator().manual_seed(4))
    chunk = policy.predict_action_chunk(obs, noise=noise)
    assert chunk.shape == (BATCH, policy.config.n_action_steps, 8)
    steps = [policy.select_action(dict(single), noise=noise) for _ in range(policy.config.n_action_steps)]
    torch.testing.assert_close(torch.stack(steps, dim=1), chunk, rtol=0, atol=0)
    assert len(policy._queues["action"]) == 0
    policy.reset()
    assert all(len(queue) == 0 for queue in policy._queues.values())


def test_the_chunk_holds_still_where_the_network_gives_non_finite_joints(panda):
    """A non-finite joint command holds the step before (the first: the robot's joints)."""
    from lerobot_kadp.kinematics.command_limits import safe_joint_chunk

    lower, upper = torch.as_tensor(panda.lower), torch.as_tensor(panda.upper)
    current = torch.as_tensor(panda.home, dtype=torch.float64)[None]
    chunk = current[:, None].repeat(1, 3, 1) + 0.01
    chunk[0, 0, 2] = float("nan")
    chunk[0, 2, 4] = float("inf")
    safe = safe_joint_chunk(chunk, lower, upper, torch.full((7,), 0.5, dtype=torch.float64), reference=current)
    assert torch.isfinite(safe).all()
    assert safe[0, 0, 2] == current[0, 2] and safe[0, 2, 4] == safe[0, 1, 4]
    with pytest.raises(ValueError, match="no earlier command"):
        safe_joint_chunk(chunk, lower, upper)


# ---------------------------------------------------------------------------- checkpoints
def test_save_and_load_give_identical_actions(policy, panda, tmp_path):
    policy.eval()
    noise = torch.randn(policy.noise_shape(BATCH), generator=torch.Generator().manual_seed(7))
    before = policy.predict_action_chunk(observation(panda), noise=noise)
    policy.save_pretrained(tmp_path)
    loaded = KADPPolicy.from_pretrained(tmp_path)
    after = loaded.predict_action_chunk(observation(panda), noise=noise)
    torch.testing.assert_close(before, after, rtol=0, atol=0)


def test_ik_mlp_forward_map_is_fitted_once_and_stored(panda, tmp_path):
    policy = make_policy(forward_map="mlp", ik_mlp_steps=5, ik_mlp_hidden_dim=16, ik_mlp_batch_size=32)
    assert not bool(policy.model.ik_mlp_fitted)
    assert not any(p is q for p in policy.get_optim_params() for q in policy.model.ik_mlp.parameters())
    loss, _ = policy.forward(training_batch(panda))
    assert torch.isfinite(loss) and bool(policy.model.ik_mlp_fitted)
    policy.save_pretrained(tmp_path)
    loaded = KADPPolicy.from_pretrained(tmp_path)
    assert bool(loaded.model.ik_mlp_fitted)
    weights = {k: v.clone() for k, v in loaded.model.ik_mlp.state_dict().items()}
    torch.testing.assert_close(weights, policy.model.ik_mlp.state_dict())
    loaded.train()
    loaded.forward(training_batch(panda))  # must not refit
    torch.testing.assert_close(loaded.model.ik_mlp.state_dict(), weights)


# ---------------------------------------------------------------------------- validation
def test_validate_features_names_the_missing_point_cloud():
    with pytest.raises(ValueError, match="observation.pointcloud"):
        KADPPolicy(KADPConfig(device="cpu", **features(with_cloud=False)))


def test_validate_features_rejects_a_state_of_the_wrong_size():
    with pytest.raises(ValueError, match=r"observation.state.*\(8,\)"):
        KADPPolicy(KADPConfig(device="cpu", **features(state_dim=7)))


def test_a_config_that_names_no_arm_takes_the_datasets_with_the_settings_that_arm_decides():
    config = KADPConfig(device="cpu")
    assert config.robot == "panda" and config.nodes == "node8"
    assert config.adopt_dataset_robot("so101_follower") == "so101"  # LeRobot's robot type of the SO-101
    so101 = KADPConfig(device="cpu", robot="so101")
    for name in ("robot", "nodes", "gripper_max_opening", "workspace_low", "workspace_high", "kinematic_constraints"):
        assert getattr(config, name) == getattr(so101, name), name
    # Adopted once: a second dataset name does not move it again.
    assert config.adopt_dataset_robot("panda") is None and config.robot == "so101"

    # What the user set stays: a named arm, and settings given beside an adopted arm.
    named = KADPConfig(device="cpu", robot="panda")
    assert named.adopt_dataset_robot("panda_kitchen") is None and named.robot == "panda"
    boxed = KADPConfig(device="cpu", workspace_low=(0.1, -0.3, 0.0), workspace_high=(0.8, 0.3, 0.6), nodes="node5")
    assert boxed.adopt_dataset_robot("panda_kitchen") == "panda_kitchen"
    assert boxed.workspace_low == (0.1, -0.3, 0.0) and boxed.nodes == "node5" and boxed.kinematic_constraints is False
    # An arm KADP does not know, or none, leaves the default.
    for robot_type in ("koch_follower", None, ""):
        other = KADPConfig(device="cpu")
        assert other.adopt_dataset_robot(robot_type) is None and other.robot == "panda"


def test_the_policy_adopts_the_arm_of_the_dataset_lerobot_passes_it(panda):
    from types import SimpleNamespace

    from lerobot_kadp.kinematics.registry import get_description

    kitchen = KADPPolicy(KADPConfig(device="cpu", **features()), dataset_meta=SimpleNamespace(robot_type="panda_kitchen", features={}))
    assert kitchen.config.robot == "panda_kitchen"
    lower, _ = get_description("panda_kitchen").joint_limits["robot:panda0_joint6"]
    assert kitchen.robot.lower[5] == pytest.approx(lower) and lower > panda.lower[5]
    plain = KADPPolicy(KADPConfig(device="cpu", **features()))
    assert plain.config.robot == "panda" and plain.robot.lower[5] == pytest.approx(panda.lower[5])
    # An adopted arm's joint convention still checks the dataset's names (LeRobot checked them
    # against the default arm, before the policy adopted the dataset's).
    wrong_names = {"observation.state": {"names": [f"j{i}" for i in range(6)]}, "action": {"names": None}}
    so101_features = {
        "input_features": {
            "observation.state": PolicyFeature(FeatureType.STATE, (6,)),
            POINTCLOUD_KEY: PolicyFeature(FeatureType.ENV, (NUM_POINTS, 3)),
        },
        "output_features": {"action": PolicyFeature(FeatureType.ACTION, (6,))},
    }
    with pytest.raises(SettingError, match="shoulder_pan.pos"):
        KADPPolicy(KADPConfig(device="cpu", **so101_features),
                   dataset_meta=SimpleNamespace(robot_type="so101_follower", features=wrong_names))


def test_config_rejects_bad_settings():
    with pytest.raises(SettingError, match="action_space"):
        KADPConfig(device="cpu", action_space="cartesian")
    with pytest.raises(SettingError, match="redundant_joint"):
        KADPConfig(device="cpu", action_space="erj", redundant_joint=8)
    # The paper's node ablations run without constraints, which their nodes cannot carry.
    assert KADPConfig(device="cpu").kinematic_constraints is True
    for nodes in ("node5", "node3"):
        assert KADPConfig(device="cpu", nodes=nodes).kinematic_constraints is False
        with pytest.raises(SettingError, match=rf"{nodes}.*kinematic_constraints=false"):
            KADPConfig(device="cpu", nodes=nodes, kinematic_constraints=True)
    with pytest.raises(SettingError, match="horizon"):
        KADPConfig(device="cpu", horizon=6)
    with pytest.raises(SettingError, match="encoder_points"):
        KADPConfig(device="cpu", encoder_points=-1)
    with pytest.raises(SettingError, match="intermediate_ik_iterations"):
        KADPConfig(device="cpu", intermediate_ik_iterations=-2)
    with pytest.raises(SettingError, match="ema_update_every"):
        KADPConfig(device="cpu", ema_update_every=0)
    paper = KADPConfig(device="cpu", preset="paper")
    assert paper.down_dims == (256, 512, 1024) and paper.encoder_points == 0
    assert KADPConfig(device="cpu").encoder_points == 256
    schedule = KADPConfig(device="cpu").get_scheduler_preset()
    assert schedule.name == "cosine" and schedule.num_warmup_steps == 500  # DP3's schedule


# ---------------------------------------------------------------------------- processors
def test_safety_step_makes_any_action_safe_and_remembers_nothing(panda):
    step = KADPActionSafetyProcessorStep(
        lower=list(panda.lower), upper=list(panda.upper), home=list(panda.home), max_step=[0.1] * 7
    )
    action = torch.tensor([[0.0, 10.0, -10.0, -1.0, 0.0, 0.0, 0.5, 0.7]])
    safe = step.action(action)
    assert safe[0, 1] == pytest.approx(panda.upper[1]) and safe[0, 2] == pytest.approx(panda.lower[2])
    assert safe[0, 7] == 1.0
    # No memory between calls: a far command right after is clamped, not pulled toward the last one.
    far = torch.tensor([[1.0, -1.0, 0.05, -1.5, 0.0, 0.5, 0.0, 0.2]])
    torch.testing.assert_close(step.action(far), KADPActionSafetyProcessorStep(**step.get_config()).action(far))
    assert step.action(far)[0, 0] == 1.0 and step.action(far)[0, 7] == 0.0
    # A lone non-finite command has nothing safe to stand for it: refused, not replaced by a jump.
    with pytest.raises(ValueError, match="non-finite"):
        step.action(torch.tensor([[float("nan")] * 8]))
    with pytest.raises(ValueError, match="8"):
        step.action(torch.zeros(1, 7))


def test_safety_step_rate_limits_and_holds_along_a_chunk(panda):
    step = KADPActionSafetyProcessorStep(
        lower=list(panda.lower), upper=list(panda.upper), home=list(panda.home), max_step=[0.1] * 7
    )
    chunk = torch.zeros(1, 3, 8)
    chunk[0, :, 3] = -1.5
    chunk[0, 1, :3] = torch.tensor([1.0, -1.0, 0.05])
    chunk[0, 2, 0] = float("nan")
    chunk[0, 2, 7] = float("nan")
    chunk[0, 1, 7] = 1.0
    safe = step.action(chunk)
    torch.testing.assert_close(safe[0, 1, :3], torch.tensor([0.1, -0.1, 0.05]))  # limited against step 0
    assert safe[0, 2, 0] == safe[0, 1, 0]  # non-finite: holds the step before
    assert safe[0, 2, 7] == 1.0  # the gripper too
    with pytest.raises(ValueError, match="max_step"):
        KADPActionSafetyProcessorStep(lower=[0.0], upper=[1.0], home=[0.5], max_step=[0.0])


def test_processors_save_and_load_with_the_safety_step(tmp_path, panda):
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action

    config = KADPConfig(device="cpu", **features())
    preprocessor, postprocessor = make_kadp_pre_post_processors(config)
    postprocessor.save_pretrained(tmp_path)
    loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_postprocessor.json",
        to_transition=policy_action_to_transition, to_output=transition_to_policy_action,
    )
    assert any(isinstance(step, KADPActionSafetyProcessorStep) for step in loaded.steps)
    out = loaded(torch.tensor([[0.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2]]))
    assert out[0, 1] == pytest.approx(panda.upper[1]) and out[0, 3] == pytest.approx(panda.upper[3])
    assert out[0, 7] == 0.0
    # Identity normalisation: observations pass unchanged (only a batch axis is added).
    obs = observation(panda)
    processed = preprocessor({key: value[0, -1] for key, value in obs.items()})
    torch.testing.assert_close(processed[POINTCLOUD_KEY][0], obs[POINTCLOUD_KEY][0, -1])


# ---------------------------------------------------------------------------- the real CLIs
CLI_POINTS = "256"


def test_lerobot_train_then_lerobot_eval_round_trip(tmp_path, panda):
    """Record 1 demo, train 4 steps (eval + checkpoint at step 4), evaluate the checkpoint."""
    dataset = tmp_path / "dataset"
    done = run(script("kadp-collect"), "--task", "PickCube-v0", "--episodes", "1", "--root", str(dataset),
               "--repo-id", "local/kadp_cli", "--num-points", CLI_POINTS, "--no-progress")
    assert done.returncode == 0, done.stderr[-3000:]

    out = tmp_path / "train"
    env_args = ["--env.type=kadp", "--env.task=PickCube-v0", f"--env.num_points={CLI_POINTS}", "--env.episode_length=30"]
    done = run(
        script("lerobot-train"), "--policy.type=kadp", "--dataset.repo_id=local/kadp_cli", f"--dataset.root={dataset}",
        *env_args, "--policy.device=cpu", "--policy.push_to_hub=false", "--steps=4", "--batch_size=2",
        # The periodic evaluation in async vector envs (forkserver workers must find gym_kadp).
        "--env_eval_freq=4", "--eval.n_episodes=2", "--eval.batch_size=2", "--eval.use_async_envs=true",
        "--save_freq=4", "--log_freq=1", "--num_workers=0", f"--output_dir={out}",
    )
    assert done.returncode == 0, done.stderr[-5000:]
    log = done.stdout + done.stderr
    losses = [float(part.split(":")[1]) for part in log.split() if part.startswith("loss:")]
    assert len(losses) == 4 and all(np.isfinite(losses)), losses
    assert "pc_success" in log and "node_error_mm:" in log
    assert "lerobot_kadp: reading local/kadp_cli" in log and "from memory" in log  # the plugin's fast reader
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    assert (checkpoint / "model.safetensors").is_file()
    assert "kadp_action_safety_processor" in (checkpoint / "policy_postprocessor.json").read_text()

    eval_out = tmp_path / "eval"
    done = run(
        script("lerobot-eval"), f"--policy.path={checkpoint}", *env_args, "--eval.n_episodes=1",
        "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={eval_out}",
    )
    assert done.returncode == 0, done.stderr[-5000:]
    assert "pc_success" in done.stdout + done.stderr
    info = json.loads((eval_out / "eval_info.json").read_text())
    assert 0.0 <= info["overall"]["pc_success"] <= 100.0

    # Batched, asynchronous evaluation: three envs at once, each warm-started from its own joints.
    done = run(
        script("lerobot-eval"), f"--policy.path={checkpoint}", *env_args, "--eval.n_episodes=3",
        "--eval.batch_size=3", "--eval.use_async_envs=true", "--policy.device=cpu", f"--output_dir={tmp_path / 'eval3'}",
    )
    assert done.returncode == 0, done.stderr[-5000:]
    batched = json.loads((tmp_path / "eval3" / "eval_info.json").read_text())
    assert batched["overall"]["n_episodes"] == 3 and len(batched["per_task"][0]["metrics"]["successes"]) == 3

    # lerobot-train --resume=true of a KADP run killed midway: tests/cli/test_quickstart.py (e2e).

    loaded = KADPPolicy.from_pretrained(checkpoint)
    again = KADPPolicy.from_pretrained(checkpoint)
    obs = observation(panda)
    obs[POINTCLOUD_KEY] = torch.rand(BATCH, 2, int(CLI_POINTS), 3)
    noise = torch.randn(loaded.noise_shape(BATCH), generator=torch.Generator().manual_seed(0))
    first = loaded.predict_action_chunk(obs, noise=noise)
    assert_safe_actions(first, panda)
    torch.testing.assert_close(first, again.predict_action_chunk(obs, noise=noise), rtol=0, atol=0)


@pytest.fixture(scope="module")
def cli_dataset(tmp_path_factory) -> Path:
    """One recorded PickCube demo, shared by the variant round trips."""
    root = tmp_path_factory.mktemp("variants") / "dataset"
    done = run(script("kadp-collect"), "--task", "PickCube-v0", "--episodes", "1", "--root", str(root),
               "--repo-id", "local/kadp_variants", "--num-points", CLI_POINTS, "--no-progress")
    assert done.returncode == 0, done.stderr[-3000:]
    return root


@pytest.mark.parametrize(
    "variant",
    ["--policy.action_space=ee", "--policy.action_space=erj", "--policy.action_space=joint",
     "--policy.nodes=node5", "--policy.kinematic_constraints=false"],
)
@pytest.mark.e2e
def test_every_variant_trains_and_evaluates_through_the_clis(tmp_path, cli_dataset, variant):
    """The paper's baselines and ablations go through lerobot-train and lerobot-eval the same way."""
    out = tmp_path / "train"
    env_args = ["--env.type=kadp", "--env.task=PickCube-v0", f"--env.num_points={CLI_POINTS}", "--env.episode_length=12"]
    done = run(
        script("lerobot-train"), "--policy.type=kadp", variant, "--dataset.repo_id=local/kadp_variants",
        f"--dataset.root={cli_dataset}", *env_args, "--policy.device=cpu", "--policy.push_to_hub=false",
        "--steps=2", "--batch_size=2", "--env_eval_freq=2", "--eval.n_episodes=1", "--eval.batch_size=1",
        "--save_freq=2", "--log_freq=1", "--num_workers=0", f"--output_dir={out}",
    )
    assert done.returncode == 0, done.stderr[-5000:]
    key, value = variant.removeprefix("--policy.").split("=")
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    saved = json.loads((checkpoint / "config.json").read_text())
    assert str(saved[key]).lower() == value

    eval_out = tmp_path / "eval"
    done = run(
        script("lerobot-eval"), f"--policy.path={checkpoint}", *env_args, "--eval.n_episodes=1",
        "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={eval_out}",
    )
    assert done.returncode == 0, done.stderr[-5000:]
    info = json.loads((eval_out / "eval_info.json").read_text())
    assert 0.0 <= info["overall"]["pc_success"] <= 100.0
    log = done.stdout + done.stderr
    metrics = json.loads(log.split("chunk metrics: ", 1)[1].splitlines()[0])
    assert metrics["chunks"] >= 3 and metrics["inference_s_per_chunk_median"] > 0  # 12 steps, 4 per chunk
    if value == "joint":
        assert metrics["prediction_ik_error_mm_mean"] is None and metrics["command_ik_error_mm_mean"] is None
    else:
        assert metrics["prediction_ik_error_mm_mean"] >= metrics["command_ik_error_mm_mean"] >= 0.0


def test_hub_upload_folder_holds_everything_from_pretrained_needs(tmp_path, monkeypatch, panda):
    """What lerobot-train's --policy.push_to_hub=true uploads, captured offline, loads back."""
    from fnmatch import fnmatch
    from types import SimpleNamespace

    from huggingface_hub import HfApi, RepoCard
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    hub = tmp_path / "hub"

    def create_repo(self, repo_id, **kwargs):
        return SimpleNamespace(repo_id=repo_id)

    def upload_folder(self, repo_id, folder_path, allow_patterns=None, **kwargs):
        for path in Path(folder_path).rglob("*"):
            name = str(path.relative_to(folder_path))
            if path.is_file() and (allow_patterns is None or any(fnmatch(name, p) for p in allow_patterns)):
                target = hub / repo_id / name
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy(path, target)
        return SimpleNamespace(commit_url="offline", repo_url=SimpleNamespace(url=f"offline/{repo_id}"))

    # Only the Hub's network endpoints are replaced: repo creation, upload, card validation.
    monkeypatch.setattr(HfApi, "create_repo", create_repo)
    monkeypatch.setattr(HfApi, "upload_folder", upload_folder)
    monkeypatch.setattr(RepoCard, "validate", lambda self, repo_type=None: None)

    torch.manual_seed(0)
    config = KADPConfig(device="cpu", repo_id="someone/kadp_pick_cube", **features())
    policy = KADPPolicy(config)
    preprocessor, postprocessor = make_kadp_pre_post_processors(config)
    train_config = TrainPipelineConfig(dataset=DatasetConfig(repo_id="local/kadp_demos"), policy=config)
    policy.push_model_to_hub(train_config)
    preprocessor.push_to_hub(config.repo_id)
    postprocessor.push_to_hub(config.repo_id)

    folder = hub / "someone" / "kadp_pick_cube"
    names = {path.name for path in folder.iterdir()}
    assert {"config.json", "model.safetensors", "README.md", "train_config.json"} <= names
    assert {"policy_preprocessor.json", "policy_postprocessor.json"} <= names
    card = (folder / "README.md").read_text()
    assert "| robot | `panda` |" in card and "| nodes | `node8` |" in card and "`node` (KADP)" in card
    assert "local/kadp_demos" in card and "lerobot-eval --policy.path=someone/kadp_pick_cube" in card

    loaded = KADPPolicy.from_pretrained(folder)
    obs = observation(panda)
    noise = torch.randn(policy.noise_shape(BATCH), generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(
        loaded.predict_action_chunk(obs, noise=noise), policy.predict_action_chunk(obs, noise=noise), rtol=0, atol=0
    )
    loaded_pre, loaded_post = make_kadp_pre_post_processors(loaded.config, pretrained_path=str(folder))
    assert [type(step).__name__ for step in loaded_post.steps] == [type(step).__name__ for step in postprocessor.steps]


@pytest.mark.parametrize("backbone_lr", [None, 1e-5])
def test_the_model_card_gives_the_learning_rates_the_policy_trained_at(backbone_lr):
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    from lerobot_kadp.policy.model_card import kadp_model_card

    config = KADPConfig(device="cpu", optimizer_lr=1e-3, optimizer_lr_backbone=backbone_lr, **features())
    train_config = TrainPipelineConfig(dataset=DatasetConfig(repo_id="local/kadp_demos"), policy=config, steps=3000,
                                       batch_size=8, seed=1001)
    card = str(kadp_model_card(config, train_config))
    trunks = "" if backbone_lr is None else " (camera trunks 1e-05)"
    assert f"3000 steps of batch 8 at learning rate 0.001{trunks}, seed 1001" in card


def test_traced_sampling_gives_the_eager_chunk_and_leaves_the_state_dict_alone(panda):
    traced, eager = make_policy(), make_policy(traced_inference=False)
    traced.eval(), eager.eval()
    keys = set(traced.state_dict())
    noise = torch.randn(traced.noise_shape(BATCH), generator=torch.Generator().manual_seed(11))
    first = traced.predict_action_chunk(observation(panda, seed=2), noise=noise)
    second = eager.predict_action_chunk(observation(panda, seed=2), noise=noise)
    torch.testing.assert_close(first, second, rtol=0, atol=1e-4)
    assert traced.model._traced_networks and not eager.model._traced_networks
    assert set(traced.state_dict()) == keys


def test_a_truncated_checkpoint_names_the_file(policy, tmp_path):
    policy.save_pretrained(tmp_path)
    weights = tmp_path / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(ValueError, match=r"model\.safetensors.*truncated or corrupt"):
        KADPPolicy.from_pretrained(tmp_path)
