"""The kinematics core on its own: joints -> nodes -> joints on the Panda, the SO-101, or your arm.

    python examples/kinematics_on_any_arm.py                     # Panda and SO-101
    python examples/kinematics_on_any_arm.py --robot-file my_arm.json

Prints, per arm, the node names, the largest joint error of a cold-started IK (no initial
guess) on random configurations, and the mean node residual. No LeRobot is involved: the
kinematics core needs only MuJoCo, mink and pytorch-kinematics. The JSON format of a new arm
is in docs/kinematics.md.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from lerobot_kadp.kinematics import RobotKinematics, load_robot
from lerobot_kadp.kinematics.description_io import read_description_file


def round_trip(robot: RobotKinematics, samples: int = 5) -> None:
    q = robot.random_configurations(samples, margin=0.05, seed=0)
    nodes = robot.fk(torch.as_tensor(q)).numpy()  # (samples, nodes, 3), metres, base frame
    result = robot.ik(nodes)  # cold start: no q_init
    print(f"{robot.description.name}: nodes {robot.node_names}")
    print(f"  largest joint error {float(np.abs(result.q - q).max()):.2e} rad, "
          f"mean node residual {float(result.residual.mean() * 1e3):.3f} mm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot-file", help="a JSON description of another arm (see docs/kinematics.md)")
    args = parser.parse_args()
    if args.robot_file:
        round_trip(RobotKinematics(read_description_file(args.robot_file)))
        return
    for name in ("panda", "so101"):
        round_trip(load_robot(name))


if __name__ == "__main__":
    main()
