"""Joint-space observations and actions -> the normalised features KADP's networks read.

Datasets and robots speak joints; the networks read the arm in the action space's
features (nodes = FK(joints) for KADP, :mod:`lerobot_kadp.policy.action_spaces`), the gripper as
one channel, and the point cloud in the ONE workspace map it shares with the nodes. This
module is the single place that conversion happens: the preprocessor step runs it on every
batch (so a plain joint-space LeRobotDataset trains without re-recording), and the policy
runs the same code itself when it is called on raw observations (scripts, benchmarks, tests).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
from torch import Tensor

from lerobot_kadp.policy.action_spaces import ActionSpace, DiffusionSettings, make_action_space
from lerobot_kadp.policy.gripper_channel import command_to_channel
from lerobot_kadp.kinematics import RobotKinematics, load_robot
from lerobot_kadp.policy.networks.point_encoder import farthest_point_subsample
from lerobot_kadp.policy.normalization import WorkspaceNormalizer

ARM_FEATURES_KEY = "observation.arm_features"
"""Observation features (..., D + 1): the arm in the action space's features, then the gripper opening."""
CLOUD_FEATURES_KEY = "observation.pointcloud_features"
"""The point cloud thinned to ``encoder_points`` and in the shared workspace map (..., P, 3)."""
ACTION_FEATURES_KEY = "action_arm_features"
"""Training targets (B, H, D + 1): the action's arm features, then the gripper channel (+1 / -1)."""


@dataclass(frozen=True)
class FeatureSettings:
    """What the conversion depends on: the one list of these fields.

    Every field is the KADPConfig field or property of the same name (``redundant_joint``
    is 1-based, as there; ``uses_pointcloud`` says whether the cloud is read, False for a
    camera policy), and the preprocessor step saves exactly these in the checkpoint.
    """

    robot: str = "panda"
    nodes: str = "node8"
    action_space: str = "node"
    redundant_joint: int = 1
    workspace_low: tuple[float, float, float] = (-0.4, -0.8, -0.1)
    workspace_high: tuple[float, float, float] = (1.1, 0.8, 1.3)
    gripper_max_opening: float = 0.08
    encoder_points: int = 0
    ik_node_weights: tuple[float, ...] | None = None
    uses_pointcloud: bool = True

    def __post_init__(self) -> None:
        # JSON and configs hand lists; the settings keep tuples, so equal settings compare equal.
        for name in ("workspace_low", "workspace_high", "ik_node_weights"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(float(v) for v in value))

    @classmethod
    def from_config(cls, config) -> FeatureSettings:
        """The settings of a :class:`~lerobot_kadp.policy.configuration_kadp.KADPConfig`."""
        return cls(**{f.name: getattr(config, f.name) for f in fields(cls)})

    def as_json(self) -> dict[str, Any]:
        """Plain JSON values (lists for tuples), as a processor step's config holds them."""
        data = asdict(self)
        return {name: list(value) if isinstance(value, tuple) else value for name, value in data.items()}


def _first_non_finite(values: Tensor, origin: Mapping[str, Any] | None) -> str:
    """Where the first NaN or inf of ``values`` (..., J + 1) lies, in words.

    A leading batch dimension is the sample (with its episode and frame when ``origin``
    holds ``episode_index`` and ``frame_index`` or ``index``, one per sample), a middle one
    the step (of an action chunk or an observation history), the last the joint or gripper.
    """
    *leading, channel = (int(i) for i in (~torch.isfinite(values)).nonzero()[0])
    value = "the gripper" if channel == values.shape[-1] - 1 else f"joint {channel + 1}"
    if not leading:
        return value
    sample = leading[0]
    known = [
        f"{name} {int(origin[key].reshape(-1)[sample])}"
        for key, name in (("episode_index", "episode"), ("frame_index", "frame"), ("index", "dataset index"))
        if origin is not None and torch.is_tensor(origin.get(key)) and origin[key].numel() > sample
    ]
    where = f"batch sample {sample}" + (f" ({', '.join(known)})" if known else "")
    steps = [f"step {step} of {size}" for step, size in zip(leading[1:], values.shape[1:-1])]
    return ", ".join([where, *steps, value])


class FeatureConverter:
    """Joints and clouds -> network features, for one :class:`FeatureSettings`.

    Attributes:
        robot: the node kinematics (FK for features, IK for node-space sampling).
        workspace: the one affine map shared by point cloud and nodes.
        action_space: the action space whose features the arm is given in.
    """

    def __init__(self, settings: FeatureSettings, diffusion: DiffusionSettings | None = None) -> None:
        self.settings = settings
        self.robot: RobotKinematics = load_robot(settings.robot, settings.nodes, node_weights=settings.ik_node_weights)
        self.workspace = WorkspaceNormalizer(settings.workspace_low, settings.workspace_high)
        self.action_space: ActionSpace = make_action_space(
            settings.action_space, self.robot, self.workspace, diffusion, settings.redundant_joint - 1
        )

    @property
    def state_dim(self) -> int:
        """Width of the observation's arm features: the action space's plus the gripper opening."""
        return self.action_space.dim + 1

    def _checked_joints(self, values: Tensor, key: str, origin: Mapping[str, Any] | None = None) -> Tensor:
        expected = self.robot.num_joints + 1
        if values.shape[-1] != expected:
            raise ValueError(
                f"'{key}' must end in {expected} values ({self.robot.num_joints} joints of {self.robot.name!r} "
                f"+ gripper), got shape {tuple(values.shape)}"
            )
        if not torch.isfinite(values).all():
            raise ValueError(
                f"'{key}' contains NaN or inf at {_first_non_finite(values, origin)}; "
                "expected finite joint angles and gripper values"
            )
        return values.float()

    def observation_features(self, state: Tensor, cloud: Tensor) -> tuple[Tensor, Tensor]:
        """state (..., J + 1), cloud (..., P, 3) -> (arm features (..., D + 1), cloud features (..., K, 3))."""
        return self.arm_features(state), self.cloud_features(cloud)

    def arm_features(self, state: Tensor) -> Tensor:
        """state (..., J + 1) joints (rad) + gripper opening (m) -> (..., D + 1): the arm in the action
        space's features, then the opening scaled to [-1, 1]. ValueError for a wrong width or non-finite values."""
        state = self._checked_joints(state, "observation.state")
        joints = state[..., : self.robot.num_joints]
        opening = state[..., self.robot.num_joints :] / self.settings.gripper_max_opening * 2.0 - 1.0
        return torch.cat([self.action_space.encode(joints), opening], dim=-1)

    def cloud_features(self, cloud: Tensor) -> Tensor:
        """cloud (..., P, 3) in the robot base frame (m) -> (..., K, 3): thinned to ``encoder_points`` by
        farthest point sampling, in the workspace map shared with the nodes. ValueError for a wrong shape."""
        if cloud.shape[-1] != 3 or cloud.ndim < 2:
            raise ValueError(f"'observation.pointcloud' must have shape (..., num_points, 3), got {tuple(cloud.shape)}")
        cloud = cloud.float()
        if self.settings.encoder_points:
            cloud = farthest_point_subsample(cloud, self.settings.encoder_points)
        return self.workspace.normalize(cloud)

    def action_features(self, action: Tensor, origin: Mapping[str, Any] | None = None) -> Tensor:
        """action (..., J + 1) joint targets + gripper command -> (..., D + 1) targets.

        ``origin``: the batch's ``episode_index`` and ``frame_index`` (or ``index``), one per
        sample, if known. Raises ValueError naming where a NaN or inf is (sample, chunk step,
        joint; episode and frame when ``origin`` holds them).
        """
        action = self._checked_joints(action, "action", origin)
        joints = action[..., : self.robot.num_joints]
        with torch.no_grad():
            arm = self.action_space.encode(joints)
        return torch.cat([arm, command_to_channel(action[..., self.robot.num_joints :])], dim=-1)
