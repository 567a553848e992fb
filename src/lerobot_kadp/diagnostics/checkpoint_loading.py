"""A saved policy and its processors, built the way ``lerobot-eval`` builds them, for the probes."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def load_as_lerobot_eval(checkpoint: str | Path, env_config: Any) -> tuple[Any, Any, Any, Any]:
    """(policy in eval mode on the CPU, preprocessor, postprocessor, env preprocessor) of a
    ``pretrained_model`` folder, for an env of ``env_config`` (a LeRobot ``EnvConfig``).

    Any policy type LeRobot knows (KADP's plugin included) loads; the processors are the
    checkpoint's own saved ones, moved to the CPU.

    Raises:
        ValueError: the folder holds no saved policy (no ``config.json``).
    """
    checkpoint = str(checkpoint)
    if not (Path(checkpoint) / "config.json").is_file():
        raise ValueError(f"{checkpoint} must be a saved policy folder (pretrained_model) with config.json")
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.factory import make_env_pre_post_processors
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    config = PreTrainedConfig.from_pretrained(checkpoint)
    config.pretrained_path, config.device = checkpoint, "cpu"
    policy = make_policy(cfg=config, env_cfg=env_config)
    policy.eval()
    pre, post = make_pre_post_processors(
        policy_cfg=config, pretrained_path=checkpoint, preprocessor_overrides={"device_processor": {"device": "cpu"}}
    )
    env_pre, _ = make_env_pre_post_processors(env_cfg=env_config, policy_cfg=config)
    return policy, pre, post, env_pre
