"""Configuration of the Kinematics-Aware Diffusion Policy (KADP).

Registering the class under the policy type ``kadp`` is what makes
``lerobot-train --policy.type=kadp`` resolve. The fields here are the ones the
kinematics core already needs (which robot, which node set, the paper's horizons and
optimizer); the network and diffusion fields arrive with the policy itself.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig
from lerobot.optim import AdamWConfig

from lerobot_kadp.kinematics.registry import known_node_sets, known_robots

POLICY_TYPE = "kadp"


@PreTrainedConfig.register_subclass(POLICY_TYPE)
@dataclass
class KADPConfig(PreTrainedConfig):
    """Settings of a KADP policy; the defaults follow Sections IV and V-A of the paper.

    Args:
        robot: name of the arm description the node features are computed for.
        nodes: node set on the arm body that represents state and action (``node8`` is
            the paper's default, ``node5`` and ``node3`` its ablations).
        n_obs_steps: observation history length T_o.
        horizon: action prediction horizon T_a.
        n_action_steps: actions executed per prediction T_e.
    """

    robot: str = "panda"
    nodes: str = "node8"
    n_obs_steps: int = 2
    horizon: int = 8
    n_action_steps: int = 4

    optimizer_lr: float = 1e-4
    optimizer_betas: tuple[float, float] = (0.95, 0.999)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = 1e-6
    optimizer_grad_clip_norm: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.robot not in known_robots():
            raise ValueError(f"Unknown robot {self.robot!r}; known robots: {known_robots()}")
        if self.nodes not in known_node_sets(self.robot):
            raise ValueError(
                f"Unknown node set {self.nodes!r} for robot {self.robot!r}; "
                f"known node sets: {known_node_sets(self.robot)}"
            )
        if not 1 <= self.n_action_steps <= self.horizon:
            raise ValueError(
                f"n_action_steps must be in [1, horizon={self.horizon}], got {self.n_action_steps}"
            )
        if self.n_obs_steps < 1:
            raise ValueError(f"n_obs_steps must be >= 1, got {self.n_obs_steps}")

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        """Checked against the dataset's features once the policy exists (policy issue)."""

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(range(1 - self.n_obs_steps, 1))

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(1 - self.n_obs_steps, 1 - self.n_obs_steps + self.horizon))

    @property
    def reward_delta_indices(self) -> None:
        return None
