"""The public face of the kinematics core: one object per (robot, node set)."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np
import torch

from lerobot_kadp.kinematics.description import RobotDescription
from lerobot_kadp.kinematics.fk import MuJoCoNodeKinematics, NodeForwardKinematics
from lerobot_kadp.kinematics.ik import IKOptions, IKResult, NodeIK
from lerobot_kadp.kinematics.model import KinematicModel, build_kinematic_model
from lerobot_kadp.kinematics.registry import get_description, get_node_set
from lerobot_kadp.stage_timing import IK, stage


MUJOCO_FK_MAX_BATCH = 512
"""Up to this many configurations, a CPU FK without gradient runs on MuJoCo, one
configuration at a time (a few microseconds each); larger batches amortise
pytorch-kinematics' per-call overhead better."""


class RobotKinematics:
    """Joints <-> nodes for one arm and node set.

    Attributes:
        joint_names: the joints every node set of this arm depends on, in order.
        lower, upper: their limits (rad), numpy arrays.
        home: a valid default configuration.
        node_names: names of the nodes, in the order of ``fk``'s node axis.
    """

    def __init__(
        self,
        description: RobotDescription,
        nodes: str | None = None,
        node_weights: Sequence[float] | None = None,
        ik_options: IKOptions | None = None,
    ) -> None:
        self.description = description
        nodes = nodes or description.node_set_default
        self.node_set = nodes
        self.kinematic_model: KinematicModel = build_kinematic_model(
            description, get_node_set(description.name, nodes)
        )
        self.joint_names = self.kinematic_model.joint_names
        self.node_names = tuple(node.name for node in self.kinematic_model.nodes)
        self.lower = self.kinematic_model.lower.copy()
        self.upper = self.kinematic_model.upper.copy()
        self.home = np.asarray(description.home, dtype=np.float64)
        self.velocity_limits = np.asarray(description.velocity_limits, dtype=np.float64)
        self._fk = NodeForwardKinematics(self.kinematic_model)
        self._node_weights = None if node_weights is None else np.asarray(node_weights, dtype=np.float64)
        self._ik_options = ik_options

    @property
    def name(self) -> str:
        return self.description.name

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_nodes(self) -> int:
        return len(self.node_names)

    def fk(self, q: torch.Tensor) -> torch.Tensor:
        """Nodes ``(..., num_nodes, 3)`` in the base frame from joints ``(..., num_joints)``.

        Differentiable, batched over any leading dimensions, on the tensor's device. A
        small CPU batch that needs no gradient (features of a training batch, the noisy
        actions of the forward process) is computed by MuJoCo instead, the same map at a
        third of the cost; anything else by pytorch-kinematics.
        """
        if (
            torch.is_tensor(q) and q.device.type == "cpu" and not q.requires_grad and q.is_floating_point()
            and q.ndim > 0 and q.shape[-1] == self.num_joints and q.numel() <= MUJOCO_FK_MAX_BATCH * self.num_joints
        ):
            return torch.from_numpy(self._fk_mujoco(q.detach().numpy())).to(q.dtype)
        return self._fk(q)

    @cached_property
    def _fk_mujoco(self) -> MuJoCoNodeKinematics:
        return MuJoCoNodeKinematics(self.kinematic_model)

    @cached_property
    def _ik(self) -> NodeIK:
        return NodeIK(self.kinematic_model, self.home, self._node_weights, self._ik_options)

    @property
    def ik_solver(self) -> NodeIK:
        """The mink solver behind :meth:`ik` (its options, weights and limits)."""
        return self._ik

    def ik(
        self,
        nodes: np.ndarray,
        q_init: np.ndarray | None = None,
        chain: bool = False,
        pinned_joint: int | None = None,
        pinned_values: np.ndarray | None = None,
        max_iterations: int | None = None,
    ) -> IKResult:
        """Joints whose nodes best match ``nodes`` ``(..., num_nodes, 3)``, inside the limits.

        See :meth:`NodeIK.solve`. Raises ValueError on wrongly shaped or non-finite input.
        """
        if torch.is_tensor(nodes):
            nodes = nodes.detach().cpu().numpy()
        if torch.is_tensor(q_init):
            q_init = q_init.detach().cpu().numpy()
        if torch.is_tensor(pinned_values):
            pinned_values = pinned_values.detach().cpu().numpy()
        with stage(IK):
            return self._ik.solve(
                nodes, q_init, chain=chain, pinned_joint=pinned_joint, pinned_values=pinned_values,
                max_iterations=max_iterations,
            )

    def random_configurations(self, count: int, margin: float = 0.0, seed: int | None = None) -> np.ndarray:
        """``count`` configurations uniform in the limit box shrunk by ``margin`` of each range."""
        rng = np.random.default_rng(seed)
        span = self.upper - self.lower
        return rng.uniform(self.lower + margin * span, self.upper - margin * span, size=(count, self.num_joints))


def load_robot(
    robot: str = "panda",
    nodes: str | None = None,
    node_weights: Sequence[float] | None = None,
    ik_options: IKOptions | None = None,
) -> RobotKinematics:
    """Kinematics of a registered arm with one of its node sets (None: the arm's default,
    ``node8`` for the Panda, ``node6`` for the SO-101).

    Raises ValueError naming the known robots or node sets when a name is unknown.
    """
    return RobotKinematics(get_description(robot), nodes, node_weights, ik_options)
