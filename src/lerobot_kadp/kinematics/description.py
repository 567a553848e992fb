"""What the kinematics core needs to know about an arm, as plain data.

Adding an arm means writing one :class:`RobotDescription` (where its MJCF lives, which
joints are the arm's, which joints are frozen, and its node sets) and registering it in
:mod:`lerobot_kadp.kinematics.registry`; no other code changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class NodeSpec:
    """A node: a point rigidly attached to one body of the arm.

    Args:
        name: unique name, also the name of the MuJoCo site created for it.
        body: name of the MJCF body the point is attached to.
        offset: position of the point in that body's frame, in metres.
    """

    name: str
    body: str
    offset: tuple[float, float, float]


@dataclass(frozen=True)
class RobotDescription:
    """An arm, described by data only.

    Args:
        name: registry name, e.g. ``"panda"``.
        asset_package: installed Python package that ships the model files.
        asset_dir: folder inside that package against which ``mjcf`` resolves includes.
        mjcf: a small MJCF document; its ``<include file=...>`` elements are inlined from
            ``asset_dir`` so that the model is read from the installed package, never copied.
        mesh_dirs: folders (relative to ``asset_dir``) whose files are given to MuJoCo as
            assets (meshes referenced by the model).
        base_body: the body whose frame is the robot's base frame (the world origin).
        joint_names: the actuated arm joints, in order; every node set depends on them.
        frozen_joints: joints removed from the kinematic model and fixed at a value (e.g.
            gripper fingers, whose state the policy carries as a separate binary channel).
        home: a valid default configuration of ``joint_names``.
        velocity_limits: maximum joint speeds in rad/s, for rate-limiting commands.
        node_sets: named tuples of nodes.
    """

    name: str
    asset_package: str
    asset_dir: str
    mjcf: str
    mesh_dirs: tuple[str, ...]
    base_body: str
    joint_names: tuple[str, ...]
    home: tuple[float, ...]
    velocity_limits: tuple[float, ...]
    node_sets: dict[str, tuple[NodeSpec, ...]]
    frozen_joints: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        if len(self.home) != n or len(self.velocity_limits) != n:
            raise ValueError(
                f"Robot {self.name!r}: home and velocity_limits need {n} entries, one per joint"
            )
        for set_name, nodes in self.node_sets.items():
            names = [node.name for node in nodes]
            if len(set(names)) != len(names):
                raise ValueError(f"Robot {self.name!r}: node set {set_name!r} repeats a node name")
