"""Build MuJoCo models of an arm from its description, read from the installed package.

Two products: :func:`load_robot_spec` gives the full robot (all joints, actuators,
meshes) for a simulator to attach into its scenes; :func:`build_kinematic_model` gives
the model the kinematics core works on, with the frozen joints welded at their values,
no actuators, the base at the origin, and one MuJoCo site per node.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
import importlib.util
from pathlib import Path

import mujoco
import numpy as np

from lerobot_kadp.kinematics.description import NodeSpec, RobotDescription

NODE_SITE_PREFIX = "kadp_node_"

_INCLUDE = re.compile(r'<include\s+file="([^"]+)"\s*/>')
_COMMENT = re.compile(r"<!--.*?-->", flags=re.S)
_INCLUDE_WRAPPER = re.compile(r"</?mujocoinclude>")


def _asset_root(description: RobotDescription) -> Path:
    """The model folder inside the installed package, found without importing it.

    (Importing gymnasium-robotics registers dozens of environments and prints warnings.)
    """
    spec = importlib.util.find_spec(description.asset_package)
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(
            f"Robot {description.name!r}: package {description.asset_package!r} that ships its model "
            "is not installed"
        )
    root = Path(next(iter(spec.submodule_search_locations))) / description.asset_dir
    if not root.is_dir():
        raise FileNotFoundError(
            f"Robot {description.name!r}: model folder {description.asset_dir!r} not found in the "
            f"installed package {description.asset_package!r}; is it installed?"
        )
    return root


def _inline_includes(text: str, root: Path) -> str:
    """Replace MJCF ``<include>`` elements by the files' contents.

    MuJoCo resolves includes against the main file's folder on disk, which a model
    compiled from a string does not have; inlining keeps the package's files untouched.
    """

    def substitute(match: re.Match[str]) -> str:
        included = _COMMENT.sub("", root.joinpath(match.group(1)).read_text())
        return _inline_includes(_INCLUDE_WRAPPER.sub("", included), root)

    return _INCLUDE.sub(substitute, text)


def _walk_files(folder: Path, prefix: str) -> dict[str, bytes]:
    files: dict[str, bytes] = {}
    for entry in folder.iterdir():
        name = f"{prefix}/{entry.name}"
        if entry.is_dir():
            files.update(_walk_files(entry, name))
        else:
            files[name] = entry.read_bytes()
    return files


def _main_document(description: RobotDescription, root: Path) -> str:
    """``mjcf`` itself, or the file it names inside ``asset_dir`` (a model shipped whole)."""
    if description.mjcf.lstrip().startswith("<"):
        return description.mjcf
    path = root / description.mjcf.strip()
    if not path.is_file():
        raise FileNotFoundError(f"Robot {description.name!r}: model file {description.mjcf!r} not found in {root}")
    return path.read_text()


_SOURCES_CACHE: dict[str, tuple[str, dict[str, bytes]]] = {}


def model_sources(description: RobotDescription) -> tuple[str, dict[str, bytes]]:
    """The robot's MJCF text (includes inlined) and its mesh assets, by file name.

    Read once per process and robot: the meshes are a few MB that every model build needs.
    A description without ``asset_package`` carries its whole (geometry-free) model in
    ``mjcf``, as one read from JSON does: nothing is read from disk.
    """
    if not description.asset_package:
        return description.mjcf, {}
    key = f"{description.name}|{description.asset_package}|{description.asset_dir}"
    if key not in _SOURCES_CACHE:
        root = _asset_root(description)
        xml = _inline_includes(_main_document(description, root), root)
        assets: dict[str, bytes] = {}
        for mesh_dir in description.mesh_dirs:
            assets.update(_walk_files(root.joinpath(mesh_dir), mesh_dir))
        _SOURCES_CACHE[key] = (xml, assets)
    return _SOURCES_CACHE[key]


def load_robot_spec(description: RobotDescription) -> mujoco.MjSpec:
    """A fresh, editable MjSpec of the whole robot as its package ships it."""
    xml, assets = model_sources(description)
    return mujoco.MjSpec.from_string(xml, assets=assets)


def _freeze_joint(spec: mujoco.MjSpec, joint_name: str, value: float) -> None:
    """Weld a joint at ``value`` by moving its body and deleting the joint."""
    joint = spec.joint(joint_name)
    if joint is None:
        raise ValueError(f"Frozen joint {joint_name!r} is not in the model")
    body = joint.parent
    axis = np.asarray(joint.axis, dtype=float)
    axis /= np.linalg.norm(axis)
    if joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        body.pos = np.asarray(body.pos) + _quat_rotate(np.asarray(body.quat), axis * value)
    elif joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, axis, value)
        combined = np.zeros(4)
        mujoco.mju_mulQuat(combined, np.asarray(body.quat, dtype=float), turn)
        body.quat = combined
    else:
        raise ValueError(f"Only slide and hinge joints can be frozen, {joint_name!r} is neither")
    spec.delete(joint)


def _tighten_joint_range(spec: mujoco.MjSpec, joint_name: str, limits: tuple[float, float]) -> None:
    """Intersect a joint's range with ``limits``; an empty intersection is an error."""
    joint = spec.joint(joint_name)
    if joint is None:
        raise ValueError(f"joint_limits names {joint_name!r}, which is not in the model")
    low, high = float(limits[0]), float(limits[1])
    if joint.range[0] < joint.range[1]:  # the model gives a range: keep inside it too
        low, high = max(low, float(joint.range[0])), min(high, float(joint.range[1]))
    if not low < high:
        raise ValueError(f"joint_limits {tuple(limits)} of {joint_name!r} leave nothing of its range {tuple(joint.range)}")
    joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    joint.range = [low, high]


def _quat_rotate(quat: np.ndarray, vector: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, vector, quat / np.linalg.norm(quat))
    return out


@dataclass(frozen=True)
class KinematicModel:
    """The compiled kinematic model of one node set.

    Attributes:
        spec: the edited spec (kept so that other libraries can re-read it as MJCF).
        model: compiled model whose only degrees of freedom are the arm joints.
        node_site_ids: MuJoCo site id of each node, in node-set order.
        lower, upper: joint limits, in ``joint_names`` order.
    """

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    nodes: tuple[NodeSpec, ...]
    node_site_ids: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    assets: dict[str, bytes]


def build_kinematic_model(description: RobotDescription, nodes: tuple[NodeSpec, ...]) -> KinematicModel:
    """Compile the arm with frozen joints welded, no actuators and one site per node."""
    spec = load_robot_spec(description)
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for joint_name, value in description.frozen_joints.items():
        _freeze_joint(spec, joint_name, value)
    for joint_name, limits in description.joint_limits.items():
        _tighten_joint_range(spec, joint_name, limits)
    base = spec.body(description.base_body)
    if base is None:
        raise ValueError(f"Robot {description.name!r}: base body {description.base_body!r} not in model")
    base.pos = [0.0, 0.0, 0.0]
    base.quat = [1.0, 0.0, 0.0, 0.0]
    for node in nodes:
        body = spec.body(node.body)
        if body is None:
            raise ValueError(f"Node {node.name!r} is attached to unknown body {node.body!r}")
        body.add_site(name=NODE_SITE_PREFIX + node.name, pos=list(node.offset), size=[0.01, 0.01, 0.01])
    model = spec.compile()

    joint_names = tuple(model.joint(i).name for i in range(model.njnt))
    if joint_names != description.joint_names or model.nq != len(joint_names) or model.nv != model.nq:
        raise ValueError(
            f"Robot {description.name!r}: after freezing {sorted(description.frozen_joints)} the model's "
            f"joints are {joint_names}, expected exactly {description.joint_names}"
        )
    site_ids = np.array([model.site(NODE_SITE_PREFIX + node.name).id for node in nodes], dtype=np.int64)
    lower = model.jnt_range[:, 0].copy()
    upper = model.jnt_range[:, 1].copy()
    _, assets = model_sources(description)
    return KinematicModel(spec, model, joint_names, nodes, site_ids, lower, upper, assets)


def geometry_free_mjcf(kinematic_model: KinematicModel) -> str:
    """The kinematic tree as self-contained MJCF: no geoms, no meshes, no assets needed.

    Tree-walking libraries (pytorch-kinematics) only need bodies, joints and sites, and
    re-reading the meshes would cost time and break on meshes that share a file name.
    """
    spec = kinematic_model.spec.copy()
    for geom in list(spec.geoms):
        spec.delete(geom)
    for mesh in list(spec.meshes):
        spec.delete(mesh)
    spec.compiler.boundmass = 1e-3
    spec.compiler.boundinertia = 1e-6
    spec.compile()
    return spec.to_xml()
