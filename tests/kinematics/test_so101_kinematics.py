"""The SO-101's kinematics: FK against MuJoCo's own model file, IK round trips, its node set."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

import lerobot_kadp.kinematics as kinematics_package
from lerobot_kadp.kinematics import NodeSpec, RobotKinematics, load_robot
from lerobot_kadp.kinematics.node_generation import generate_node_set, node_set_determines_configuration
from lerobot_kadp.kinematics.registry import get_description, register_description
from lerobot_kadp.kinematics.so101 import SO101, SO101_GRIPPER_JOINT, SO101_JAW_OPEN

MODEL_FILE = Path(kinematics_package.__file__).parent / "assets" / "so101" / "so101_new_calib.xml"


@pytest.fixture(scope="module")
def so101() -> RobotKinematics:
    return load_robot("so101")


@pytest.fixture(scope="module")
def shipped_model() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The MJCF exactly as shipped, read from its file by MuJoCo (meshes, actuators and all)."""
    model = mujoco.MjModel.from_xml_path(str(MODEL_FILE))
    return model, mujoco.MjData(model)


def _mujoco_points(model, data, q: np.ndarray, nodes: tuple[NodeSpec, ...]) -> np.ndarray:
    """Node positions by MuJoCo on the shipped model: each body's pose applied to the node's offset."""
    out = np.empty((len(q), len(nodes), 3))
    for i, configuration in enumerate(q):
        for name, value in zip(SO101.joint_names, configuration):
            data.joint(name).qpos[0] = value
        data.joint(SO101_GRIPPER_JOINT).qpos[0] = SO101_JAW_OPEN
        mujoco.mj_kinematics(model, data)
        for k, node in enumerate(nodes):
            body = data.body(node.body)
            out[i, k] = body.xpos + body.xmat.reshape(3, 3) @ np.asarray(node.offset)
    return out


def test_load_robot_so101_defaults_to_a_determining_node_set(so101):
    assert so101.node_set == "node6" and so101.num_nodes == 6 and so101.num_joints == 5
    assert so101.joint_names == ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
    assert "node6" in get_description("so101").determining_node_sets
    assert np.all((so101.home >= so101.lower) & (so101.home <= so101.upper))


def test_fk_agrees_with_mujoco_on_the_shipped_model(so101, shipped_model):
    model, data = shipped_model
    q = so101.random_configurations(100, seed=3)
    expected = _mujoco_points(model, data, q, so101.kinematic_model.nodes)
    batch = torch.as_tensor(q, dtype=torch.float64)
    by_pytorch_kinematics = so101.fk(batch.requires_grad_(True)).detach().numpy()
    by_mujoco_path = so101.fk(batch.detach()).numpy()
    assert np.abs(by_pytorch_kinematics - expected).max() < 1e-5
    assert np.abs(by_mujoco_path - expected).max() < 1e-5


def test_fk_agrees_with_mujoco_body_positions(shipped_model):
    """Every moving body's origin, as a node set of its own, against MuJoCo's ``xpos``."""
    model, data = shipped_model
    bodies = ("shoulder", "upper_arm", "lower_arm", "wrist", "gripper", "moving_jaw_so101_v1")
    origins = tuple(NodeSpec(f"origin_{name}", name, (0.0, 0.0, 0.0)) for name in bodies)
    description = dataclasses.replace(
        SO101, name="so101_body_origins", node_sets={"origins": origins}, determining_node_sets=(), default_node_set="",
    )
    register_description(description)
    robot = RobotKinematics(description, "origins")
    q = robot.random_configurations(50, seed=4)
    fk = robot.fk(torch.as_tensor(q).requires_grad_(True)).detach().numpy()
    xpos = np.empty_like(fk)
    for i, configuration in enumerate(q):
        for name, value in zip(SO101.joint_names, configuration):
            data.joint(name).qpos[0] = value
        data.joint(SO101_GRIPPER_JOINT).qpos[0] = SO101_JAW_OPEN
        mujoco.mj_kinematics(model, data)
        xpos[i] = [data.body(name).xpos for name in bodies]
    assert np.abs(fk - xpos).max() < 1e-5


def test_ik_round_trips_within_a_tenth_of_a_millimetre_inside_the_limits(so101):
    q = so101.random_configurations(40, margin=0.02, seed=5)
    targets = so101.fk(torch.as_tensor(q)).numpy()
    cold = so101.ik(targets)
    warm = so101.ik(targets, q_init=np.clip(q + 0.1, so101.lower, so101.upper))
    for result in (cold, warm):
        assert np.all(np.isfinite(result.q))
        assert np.all((result.q >= so101.lower) & (result.q <= so101.upper))
        reached = so101.fk(torch.as_tensor(result.q)).numpy()
        assert np.linalg.norm(reached - targets, axis=-1).max() < 1e-4
        assert result.residual.max() < 1e-4
    # The node set determines the configuration: the joints come back, not just the nodes.
    assert np.abs(cold.q - q).max() < 1e-3


def test_ik_of_unreachable_targets_stays_inside_the_limits(so101):
    q = so101.random_configurations(10, seed=6)
    targets = so101.fk(torch.as_tensor(q)).numpy() + np.random.default_rng(6).normal(0.0, 0.05, size=(10, 6, 3))
    result = so101.ik(targets)
    assert np.all(np.isfinite(result.q)) and np.all(np.isfinite(result.residual))
    assert np.all((result.q >= so101.lower) & (result.q <= so101.upper))


def test_node6_determines_the_configuration_and_is_what_the_generator_places():
    description = get_description("so101")
    report = node_set_determines_configuration(description, description.node_sets["node6"])
    assert report.determines and report.min_singular_value > 0.01 and report.twin is None
    generated = generate_node_set(description)
    assert [node.body for node in generated] == [node.body for node in description.node_sets["node6"]]
    for made, placed in zip(generated, description.node_sets["node6"]):
        assert np.allclose(made.offset, placed.offset, atol=1e-5)


def test_a_node_set_without_the_pads_does_not_determine_the_wrist_roll():
    description = get_description("so101")
    arm_only = description.node_sets["node6"][:4]
    report = node_set_determines_configuration(description, arm_only)
    assert not report.determines and report.unobserved_joint == "wrist_roll"
