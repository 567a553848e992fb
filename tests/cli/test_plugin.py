"""LeRobot discovers the plugin the way its CLIs do, and the config validates names."""

from __future__ import annotations

import subprocess
import sys

import pytest

from lerobot_kadp.errors import SettingError


def test_kadp_policy_type_known_after_lerobot_plugin_discovery():
    script = (
        "from lerobot.configs.policies import PreTrainedConfig\n"
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "assert 'kadp' not in PreTrainedConfig.get_known_choices()\n"
        "register_third_party_plugins()\n"
        "print(sorted(PreTrainedConfig.get_known_choices()))\n"
        "print(PreTrainedConfig.get_choice_class('kadp').__name__)\n"
        # Discovery imports lerobot_policy_kadp, which must register the plugin's processor steps.
        "from lerobot.processor import ProcessorStepRegistry\n"
        "print(ProcessorStepRegistry.get('kadp_depth_to_pointcloud').__name__)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "'kadp'" in done.stdout
    assert "KADPConfig" in done.stdout
    assert done.stdout.strip().splitlines()[-1] == "DepthToPointCloudProcessorStep"


def test_config_defaults_follow_the_paper():
    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    config = KADPConfig(device="cpu")
    assert config.type == "kadp"
    assert (config.n_obs_steps, config.horizon, config.n_action_steps) == (2, 8, 4)
    assert config.action_delta_indices == list(range(-1, 7))
    optimizer = config.get_optimizer_preset()
    assert optimizer.lr == 1e-4 and optimizer.weight_decay == 1e-6


def test_config_rejects_unknown_node_set():
    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    with pytest.raises(SettingError, match="known node sets"):
        KADPConfig(device="cpu", nodes="node4")


@pytest.mark.parametrize("module", ["lerobot_kadp.kinematics", "gym_kadp"])
def test_kinematics_and_task_suite_import_without_lerobot(module):
    """No side effects: neither LeRobot nor the policy is loaded by the core packages."""
    script = (
        f"import sys, {module}\n"
        "loaded = sorted(m for m in sys.modules if m == 'lerobot' or m.startswith(('lerobot.', 'lerobot_policy_kadp'))"
        " or m in ('lerobot_kadp.policy.modeling_kadp', 'lerobot_kadp.policy.configuration_kadp', 'lerobot_kadp.policy.processor_kadp'))\n"
        "print(loaded)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]", done.stdout


@pytest.mark.e2e
def test_a_bad_setting_on_the_cli_names_the_field_and_its_choices(tmp_path):
    """draccus would hide a ValueError behind "Couldn't instantiate class KADPConfig"."""
    from helpers.cli import run, script

    done = run(script("lerobot-train"), "--policy.type=kadp", "--policy.action_space=foo",
               "--dataset.repo_id=local/none", f"--output_dir={tmp_path / 'never'}", timeout=300)
    assert done.returncode != 0
    assert "action_space must be one of ('node', 'joint', 'ee', 'erj'), got 'foo'" in done.stderr + done.stdout
    done = run(script("lerobot-eval"), "--policy.type=kadp", "--env.type=kadp", "--env.task=Juggle-v0",
               f"--output_dir={tmp_path / 'never'}", timeout=300)
    assert done.returncode != 0 and "Unknown kadp task 'Juggle-v0'; known tasks:" in done.stderr + done.stdout
    assert not (tmp_path / "never").exists()
