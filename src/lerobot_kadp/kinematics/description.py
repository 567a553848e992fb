"""What the kinematics core needs to know about an arm, as plain data.

Adding an arm means writing one :class:`RobotDescription` (where its MJCF lives, which
joints are the arm's, which joints are frozen, and its node sets) and registering it in
:mod:`lerobot_kadp.kinematics.registry`; no other code changes. Without writing code, the
same fields in a JSON file (:mod:`lerobot_kadp.kinematics.description_io`) describe an arm
whose model travels inside the file and the checkpoints made with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot_kadp.kinematics.convention import JointConvention


END_EFFECTOR_NODE_SET = "end_effector"
"""Reserved node-set name: the three points of a description's :class:`EndEffectorFrame`."""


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
class EndEffectorFrame:
    """The gripper's frame, for the end-effector baselines (DP3-EE, DP3-ERJ).

    The pose is carried as three points rigidly attached to ``body``: the tool centre
    point and the tips of the frame's x and y axes, ``axis_length`` away. Three
    non-collinear points fix a rigid pose, so the node machinery (FK, and the stacked
    mink IK) solves pose targets too, with an orientation error weighed as the
    displacement it causes ``axis_length`` away from the tool centre.

    Args:
        body: MJCF body the frame is attached to.
        origin: tool centre point in that body's frame, metres.
        x_axis / y_axis: orthonormal frame axes in that body's frame.
        axis_length: distance of the two axis points from the origin, metres.
    """

    body: str
    origin: tuple[float, float, float]
    x_axis: tuple[float, float, float]
    y_axis: tuple[float, float, float]
    axis_length: float = 0.1

    def points(self) -> tuple[NodeSpec, NodeSpec, NodeSpec]:
        """(origin, x tip, y tip) as nodes on ``body``."""
        def tip(axis: tuple[float, float, float]) -> tuple[float, float, float]:
            return tuple(o + self.axis_length * a for o, a in zip(self.origin, axis))  # type: ignore[return-value]

        return (
            NodeSpec("ee_origin", self.body, self.origin),
            NodeSpec("ee_x", self.body, tip(self.x_axis)),
            NodeSpec("ee_y", self.body, tip(self.y_axis)),
        )


@dataclass(frozen=True)
class RobotDescription:
    """An arm, described by data only.

    Args:
        name: registry name, e.g. ``"panda"``.
        asset_package: installed Python package that ships the model files; empty for a
            description whose ``mjcf`` is self-contained (no includes, no meshes), as one
            read from a JSON file or a checkpoint is.
        asset_dir: folder inside that package against which ``mjcf`` resolves includes.
        mjcf: a small MJCF document, or the name of an MJCF file inside ``asset_dir``; its
            ``<include file=...>`` elements are inlined from ``asset_dir`` so that the model
            is read from the installed package, never copied.
        mesh_dirs: folders (relative to ``asset_dir``) whose files are given to MuJoCo as
            assets (meshes referenced by the model).
        base_body: the body whose frame is the robot's base frame (the world origin).
        joint_names: the actuated arm joints, in order; every node set depends on them.
        frozen_joints: joints removed from the kinematic model and fixed at a value (e.g.
            gripper fingers, whose state the policy carries as a separate binary channel).
        home: a valid default configuration of ``joint_names``.
        velocity_limits: maximum joint speeds in rad/s, for rate-limiting commands.
        node_sets: named tuples of nodes.
        determining_node_sets: the names of the node sets whose nodes determine the
            configuration uniquely. Only those can carry the kinematic constraints (noise in
            joint space, IK back at every denoising step): from the others the IK has no
            unique answer, and the paper runs them without constraints.
        end_effector: the gripper's frame, for the end-effector baselines; None if the
            arm does not offer them.
        default_node_set: the node set used when none is named; empty means the first
            determining node set (else the first node set).
        gripper_pads: the points where the gripper touches what it holds (with the frozen
            gripper's opening); generated node sets end with them.
        gripper_max_opening: the state's gripper opening when fully open, in the units the
            kinematics core reads it in (metres between the Panda's fingers).
        workspace_low / workspace_high: the default box of the one affine map shared by
            point cloud and nodes: about what the arm reaches.
        convention: units and names of the robot's own joint interface and datasets
            (see :class:`~lerobot_kadp.kinematics.convention.JointConvention`); None means
            they are the kinematics core's own (radians, opening, command).
        joint_limits: tighter ``(lower, upper)`` limits than the model's for the named
            joints. A controller that clips its targets inside the model's range (FrankaKitchen
            holds the Panda's joint 6 at >= 0) would otherwise move the arm somewhere the IK
            did not solve for; with the controller's limits the IK, the IK-MLP and the command
            clamp all keep inside what the robot executes.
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
    end_effector: EndEffectorFrame | None = None
    determining_node_sets: tuple[str, ...] = ()
    default_node_set: str = ""
    gripper_pads: tuple[NodeSpec, ...] = ()
    gripper_max_opening: float = 0.08
    workspace_low: tuple[float, float, float] = (-0.4, -0.8, -0.1)
    workspace_high: tuple[float, float, float] = (1.1, 0.8, 1.3)
    convention: JointConvention | None = None
    joint_limits: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def node_set_default(self) -> str:
        """The node set used when none is named (see ``default_node_set``)."""
        if self.default_node_set:
            return self.default_node_set
        if self.determining_node_sets:
            return self.determining_node_sets[0]
        return next(iter(self.node_sets), "")

    def __post_init__(self) -> None:
        unknown = sorted(set(self.determining_node_sets) - set(self.node_sets))
        if unknown:
            raise ValueError(f"Robot {self.name!r}: determining_node_sets names unknown node sets {unknown}")
        n = len(self.joint_names)
        if len(self.home) != n or len(self.velocity_limits) != n:
            raise ValueError(
                f"Robot {self.name!r}: home and velocity_limits need {n} entries, one per joint"
            )
        for set_name, nodes in self.node_sets.items():
            names = [node.name for node in nodes]
            if len(set(names)) != len(names):
                raise ValueError(f"Robot {self.name!r}: node set {set_name!r} repeats a node name")
        if END_EFFECTOR_NODE_SET in self.node_sets:
            raise ValueError(f"Robot {self.name!r}: the node set name {END_EFFECTOR_NODE_SET!r} is reserved")
        if self.default_node_set and self.default_node_set not in self.node_sets:
            raise ValueError(
                f"Robot {self.name!r}: default_node_set {self.default_node_set!r} is not one of {sorted(self.node_sets)}"
            )
        if not self.gripper_max_opening > 0:
            raise ValueError(f"Robot {self.name!r}: gripper_max_opening must be > 0, got {self.gripper_max_opening}")
        if len(self.workspace_low) != 3 or len(self.workspace_high) != 3 or not all(
            high > low for low, high in zip(self.workspace_low, self.workspace_high)
        ):
            raise ValueError(
                f"Robot {self.name!r}: workspace_low/high need 3 values each with low < high, "
                f"got {self.workspace_low} and {self.workspace_high}"
            )
        for joint, limits in self.joint_limits.items():
            if joint not in self.joint_names:
                raise ValueError(
                    f"Robot {self.name!r}: joint_limits names {joint!r}, not one of its joints {list(self.joint_names)}"
                )
            if len(limits) != 2 or not float(limits[0]) < float(limits[1]):
                raise ValueError(f"Robot {self.name!r}: joint_limits[{joint!r}] needs (lower, upper) with lower < upper, got {limits}")
        if self.convention is not None and self.convention.num_joints != n:
            raise ValueError(
                f"Robot {self.name!r}: its convention describes {self.convention.num_joints} joints, "
                f"the description {n} ({list(self.joint_names)})"
            )
