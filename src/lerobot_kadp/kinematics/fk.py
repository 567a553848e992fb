"""Forward kinematics from joints to nodes: batched and differentiable (pytorch-kinematics),
or by MuJoCo for small batches that need no gradient."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytorch_kinematics as pk
import torch

from lerobot_kadp.kinematics.model import NODE_SITE_PREFIX, KinematicModel, geometry_free_mjcf


class NodeForwardKinematics:
    """Maps joint angles ``(..., num_joints)`` to node positions ``(..., num_nodes, 3)``.

    Positions are in the robot's base frame. Works on any device and floating dtype; the
    kinematic chain is moved there once and cached, so repeated calls cost only the FK.
    """

    def __init__(self, kinematic_model: KinematicModel) -> None:
        self._chain = pk.build_chain_from_mjcf(geometry_free_mjcf(kinematic_model))
        chain_joints = tuple(self._chain.get_joint_parameter_names())
        if chain_joints != kinematic_model.joint_names:
            raise ValueError(
                f"pytorch-kinematics ordered the joints {chain_joints}, expected {kinematic_model.joint_names}"
            )
        self._site_names = [NODE_SITE_PREFIX + node.name for node in kinematic_model.nodes]
        self._frame_indices = self._chain.get_frame_indices(*self._site_names)
        self._chains: dict[tuple[torch.device, torch.dtype], pk.Chain] = {}
        self.num_joints = len(chain_joints)

    def _chain_for(self, device: torch.device, dtype: torch.dtype) -> pk.Chain:
        key = (device, dtype)
        if key not in self._chains:
            # Chain.to() converts in place, so every (device, dtype) gets its own copy.
            self._chains[key] = copy.deepcopy(self._chain).to(device=device, dtype=dtype)
        return self._chains[key]

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        if not torch.is_tensor(q):
            raise TypeError(f"fk expects a torch.Tensor of shape (..., {self.num_joints}), got {type(q)}")
        if q.ndim == 0 or q.shape[-1] != self.num_joints:
            raise ValueError(f"fk expects joints of shape (..., {self.num_joints}), got {tuple(q.shape)}")
        if not q.is_floating_point():
            q = q.to(torch.get_default_dtype())
        leading = q.shape[:-1]
        chain = self._chain_for(q.device, q.dtype)
        flat = q.reshape(-1, self.num_joints)
        frames = chain.forward_kinematics(flat, frame_indices=self._frame_indices)
        nodes = torch.stack([frames[name].get_matrix()[:, :3, 3] for name in self._site_names], dim=-2)
        return nodes.reshape(*leading, len(self._site_names), 3)


class MuJoCoNodeKinematics:
    """The same map, joints -> nodes, by MuJoCo on the CPU in float64, without autograd.

    Much of KADP's FK needs no gradient and covers few configurations: a chunk per
    denoising step, a training batch's features and noisy actions. MuJoCo's forward
    kinematics of the very model the IK solves on costs a few microseconds per
    configuration there, where a pytorch-kinematics call pays about 0.4 ms of overhead
    whatever its size. Not thread-safe: it owns one ``MjData``.
    """

    def __init__(self, kinematic_model: KinematicModel) -> None:
        self._model = kinematic_model.model
        self._data = mujoco.MjData(self._model)
        self._site_ids = kinematic_model.node_site_ids
        self.num_joints = self._model.nq

    def __call__(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 0 or q.shape[-1] != self.num_joints:
            raise ValueError(f"fk expects joints of shape (..., {self.num_joints}), got {q.shape}")
        flat = q.reshape(-1, self.num_joints)
        nodes = np.empty((len(flat), len(self._site_ids), 3))
        for index, configuration in enumerate(flat):
            self._data.qpos[:] = configuration
            mujoco.mj_kinematics(self._model, self._data)
            nodes[index] = self._data.site_xpos[self._site_ids]
        return nodes.reshape(*q.shape[:-1], len(self._site_ids), 3)
