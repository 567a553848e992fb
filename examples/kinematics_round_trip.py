"""Joints -> nodes -> joints with the kinematics core; prints the errors it reaches."""

import numpy as np
import torch

from lerobot_kadp.kinematics import load_robot


def main() -> None:
    robot = load_robot("panda", nodes="node8")
    q = robot.random_configurations(5, margin=0.05, seed=0)
    nodes = robot.fk(torch.as_tensor(q)).numpy()
    result = robot.ik(nodes)  # cold start: no q_init
    print("node names:", robot.node_names)
    print("max joint error (rad):", float(np.abs(result.q - q).max()))
    print("mean node residual (mm):", float(result.residual.mean() * 1e3))


if __name__ == "__main__":
    main()
