"""The Franka Emika Panda, from the MJCF and meshes that ship inside gymnasium-robotics.

Node placement
--------------
A node on a joint's own rotation axis moves with every joint before it but not with that
joint, so it says nothing about that joint's angle. Every arm node here therefore sits
on the body *after* joint i (the body that joint i turns) at a distance from joint i's
axis. Node i then depends on joints 1..i only, and, once joints 1..i-1 are known, its
position on a circle around joint i's axis gives joint i's angle uniquely (the circle
is a full turn, every Panda joint range is shorter than 2*pi). Inductively, nodes
1..6 determine joints 1..6, and the two finger nodes, which sit on either side of
joint 7's axis, determine joint 7: node8 determines the whole configuration over the
joint-limit box (singular configurations, e.g. joints 1 and 3 aligned at joint 2 = 0,
are still covered because node 1 already fixes joint 1).

- ``j1``: on link 1, 8 cm off the vertical axis of joint 1, at shoulder height.
- ``j2``: on link 2, 12 cm along the upper arm from the shoulder (off joint 2's axis).
- ``j3``: on link 3 at the origin of joint 4, 8.25 cm off the upper-arm axis of joint 3.
- ``j4``: on link 4, half-way along the forearm (off joint 4's axis).
- ``j5``: on link 5, 8 cm off the forearm axis of joint 5, near the wrist.
- ``j6``: on link 6 at the origin of joint 7, 8.8 cm off joint 6's axis.
- ``finger_left`` / ``finger_right``: the finger pads' centres with the gripper held
  fully open, 5 cm on either side of joint 7's axis. The fingers are frozen open in the
  kinematic model: the gripper's state is the policy's separate binary channel, and a
  fixed 10 cm baseline keeps joint 7 observable whatever the gripper does.

The end-effector frame of the DP3-EE / DP3-ERJ baselines sits on link 7 (which carries
the hand) at the tool centre point between the finger pads, 22 cm along joint 7's axis;
its axes are the hand's, turned -45 degrees about that axis from link 7's: y is the
fingers' closing direction, z points out of the gripper.

``node5`` keeps j1, j4, j6 and the fingers; ``node3`` keeps j6 and the fingers (the paper's
ablations). Those two do not determine the configuration uniquely, as the paper says.
"""

from __future__ import annotations

from dataclasses import replace

from lerobot_kadp.kinematics.description import EndEffectorFrame, NodeSpec, RobotDescription

_JOINT_PREFIX = "robot:panda0_"

_NODES: dict[str, NodeSpec] = {
    node.name: node
    for node in (
        NodeSpec("j1", "panda0_link1", (0.0, -0.08, 0.0)),
        NodeSpec("j2", "panda0_link2", (0.0, -0.12, 0.0)),
        NodeSpec("j3", "panda0_link3", (0.0825, 0.0, 0.0)),
        NodeSpec("j4", "panda0_link4", (-0.0825, 0.192, 0.0)),
        NodeSpec("j5", "panda0_link5", (0.0, 0.08, -0.05)),
        NodeSpec("j6", "panda0_link6", (0.088, 0.0, 0.0)),
        NodeSpec("finger_left", "panda0_leftfinger", (0.0, 0.01, 0.055)),
        NodeSpec("finger_right", "panda0_rightfinger", (0.0, -0.01, 0.055)),
    )
}


def _node_set(*names: str) -> tuple[NodeSpec, ...]:
    return tuple(_NODES[name] for name in names)


PANDA = RobotDescription(
    name="panda",
    asset_package="gymnasium_robotics",
    asset_dir="envs/assets/kitchen_franka",
    mjcf="""
<mujoco model="panda">
  <include file="franka_assets/assets.xml"/>
  <include file="franka_assets/actuator.xml"/>
  <worldbody>
    <include file="franka_assets/chain.xml"/>
  </worldbody>
</mujoco>
""",
    mesh_dirs=("franka_assets/meshes",),
    base_body="panda0_link0",
    joint_names=tuple(f"{_JOINT_PREFIX}joint{i}" for i in range(1, 8)),
    # The usual "ready" pose, gripper pointing down in front of the robot. This model's
    # joint 6 is offset by -pi/2 from Franka's own convention, hence 0.0 instead of pi/2.
    home=(0.0, -0.785, 0.0, -2.356, 0.0, 0.0, 0.785),
    # Franka's documented joint speed limits (rad/s).
    velocity_limits=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
    frozen_joints={
        f"{_JOINT_PREFIX}finger_joint1": 0.04,
        f"{_JOINT_PREFIX}finger_joint2": 0.04,
    },
    end_effector=EndEffectorFrame(
        body="panda0_link7",
        origin=(0.0, 0.0, 0.2204),
        x_axis=(0.70710678, -0.70710678, 0.0),
        y_axis=(0.70710678, 0.70710678, 0.0),
    ),
    node_sets={
        "node8": _node_set("j1", "j2", "j3", "j4", "j5", "j6", "finger_left", "finger_right"),
        "node5": _node_set("j1", "j4", "j6", "finger_left", "finger_right"),
        "node3": _node_set("j6", "finger_left", "finger_right"),
    },
    determining_node_sets=("node8",),
    default_node_set="node8",
    gripper_pads=_node_set("finger_left", "finger_right"),
)

PANDA_KITCHEN = replace(PANDA, name="panda_kitchen", joint_limits={f"{_JOINT_PREFIX}joint6": (0.0, 3.75)})
"""The Panda as FrankaKitchen drives it: the same arm, with joint 6 held at >= 0.

FrankaKitchen clips its actuator targets to its own position bounds, which keep this
model's joint 6 (offset by -pi/2 from Franka's convention) non-negative. Its demonstrations
ride on that bound while a hinged door swings open; a policy whose IK may go below it would
have its commands clipped to a pose it did not solve for.
"""
