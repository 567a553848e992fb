"""kadp-collect through its real CLI, and the env type ``kadp`` through LeRobot's registry."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from lerobot_kadp.errors import SettingError

from helpers.cli import collect, run, run_entry_point, script


def test_collect_writes_a_dataset_lerobot_loads(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "pick"
    done = collect(root, "--episodes", "2", "--cameras", "front,wrist", "--image-size", "48")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["episodes_kept"] == 2 and summary["attempts"] >= 2
    assert 0 < summary["expert_success_rate"] <= 1 and summary["seconds"] > 0

    dataset = LeRobotDataset("local/test_pick", root=root)
    assert dataset.num_episodes == 2
    assert dataset.features["observation.state"]["shape"] == (8,)
    assert dataset.features["observation.pointcloud"]["shape"] == (128, 3)
    assert dataset.features["action"]["names"][-1] == "gripper_close"
    frame = dataset[0]
    assert frame["observation.pointcloud"].shape == (128, 3)
    assert frame["observation.images.front"].shape[0] == 3
    assert frame["task"] == "Pick up the red cube and lift it."
    # The recorded actions are the env's own action format: joints inside limits + gripper flag.
    actions = np.array(dataset.hf_dataset.data.column("action").to_pylist())  # the column, no frame decoded
    assert set(np.unique(actions[:, 7])) <= {0.0, 1.0}
    assert dataset.meta.robot_type == "panda"


@pytest.mark.parametrize("task, arm", [("PickCube-v0", "panda"), ("KitchenMicrowave-v0", "panda_kitchen"),
                                       ("SO101PickCube-v0", "so101")])
def test_a_recording_names_the_arm_its_task_runs(task, arm):
    """The dataset's robot_type is how a policy that names no arm learns the kitchen's joint-6 bound."""
    import gymnasium as gym

    import gym_kadp  # noqa: F401
    from lerobot_kadp.data.recording import feature_names_of, recorded_arm

    from lerobot_kadp.kinematics.registry import robot_for_dataset_type

    env = gym.make(f"gym_kadp/{task}", num_points=64)
    try:
        description = recorded_arm(env, task)
    finally:
        env.close()
    assert description.name == arm
    assert robot_for_dataset_type(feature_names_of(description)[2]) == arm


def test_a_recording_is_not_topped_up_with_another_point_sampling(tmp_path):
    from lerobot_kadp.data.recording import RecordingError, record

    root = tmp_path / "pick"
    small = {"pointcloud_resolution": (16, 16), "pointcloud_cameras": ("front",)}
    first = record("PickCube-v0", 1, root, "local/test_share", num_points=64, progress=False,
                   env_kwargs={**small, "object_point_share": 0.5})
    assert first["episodes_kept"] == 1
    sidecar = json.loads((root / "kadp_collect.json").read_text())
    assert sidecar["settings"]["object_point_share"] == 0.5
    with pytest.raises(RecordingError, match="object_point_share"):
        record("PickCube-v0", 2, root, "local/test_share", num_points=64, progress=False, resume=True, env_kwargs=small)
    # Nothing already written was lost, and the same settings continue it.
    assert json.loads((root / "kadp_collect.json").read_text())["kept"] == 1
    again = record("PickCube-v0", 2, root, "local/test_share", num_points=64, progress=False, resume=True,
                   env_kwargs={**small, "object_point_share": 0.5})
    assert again["episodes_kept"] == 2


def test_a_recording_of_an_older_expert_is_not_topped_up(tmp_path):
    """Demonstrations of a changed plan must not be mixed into a recording of the old one."""
    from gym_kadp.experts.registry import make_expert

    from lerobot_kadp.data.recording import RecordingError, record

    class RevisedExpert(type(make_expert("PickCube-v0"))):
        revision = 7

    root = tmp_path / "pick"
    small = {"pointcloud_resolution": (16, 16), "pointcloud_cameras": ("front",)}
    record("PickCube-v0", 1, root, "local/test_revision", num_points=64, progress=False, env_kwargs=small)
    assert json.loads((root / "kadp_collect.json").read_text())["settings"]["expert_revision"] == 1
    with pytest.raises(RecordingError, match="revision 1 of the PickCube-v0 expert, which is now at revision 7"):
        record("PickCube-v0", 2, root, "local/test_revision", num_points=64, progress=False, resume=True,
               env_kwargs=small, expert=RevisedExpert())
    assert json.loads((root / "kadp_collect.json").read_text())["kept"] == 1



def test_a_noisy_recording_keeps_the_experts_actions_and_is_not_mixed_with_a_clean_one(tmp_path):
    """Noise moves the recorded states off the clean run's while the labels stay the plan's."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_kadp.data.recording import RecordingError, record

    small = {"pointcloud_resolution": (16, 16), "pointcloud_cameras": ("front",)}
    columns = {}
    for name, noise in (("clean", 0.0), ("noisy", 0.03)):
        root = tmp_path / name
        summary = record("PickCube-v0", 1, root, f"local/test_{name}", num_points=64, progress=False,
                         env_kwargs=small, action_noise=noise)
        assert summary["episodes_kept"] == 1 and summary["attempts"] == 1  # the same seed 0 both times
        assert json.loads((root / "kadp_collect.json").read_text())["settings"]["action_noise"] == noise
        data = LeRobotDataset(f"local/test_{name}", root=root).hf_dataset.data
        columns[name] = {key: np.array(data.column(key).to_pylist()) for key in ("observation.state", "action")}
    steps = min(len(columns["clean"]["action"]), len(columns["noisy"]["action"]))
    clean_actions, noisy_actions = columns["clean"]["action"][:steps], columns["noisy"]["action"][:steps]
    clean_states, noisy_states = (columns[name]["observation.state"][:steps, :7] for name in ("clean", "noisy"))
    # The expert's plan is made at reset, so its recorded targets are the same; the arm's states are not.
    np.testing.assert_allclose(noisy_actions, clean_actions, atol=1e-6)
    assert 0.01 < np.median(np.abs(noisy_states - clean_states).max(axis=1)) < 0.2
    with pytest.raises(RecordingError, match="action_noise"):
        record("PickCube-v0", 2, tmp_path / "noisy", "local/test_noisy", num_points=64, progress=False,
               resume=True, env_kwargs=small)
    with pytest.raises(RecordingError, match="--action-noise must be a finite standard deviation"):
        record("PickCube-v0", 1, tmp_path / "never", "local/test_never", num_points=64, progress=False,
               action_noise=-0.1)
    assert not (tmp_path / "never").exists()


def test_action_noise_is_correlated_seeded_inside_the_limits_and_spares_the_gripper():
    from gym_kadp.experts.base import ACTION_NOISE_CORRELATION, ActionNoise

    lower, upper = -np.ones(7), np.ones(7)
    action = np.array([0.0] * 6 + [0.99, 1.0])
    def draws(seed: int, steps: int) -> np.ndarray:
        noise = ActionNoise(0.05, lower, upper, seed=seed)
        return np.array([noise(action) for _ in range(steps)])

    noised = draws(3, 4000)
    np.testing.assert_array_equal(draws(3, 10), noised[:10])  # the same seed, the same noise
    assert np.all(noised[:, 7] == 1.0) and np.all(noised[:, :7] <= 1.0) and np.all(noised[:, :7] >= -1.0)
    offsets = noised[:, :6]
    assert 0.04 < offsets.std() < 0.06
    lag_one = np.mean([np.corrcoef(offsets[:-1, j], offsets[1:, j])[0, 1] for j in range(6)])
    assert abs(lag_one - ACTION_NOISE_CORRELATION) < 0.05
    assert not np.array_equal(draws(4, 10), noised[:10])
    with pytest.raises(ValueError, match="finite standard deviation"):
        ActionNoise(float("nan"), lower, upper, seed=0)

@pytest.mark.e2e
def test_collect_never_overwrites_and_resumes(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "pick"
    assert collect(root, "--episodes", "1").returncode == 0
    refused = collect(root, "--episodes", "2")
    assert refused.returncode == 2 and "--resume" in refused.stderr
    assert LeRobotDataset("local/test_pick", root=root).num_episodes == 1

    mismatched = collect(root, "--episodes", "2", "--resume", "--placement", "demo5")
    assert mismatched.returncode == 2 and "same options" in mismatched.stderr

    resumed = collect(root, "--episodes", "2", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout.strip().splitlines()[-1])["episodes_kept"] == 2
    dataset = LeRobotDataset("local/test_pick", root=root)
    assert dataset.num_episodes == 2
    # Resuming continues with new seeds: the two episodes start from different cube positions.
    first = dataset.meta.episodes[0]["dataset_from_index"], dataset.meta.episodes[1]["dataset_from_index"]
    clouds = [dataset[int(i)]["observation.pointcloud"].numpy() for i in first]
    assert not np.allclose(clouds[0].mean(0), clouds[1].mean(0))


def test_collect_rejects_an_unknown_task(tmp_path):
    done = run_entry_point("kadp-collect", "--task", "Juggle-v0", "--root", str(tmp_path / "x"), "--no-progress")
    assert done.returncode == 2
    assert "known tasks" in done.stderr and "PickCube-v0" in done.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.e2e
def test_env_type_kadp_resolves_through_lerobots_registry():
    code = (
        "from lerobot.envs.configs import EnvConfig\n"
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "register_third_party_plugins()\n"
        "config = EnvConfig.get_choice_class('kadp')(task='PickCube-v0', pointcloud_resolution=(16, 16))\n"
        "assert config.gym_id == 'gym_kadp/PickCube-v0', config.gym_id\n"
        "envs = config.create_envs(n_envs=1)\n"
        "vector = envs['kadp'][0]\n"
        "observation, _ = vector.reset(seed=[0])\n"
        "from lerobot.envs.utils import preprocess_observation\n"
        "batch = preprocess_observation(observation)\n"
        "print(sorted(batch), tuple(batch['observation.pointcloud'].shape))\n"
        "vector.close()\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "['observation.pointcloud', 'observation.state'] (1, 1024, 3)" in done.stdout


def test_env_config_features_match_the_dataset_keys():
    from lerobot_kadp.envs.configs import KADPEnvConfig

    config = KADPEnvConfig(task="PickCube-v0", obs_type="pointcloud_pixels", num_points=512)
    assert config.features_map["pointcloud"] == "observation.pointcloud"
    assert config.features["pointcloud"].shape == (512, 3)
    assert config.features_map["pixels/overview"] == "observation.images.overview"
    with pytest.raises(SettingError, match="known tasks"):
        KADPEnvConfig(task="Juggle-v0")
    with pytest.raises(SettingError, match="PickCube-v0 option"):
        KADPEnvConfig(task="OpenDoor-v0", placement="demo5")
