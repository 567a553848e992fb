"""Arms described by data: JSON files with a model file (MJCF or URDF), checkpoints that embed them."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

import lerobot_kadp.kinematics as kinematics_package
from lerobot_kadp.kinematics import load_robot
from lerobot_kadp.kinematics.description_io import (
    DescriptionError,
    description_from_dict,
    description_to_dict,
    read_description_file,
)
from lerobot_kadp.kinematics.node_generation import node_set_determines_configuration, require_determining
from lerobot_kadp.kinematics.registry import get_description, register_description

ASSETS = Path(kinematics_package.__file__).parent / "assets" / "so101"
ARM_JOINTS = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"]
PADS = [
    {"name": "fixed_pad", "body": "gripper", "offset": [-0.00675, -0.0002, -0.0972]},
    {"name": "moving_pad", "body": "moving_jaw_so101_v1", "offset": [-0.01233, -0.07625, 0.0189]},
]


def _write(folder: Path, name: str, **fields) -> Path:
    path = folder / f"{name}.json"
    path.write_text(json.dumps({"name": name, "joint_names": ARM_JOINTS, "frozen_joints": {"gripper": 1.7453291995659765}, **fields}))
    return path


@pytest.fixture()
def arm_folder(tmp_path) -> Path:
    """A folder holding a copy of the SO-101 model files, as a user's arm would be."""
    shutil.copytree(ASSETS, tmp_path / "model")
    return tmp_path


def test_an_mjcf_description_file_gives_the_built_in_kinematics(arm_folder):
    path = _write(arm_folder, "arm_from_mjcf", model_file="model/so101_new_calib.xml", base_body="base", gripper_pads=PADS)
    description = read_description_file(path)
    assert not description.asset_package and "file=" not in description.mjcf
    assert mujoco.MjModel.from_xml_string(description.mjcf).ngeom == 0  # self-contained, no meshes
    assert description.node_sets.keys() == {"generated"} and description.determining_node_sets == ("generated",)
    register_description(description)
    robot, built_in = load_robot("arm_from_mjcf"), load_robot("so101")
    assert robot.node_set == "generated" and robot.num_nodes == 6
    q = torch.as_tensor(built_in.random_configurations(50, seed=1))
    # The embedded MJCF is MuJoCo's own rewrite, to about a micrometre.
    assert (robot.fk(q) - built_in.fk(q)).abs().max() < 1e-5
    assert np.allclose(robot.lower, built_in.lower, atol=1e-5)


def test_a_urdf_description_file_agrees_with_the_mjcf(arm_folder):
    path = _write(arm_folder, "arm_from_urdf", model_file="model/so101_new_calib.urdf", base_body="base_link")
    description = read_description_file(path)
    register_description(description)
    robot = load_robot("arm_from_urdf")
    assert robot.joint_names == tuple(ARM_JOINTS) and description.determining_node_sets == ("generated",)
    # The arm nodes sit on the same points of the same links in both files.
    assert np.allclose(
        [node.offset for node in description.node_sets["generated"][:4]],
        [node.offset for node in get_description("so101").node_sets["node6"][:4]], atol=1e-5,
    )
    q = torch.as_tensor(robot.random_configurations(50, seed=2))
    assert (robot.fk(q)[..., :4, :] - load_robot("so101").fk(q)[..., :4, :]).abs().max() < 1e-5


def test_dict_round_trip_is_plain_json_and_rebuilds_the_same_description():
    for name in ("panda", "panda_kitchen", "so101"):
        description = get_description(name)
        data = description_to_dict(description)
        assert description_from_dict(json.loads(json.dumps(data))) == description


def test_bad_description_files_name_what_is_wrong(arm_folder):
    with pytest.raises(DescriptionError, match="needs 'base_body'"):
        read_description_file(_write(arm_folder, "no_base", model_file="model/so101_new_calib.xml"))
    with pytest.raises(DescriptionError, match="unknown robot description fields \\['colour'\\]"):
        read_description_file(_write(arm_folder, "typo", model_file="model/so101_new_calib.xml", base_body="base", colour=1))
    with pytest.raises(DescriptionError, match="does not exist"):
        read_description_file(_write(arm_folder, "missing", model_file="model/nothing.xml", base_body="base"))
    with pytest.raises(ValueError, match="expected exactly"):
        read_description_file(_write(arm_folder, "joints", model_file="model/so101_new_calib.xml", base_body="base",
                                     joint_names=ARM_JOINTS[:4]))


def test_a_listed_node_set_that_does_not_determine_the_configuration_is_refused(arm_folder):
    arm_nodes = [{"name": n, "body": b, "offset": [0.05, 0.0, 0.0]} for n, b in
                 [("a", "shoulder"), ("b", "upper_arm"), ("c", "lower_arm"), ("d", "wrist")]]
    path = _write(arm_folder, "underdetermined", model_file="model/so101_new_calib.xml", base_body="base",
                  node_sets={"four": arm_nodes}, determining_node_sets=["four"])
    with pytest.raises(ValueError, match="node set 'four'.*does not determine.*joint 'wrist_roll' moves no node"):
        read_description_file(path)
    # Unlisted, it is kept but not determining: KADP then runs it without kinematic constraints.
    path = _write(arm_folder, "underdetermined", model_file="model/so101_new_calib.xml", base_body="base",
                  node_sets={"four": arm_nodes})
    assert read_description_file(path).determining_node_sets == ()


def test_joint_limits_tighten_the_models_range_and_are_checked():
    from dataclasses import replace

    from lerobot_kadp.kinematics.model import build_kinematic_model

    panda = get_description("panda")
    joint = panda.joint_names[3]
    base = build_kinematic_model(panda, ())
    tight = build_kinematic_model(replace(panda, name="tight", joint_limits={joint: (-2.0, 5.0)}), ())
    # Intersected with the model's range: the lower bound tightens, the upper one stays the model's.
    assert tight.lower[3] == -2.0 and tight.upper[3] == base.upper[3]
    np.testing.assert_array_equal(np.delete(tight.lower, 3), np.delete(base.lower, 3))
    with pytest.raises(ValueError, match="joint_limits names 'elbow'"):
        replace(panda, name="bad", joint_limits={"elbow": (0.0, 1.0)})
    with pytest.raises(ValueError, match="lower < upper"):
        replace(panda, name="bad", joint_limits={joint: (1.0, 0.0)})
    with pytest.raises(ValueError, match="leave nothing of its range"):
        build_kinematic_model(replace(panda, name="bad", joint_limits={joint: (0.0, 1.0)}), ())
    with pytest.raises(DescriptionError, match="joint_limits.*needs 2 values"):
        description_from_dict({**description_to_dict(panda), "name": "bad", "joint_limits": {joint: [0.0]}})


def test_the_panda_ablation_node_set_fails_the_check_by_name():
    panda = get_description("panda")
    with pytest.raises(ValueError, match="node set 'node3'.*robot:panda0_joint"):
        require_determining(panda, "node3", panda.node_sets["node3"])
    assert node_set_determines_configuration(panda, panda.node_sets["node8"]).determines


def test_another_description_cannot_take_a_built_in_name():
    so101 = description_from_dict({**description_to_dict(get_description("so101")), "name": "panda"})
    with pytest.raises(ValueError, match="'panda' is already taken by a built-in robot"):
        register_description(so101)


def test_a_checkpoint_config_embeds_the_arm_and_loads_without_the_file(arm_folder, tmp_path):
    from lerobot_kadp.policy.configuration_kadp import KADPConfig

    path = _write(arm_folder, "embedded_arm", model_file="model/so101_new_calib.xml", base_body="base", gripper_pads=PADS)
    config = KADPConfig(device="cpu", robot_file=str(path))
    assert config.robot == "embedded_arm" and config.nodes == "generated" and config.robot_file is None
    saved = tmp_path / "checkpoint"
    saved.mkdir()
    config._save_pretrained(saved)
    shutil.rmtree(arm_folder / "model")
    path.unlink()
    text = (saved / "config.json").read_text()
    assert str(arm_folder) not in text and '"robot_file": null' in text  # the arm, not a path to it
    q = [0.1, -0.2, 0.3, 0.4, 0.5]
    probe = (
        "import json, torch\n"
        "from lerobot.configs.policies import PreTrainedConfig\n"
        "import lerobot_kadp.policy.configuration_kadp\n"
        "from lerobot_kadp.kinematics import load_robot\n"
        f"config = PreTrainedConfig.from_pretrained({str(saved)!r})\n"
        f"print(json.dumps(load_robot(config.robot, config.nodes).fk(torch.tensor({q}, dtype=torch.float64)).tolist()))\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    elsewhere = np.asarray(json.loads(done.stdout.strip().splitlines()[-1]))
    here = load_robot("so101").fk(torch.tensor(q, dtype=torch.float64)).numpy()
    assert np.abs(elsewhere - here).max() < 1e-5
