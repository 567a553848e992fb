"""The Hub model card of a KADP checkpoint (LeRobot's own card is generic).

It says what a reader needs to use the checkpoint: the robot and its node set, the action
space and whether the kinematic constraints are on, the dataset and training budget, and the
exact ``lerobot-eval`` command that evaluates it on ``gym_kadp``.
"""

from __future__ import annotations

from typing import Any

from huggingface_hub import ModelCard, ModelCardData

VARIANT_NAMES = {"node": "KADP", "joint": "DP3-Joint", "ee": "DP3-EE", "erj": "DP3-ERJ"}

TEMPLATE = """---
{{ card_data }}
---

# {{ title }}

A **Kinematics-Aware Diffusion Policy** checkpoint for [LeRobot](https://github.com/huggingface/lerobot),
trained with the `lerobot_policy_kadp` plugin (`pip install lerobot_policy_kadp`).

| | |
|---|---|
| robot | `{{ robot }}` |
| nodes | `{{ nodes }}` |
| action space | `{{ action_space }}` ({{ variant }}) |
| kinematic constraints | {{ kinematic_constraints }} |
| observation | {{ n_obs_steps }} steps of joint state and a point cloud (`observation.pointcloud`) |
| action | {{ n_action_steps }} of {{ horizon }} predicted steps executed: 7 joint targets + gripper |
| dataset | `{{ dataset }}` |
| training | {{ training }} |

## Evaluate

```bash
lerobot-eval --policy.path={{ policy_path }} {{ env_flags }} --eval.n_episodes=50 --policy.device=cpu
```
"""


def kadp_model_card(config: Any, train_config: Any | None = None, dataset_repo_id: str | None = None) -> ModelCard:
    """The card of a policy with ``config`` (a KADPConfig), trained by ``train_config`` if given."""
    env = getattr(train_config, "env", None)
    task = getattr(env, "task", None)
    env_flags = f"--env.type=kadp --env.task={task}" if task else "--env.type=kadp --env.task=<Task>"
    if env is not None and getattr(env, "num_points", None):
        env_flags += f" --env.num_points={env.num_points}"
    training = "-"
    if train_config is not None:
        training = (f"{train_config.steps} steps of batch {train_config.batch_size} at learning rate "
                    f"{config.optimizer_lr:g}")
        if config.optimizer_lr_backbone is not None:
            training += f" (camera trunks {config.optimizer_lr_backbone:g})"
        training += f", seed {train_config.seed}"
    dataset = dataset_repo_id or getattr(getattr(train_config, "dataset", None), "repo_id", None) or "-"
    variant = VARIANT_NAMES.get(config.action_space, config.action_space)
    card_data = ModelCardData(
        license=getattr(config, "license", None) or "apache-2.0", library_name="lerobot", pipeline_tag="robotics",
        tags=sorted({"robotics", "lerobot", "kadp", "diffusion-policy", "point-cloud", *(config.tags or [])}),
        model_name="kadp", datasets=None if dataset == "-" else dataset,
    )
    return ModelCard.from_template(
        card_data, template_str=TEMPLATE, title=f"{variant} on {task or dataset}", robot=config.robot,
        nodes=config.nodes, action_space=config.action_space, variant=variant,
        kinematic_constraints="on" if config.kinematic_constraints else "off",
        n_obs_steps=config.n_obs_steps, n_action_steps=config.n_action_steps, horizon=config.horizon,
        dataset=dataset, training=training, policy_path=getattr(config, "repo_id", None) or "<checkpoint>",
        env_flags=env_flags,
    )
