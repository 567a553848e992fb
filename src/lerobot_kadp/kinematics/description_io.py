"""Robot descriptions as JSON: read from a small file a user writes, embedded in checkpoints.

A user describes a new arm in a JSON file: its model file (MJCF, or URDF that MuJoCo
reads), the arm joints, the frozen joints, the gripper frame and pads, and optionally
node sets (generated when absent). :func:`read_description_file` turns it into a
:class:`RobotDescription` whose model is the kinematic tree alone, as MJCF text without
geoms or meshes: a few kilobytes that travel inside the JSON. LeRobot's Hub upload
carries only json, safetensors, yaml and md files, so :func:`description_to_dict` is what
a checkpoint stores, and :func:`description_from_dict` rebuilds the same kinematics on a
machine that has neither the model file nor its meshes.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ElementTree
from dataclasses import asdict
from pathlib import Path
from typing import Any

import mujoco

from lerobot_kadp.kinematics.convention import JointConvention
from lerobot_kadp.kinematics.description import EndEffectorFrame, NodeSpec, RobotDescription

GENERATED_NODE_SET = "generated"
"""Name of the node set made by :func:`~lerobot_kadp.kinematics.node_generation.generate_node_set`
for a description file that names none."""

FILE_KEYS = frozenset({
    "name", "model_file", "mjcf", "base_body", "joint_names", "frozen_joints", "home", "velocity_limits",
    "end_effector", "gripper_pads", "node_sets", "determining_node_sets", "default_node_set",
    "gripper_max_opening", "workspace_low", "workspace_high", "convention", "joint_limits",
    "asset_package", "asset_dir", "mesh_dirs",
})


class DescriptionError(ValueError):
    """A robot description that cannot be read; the message names the field and what was expected."""


# ---------------------------------------------------------------------- model files
def _strip_to_kinematics(spec: mujoco.MjSpec) -> None:
    """Delete everything the kinematics does not read (and that may need files or geoms)."""
    for collection in (
        spec.sensors, spec.actuators, spec.pairs, spec.excludes, spec.equalities, spec.tendons,
        spec.skins, spec.geoms, spec.meshes, spec.hfields, spec.materials, spec.textures,
    ):
        for element in list(collection):
            spec.delete(element)
    spec.compiler.boundmass = 1e-3
    spec.compiler.boundinertia = 1e-6


def _urdf_without_geometry(text: str) -> str:
    """URDF text without visual and collision elements, with MuJoCo told to keep fixed links.

    MuJoCo merges links attached by fixed joints into their parent by default; a gripper
    frame or a tool link a node is attached to would then disappear.
    """
    root = ElementTree.fromstring(text)
    if root.tag != "robot":
        raise DescriptionError(f"a URDF file's root element is <robot>, got <{root.tag}>")
    for link in root.iter("link"):
        for child in [c for c in link if c.tag in ("visual", "collision")]:
            link.remove(child)
    for old in root.findall("mujoco"):
        root.remove(old)
    extension = ElementTree.SubElement(root, "mujoco")
    ElementTree.SubElement(extension, "compiler", fusestatic="false", discardvisual="true", balanceinertia="true")
    return ElementTree.tostring(root, encoding="unicode")


def kinematic_mjcf_from_file(path: str | Path) -> str:
    """The kinematic tree of an MJCF (``.xml``) or URDF (``.urdf``) model, as self-contained MJCF.

    Includes and meshes of an MJCF are resolved next to the file, then dropped with every
    geom; a URDF is read without its visual and collision elements, so its meshes need not
    exist. The answer compiles with no file around it.
    """
    path = Path(path)
    if not path.is_file():
        raise DescriptionError(f"model_file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    try:
        if suffix == ".urdf":
            spec = mujoco.MjSpec.from_string(_urdf_without_geometry(path.read_text()))
        elif suffix in (".xml", ".mjcf"):
            spec = mujoco.MjSpec.from_file(str(path))
        else:
            raise DescriptionError(f"model_file must be an MJCF (.xml) or URDF (.urdf) file, got {path.name!r}")
        _strip_to_kinematics(spec)
        spec.compile()
    except DescriptionError:
        raise
    except Exception as error:  # MuJoCo raises ValueError with the parser's message
        raise DescriptionError(f"MuJoCo could not read model_file {str(path)!r}: {error}") from None
    return spec.to_xml()


# ---------------------------------------------------------------------- dict <-> description
def _node(data: Any, where: str) -> NodeSpec:
    try:
        offset = tuple(float(x) for x in data["offset"])
        if len(offset) != 3:
            raise ValueError
        return NodeSpec(str(data["name"]), str(data["body"]), offset)  # type: ignore[arg-type]
    except (KeyError, TypeError, ValueError):
        raise DescriptionError(
            f"{where}: a node is {{'name': str, 'body': str, 'offset': [x, y, z]}} (metres in the body's frame), got {data!r}"
        ) from None


def _floats(data: Any, where: str, count: int | None = None) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in data)
    except (TypeError, ValueError):
        raise DescriptionError(f"{where} must be a list of numbers, got {data!r}") from None
    if count is not None and len(values) != count:
        raise DescriptionError(f"{where} needs {count} values, got {len(values)}: {list(values)}")
    return values


def description_to_dict(description: RobotDescription) -> dict[str, Any]:
    """The description as JSON-ready data; :func:`description_from_dict` reads it back."""
    data = asdict(description)
    data["node_sets"] = {name: [asdict(node) for node in nodes] for name, nodes in description.node_sets.items()}
    data["gripper_pads"] = [asdict(node) for node in description.gripper_pads]
    return json.loads(json.dumps(data))  # tuples -> lists, a plain-JSON copy


def description_from_dict(data: dict[str, Any]) -> RobotDescription:
    """A description from :func:`description_to_dict`'s data (a checkpoint's, or a file's after reading).

    Raises DescriptionError naming the field that is missing or malformed.

    One function on purpose: it reads the JSON format field by field, in the order
    docs/kinematics.md lists the fields, each with its own error.
    """
    if not isinstance(data, dict):
        raise DescriptionError(f"a robot description is a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - FILE_KEYS)
    if unknown:
        raise DescriptionError(f"unknown robot description fields {unknown}; known fields: {sorted(FILE_KEYS)}")
    for key in ("name", "mjcf", "base_body", "joint_names"):
        if not data.get(key):
            raise DescriptionError(f"robot description needs {key!r}")
    joints = tuple(str(name) for name in data["joint_names"])
    count = len(joints)
    try:
        end_effector = None
        if data.get("end_effector"):
            frame = dict(data["end_effector"])
            end_effector = EndEffectorFrame(
                body=str(frame["body"]), origin=_floats(frame["origin"], "end_effector.origin", 3),  # type: ignore[arg-type]
                x_axis=_floats(frame["x_axis"], "end_effector.x_axis", 3),  # type: ignore[arg-type]
                y_axis=_floats(frame["y_axis"], "end_effector.y_axis", 3),  # type: ignore[arg-type]
                axis_length=float(frame.get("axis_length", 0.1)),
            )
        convention = None
        if data.get("convention"):
            fields = dict(data["convention"])
            convention = JointConvention(
                state_names=tuple(fields["state_names"]), action_names=tuple(fields["action_names"]),
                joint_scale=_floats(fields["joint_scale"], "convention.joint_scale", count),
                joint_offset=_floats(fields["joint_offset"], "convention.joint_offset", count),
                gripper_closed=float(fields.get("gripper_closed", 0.0)), gripper_open=float(fields.get("gripper_open", 100.0)),
                robot_type=str(fields.get("robot_type", "")),
            )
        node_sets = {
            str(name): tuple(_node(node, f"node_sets.{name}") for node in nodes)
            for name, nodes in dict(data.get("node_sets") or {}).items()
        }
        defaults = RobotDescription.__dataclass_fields__
        return RobotDescription(
            name=str(data["name"]),
            asset_package=str(data.get("asset_package", "")),
            asset_dir=str(data.get("asset_dir", "")),
            mjcf=str(data["mjcf"]),
            mesh_dirs=tuple(data.get("mesh_dirs", ())),
            base_body=str(data["base_body"]),
            joint_names=joints,
            home=_floats(data.get("home", [0.0] * count), "home", count),
            velocity_limits=_floats(data.get("velocity_limits", [1.0] * count), "velocity_limits", count),
            node_sets=node_sets,
            frozen_joints={str(k): float(v) for k, v in dict(data.get("frozen_joints") or {}).items()},
            end_effector=end_effector,
            determining_node_sets=tuple(data.get("determining_node_sets", ())),
            default_node_set=str(data.get("default_node_set", "")),
            gripper_pads=tuple(_node(node, "gripper_pads") for node in data.get("gripper_pads", ())),
            gripper_max_opening=float(data.get("gripper_max_opening", defaults["gripper_max_opening"].default)),
            workspace_low=_floats(data.get("workspace_low", defaults["workspace_low"].default), "workspace_low", 3),  # type: ignore[arg-type]
            workspace_high=_floats(data.get("workspace_high", defaults["workspace_high"].default), "workspace_high", 3),  # type: ignore[arg-type]
            convention=convention,
            joint_limits={
                str(joint): _floats(limits, f"joint_limits.{joint}", 2)  # type: ignore[misc]
                for joint, limits in dict(data.get("joint_limits") or {}).items()
            },
        )
    except DescriptionError:
        raise
    except (KeyError, TypeError, ValueError) as error:
        raise DescriptionError(f"robot description {data.get('name')!r}: {error}") from None


def read_description_file(path: str | Path) -> RobotDescription:
    """A description from a user's JSON file; its model becomes embedded MJCF.

    ``model_file`` is read relative to the JSON file. Without ``node_sets``, one is
    generated (``"generated"``). Each set listed in ``determining_node_sets`` is checked to
    determine the configuration; when the field is absent, it becomes every set that does.
    ``home`` defaults to the zero configuration clipped into the limits.
    """
    from lerobot_kadp.kinematics.model import build_kinematic_model
    from lerobot_kadp.kinematics.node_generation import (
        generate_node_set,
        node_set_determines_configuration,
        require_determining,
    )

    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise DescriptionError(f"robot description file {str(path)!r} does not exist") from None
    except json.JSONDecodeError as error:
        raise DescriptionError(f"robot description file {str(path)!r} is not valid JSON: {error}") from None
    if not isinstance(data, dict):
        raise DescriptionError(f"robot description file {str(path)!r} must hold a JSON object")
    data = dict(data)
    if "model_file" in data:
        if "mjcf" in data:
            raise DescriptionError("give either 'model_file' or 'mjcf', not both")
        data["mjcf"] = kinematic_mjcf_from_file(path.parent / str(data.pop("model_file")))
        for key in ("asset_package", "asset_dir", "mesh_dirs"):
            data.pop(key, None)
    listed = data.pop("determining_node_sets", None)
    default_node_set = data.pop("default_node_set", "")
    draft = description_from_dict({**data, "node_sets": {}})
    if "home" not in data:
        limits = build_kinematic_model(draft, ())
        data["home"] = [float(min(max(0.0, lo), hi)) for lo, hi in zip(limits.lower, limits.upper)]
        draft = description_from_dict({**data, "node_sets": {}})
    if not data.get("node_sets"):
        data["node_sets"] = {GENERATED_NODE_SET: [asdict(node) for node in generate_node_set(draft)]}
    description = description_from_dict(data)
    if listed is None:
        listed = [name for name, nodes in description.node_sets.items()
                  if node_set_determines_configuration(description, nodes).determines]
    else:
        for name in listed:
            if name not in description.node_sets:
                raise DescriptionError(f"determining_node_sets names {name!r}, not one of {sorted(description.node_sets)}")
            require_determining(description, name, description.node_sets[name])
    return description_from_dict({**data, "determining_node_sets": list(listed), "default_node_set": default_node_set})
