"""The robot description, node sets and registry."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lerobot_kadp.kinematics import known_node_sets, known_robots, load_robot
from lerobot_kadp.kinematics.model import load_robot_spec
from lerobot_kadp.kinematics.registry import get_description
from lerobot_kadp.kinematics.seeding import deepest_joint_of_sites


def test_panda_is_known_with_the_papers_node_sets():
    assert "panda" in known_robots()
    assert set(known_node_sets("panda")) == {"node8", "node5", "node3"}


@pytest.mark.parametrize(("nodes", "count"), [("node8", 8), ("node5", 5), ("node3", 3)])
def test_node_set_sizes_and_joints(nodes, count):
    robot = load_robot("panda", nodes)
    assert robot.num_nodes == count
    assert robot.num_joints == 7
    assert robot.joint_names[0].endswith("joint1") and robot.joint_names[-1].endswith("joint7")
    assert np.all(robot.lower < robot.upper)
    assert np.all((robot.home >= robot.lower) & (robot.home <= robot.upper))


def test_unknown_robot_lists_known_ones():
    # Other tests may register arms of their own; the shipped ones are always listed.
    with pytest.raises(ValueError, match=r"known robots: \[.*'panda', 'panda_kitchen', 'so101'.*\]"):
        load_robot("ur5")


def test_unknown_node_set_lists_known_ones():
    with pytest.raises(ValueError, match="known node sets: .*node3.*node5.*node8"):
        load_robot("panda", nodes="node42")


def test_model_comes_from_the_installed_gymnasium_robotics_package():
    spec = load_robot_spec(get_description("panda"))
    model = spec.compile()
    # The full model keeps the two finger joints and all nine actuators of the package.
    assert model.njnt == 9 and model.nu == 9
    assert model.nmesh > 0


def test_every_joint_has_a_node_off_its_axis(panda):
    """The structural reason node8 determines q: each joint turns a node not on its axis."""
    model = panda.kinematic_model.model
    data = mujoco.MjData(model)
    owners = deepest_joint_of_sites(model, panda.kinematic_model.node_site_ids)
    for q in panda.random_configurations(20, seed=3):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for joint in range(model.njnt):
            nodes = panda.kinematic_model.node_site_ids[owners == joint]
            assert len(nodes) > 0, f"joint {joint} moves no node last"
            offsets = data.site_xpos[nodes] - data.xanchor[joint]
            radial = offsets - np.outer(offsets @ data.xaxis[joint], data.xaxis[joint])
            assert np.linalg.norm(radial, axis=1).max() > 0.04
