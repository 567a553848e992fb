"""Batched, differentiable forward kinematics from joints to nodes (pytorch-kinematics)."""

from __future__ import annotations

import copy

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
