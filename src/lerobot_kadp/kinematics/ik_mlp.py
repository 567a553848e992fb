"""F_ik_mlp: the paper's 3-layer MLP from nodes to joints.

The optimisation-based IK is exact but not differentiable; the policy's forward
diffusion process needs a differentiable node -> joint map, so an MLP is fitted to the
inverse of FK and frozen. It is trained on FK of configurations drawn from the
joint-limit box (optionally mixed with a dataset's own joints, so that it is most
accurate where the robot actually goes), and saved with safetensors next to the
settings needed to rebuild it, so that a policy checkpoint can carry it.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import nn
from tqdm import tqdm

from lerobot_kadp.kinematics.robot import RobotKinematics, load_robot

_METADATA_KEY = "kadp_ik_mlp"


@dataclass(frozen=True)
class IKMLPSettings:
    """What identifies an IK-MLP: its robot, node set and layer width."""

    robot: str
    nodes: str
    hidden_dim: int = 512


class IKMLP(nn.Module):
    """Nodes ``(..., num_nodes, 3)`` -> joints ``(..., num_joints)`` in radians.

    Inputs are centred and scaled by fixed workspace statistics (buffers, so that the
    module is self-contained). The network predicts (cos q, sin q) per joint and the
    angle is their atan2: most Panda joints turn almost a full circle, and an angle
    regressed directly would have to jump across the unreachable gap of the circle,
    which made the fit several times worse.
    """

    def __init__(self, settings: IKMLPSettings, num_nodes: int, lower: torch.Tensor, upper: torch.Tensor):
        super().__init__()
        self.settings = settings
        self.num_nodes = num_nodes
        num_joints = lower.numel()
        width = settings.hidden_dim
        self.layers = nn.Sequential(
            nn.Linear(3 * num_nodes, width),
            nn.Mish(),
            nn.Linear(width, width),
            nn.Mish(),
            nn.Linear(width, 2 * num_joints),
        )
        self.register_buffer("joint_center", (upper + lower) / 2)
        self.register_buffer("joint_half_range", (upper - lower) / 2)
        self.register_buffer("node_center", torch.zeros(num_nodes, 3))
        self.register_buffer("node_scale", torch.ones(()))

    def forward_cos_sin(self, nodes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The raw prediction: (cos q, sin q), each ``(..., num_joints)``."""
        if nodes.shape[-2:] != (self.num_nodes, 3):
            raise ValueError(f"IK-MLP expects nodes of shape (..., {self.num_nodes}, 3), got {tuple(nodes.shape)}")
        x = ((nodes - self.node_center) / self.node_scale).flatten(-2)
        cos_sin = self.layers(x)
        return cos_sin[..., : self.joint_center.numel()], cos_sin[..., self.joint_center.numel() :]

    def forward(self, nodes: torch.Tensor) -> torch.Tensor:
        cos, sin = self.forward_cos_sin(nodes)
        return torch.atan2(sin, cos)

    def forward_normalized(self, nodes: torch.Tensor) -> torch.Tensor:
        """Joints in units of their limits, [-1, 1] inside them (the policy's joint coordinates)."""
        return (self.forward(nodes) - self.joint_center) / self.joint_half_range

    @classmethod
    def for_robot(cls, robot: RobotKinematics, hidden_dim: int = 512) -> IKMLP:
        lower = torch.as_tensor(robot.lower, dtype=torch.float32)
        upper = torch.as_tensor(robot.upper, dtype=torch.float32)
        return cls(IKMLPSettings(robot.name, robot.node_set, hidden_dim), robot.num_nodes, lower, upper)

    def save(self, path: str | Path) -> None:
        """Weights and buffers as safetensors; settings in the file's metadata."""
        tensors = {name: t.detach().cpu().contiguous() for name, t in self.state_dict().items()}
        save_file(tensors, str(path), metadata={_METADATA_KEY: json.dumps(asdict(self.settings))})

    @classmethod
    def load(cls, path: str | Path, device: str | torch.device = "cpu") -> IKMLP:
        """Rebuild from a file written by :meth:`save`; ValueError if it is not one."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"No IK-MLP file at {path}")
        try:
            from safetensors import safe_open

            with safe_open(str(path), framework="pt") as handle:
                metadata = handle.metadata() or {}
            tensors = load_file(str(path))
        except Exception as error:  # safetensors raises several types for corrupt files
            raise ValueError(f"{path} is not a readable safetensors IK-MLP file: {error}") from error
        if _METADATA_KEY not in metadata:
            raise ValueError(f"{path} has no '{_METADATA_KEY}' metadata: not an IK-MLP file")
        settings = IKMLPSettings(**json.loads(metadata[_METADATA_KEY]))
        robot = load_robot(settings.robot, settings.nodes)
        module = cls.for_robot(robot, settings.hidden_dim)
        module.load_state_dict(tensors)
        return module.to(device).eval()


@dataclass(frozen=True)
class IKMLPAccuracy:
    """Held-out accuracy: joint error (rad) and node error of FK(prediction) (mm)."""

    joint_mae_rad: float
    joint_p95_rad: float
    node_error_mm: float
    node_error_p95_mm: float
    samples: int


def _sample_box(robot: RobotKinematics, count: int, generator: torch.Generator) -> torch.Tensor:
    lower = torch.as_tensor(robot.lower, dtype=torch.float32)
    upper = torch.as_tensor(robot.upper, dtype=torch.float32)
    return lower + (upper - lower) * torch.rand(count, robot.num_joints, generator=generator)


def _sample_batch(
    robot: RobotKinematics,
    count: int,
    generator: torch.Generator,
    dataset_joints: torch.Tensor | None,
    dataset_fraction: float,
) -> torch.Tensor:
    q = _sample_box(robot, count, generator)
    if dataset_joints is not None and dataset_fraction > 0:
        take = int(round(count * dataset_fraction))
        picks = torch.randint(len(dataset_joints), (take,), generator=generator)
        jitter = 0.05 * torch.randn(take, robot.num_joints, generator=generator)
        lower = torch.as_tensor(robot.lower, dtype=torch.float32)
        upper = torch.as_tensor(robot.upper, dtype=torch.float32)
        q[:take] = torch.clamp(dataset_joints[picks] + jitter, lower, upper)
    return q


def evaluate_ik_mlp(
    module: IKMLP, robot: RobotKinematics, samples: int = 4096, seed: int = 1234
) -> IKMLPAccuracy:
    """Accuracy on fresh configurations from the limit box (not seen in training)."""
    generator = torch.Generator().manual_seed(seed)
    q = _sample_box(robot, samples, generator)
    with torch.no_grad():
        nodes = robot.fk(q)
        predicted = module(nodes)
        joint_error = (predicted - q).abs()
        node_error = (robot.fk(predicted) - nodes).norm(dim=-1).mean(dim=-1) * 1000
    return IKMLPAccuracy(
        joint_mae_rad=float(joint_error.mean()),
        joint_p95_rad=float(torch.quantile(joint_error.flatten(), 0.95)),
        node_error_mm=float(node_error.mean()),
        node_error_p95_mm=float(torch.quantile(node_error, 0.95)),
        samples=samples,
    )


def train_ik_mlp(
    robot: RobotKinematics,
    steps: int = 6000,
    batch_size: int = 1024,
    hidden_dim: int = 512,
    learning_rate: float = 1e-3,
    seed: int = 0,
    dataset_joints: np.ndarray | None = None,
    dataset_fraction: float = 0.5,
    progress: bool = True,
) -> tuple[IKMLP, IKMLPAccuracy, float]:
    """Fit an IK-MLP on FK samples; returns (module, held-out accuracy, seconds).

    Args:
        dataset_joints: optional (M, num_joints) joints from demonstrations; that
            fraction of every batch is drawn around them instead of from the box.
    """
    start = time.perf_counter()
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    module = IKMLP.for_robot(robot, hidden_dim)
    joints_tensor = None
    if dataset_joints is not None:
        dataset_joints = np.asarray(dataset_joints, dtype=np.float32)
        if dataset_joints.ndim != 2 or dataset_joints.shape[1] != robot.num_joints:
            raise ValueError(
                f"dataset_joints must have shape (M, {robot.num_joints}), got {dataset_joints.shape}"
            )
        if len(dataset_joints) == 0 or not np.all(np.isfinite(dataset_joints)):
            raise ValueError("dataset_joints must be a non-empty array of finite joint angles")
        joints_tensor = torch.from_numpy(dataset_joints)

    with torch.no_grad():
        reference_nodes = robot.fk(_sample_box(robot, 8192, generator))
        module.node_center.copy_(reference_nodes.mean(dim=0))
        module.node_scale.copy_((reference_nodes - module.node_center).std())

    optimizer = torch.optim.AdamW(module.parameters(), lr=learning_rate, weight_decay=1e-6)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda step: 0.5 * (1 + math.cos(math.pi * min(step, steps) / steps))
    )
    bar = tqdm(range(steps), desc="IK-MLP", disable=not progress, unit="step")
    for _ in bar:
        q = _sample_batch(robot, batch_size, generator, joints_tensor, dataset_fraction)
        with torch.no_grad():
            nodes = robot.fk(q)
        cos, sin = module.forward_cos_sin(nodes)
        loss = torch.nn.functional.mse_loss(cos, torch.cos(q)) + torch.nn.functional.mse_loss(sin, torch.sin(q))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        schedule.step()
        bar.set_postfix(loss=f"{loss.item():.2e}", refresh=False)
    module.eval()
    accuracy = evaluate_ik_mlp(module, robot)
    return module, accuracy, time.perf_counter() - start
