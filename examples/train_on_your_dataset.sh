#!/usr/bin/env bash
# Train KADP on a joint-space LeRobotDataset of a supported arm, then evaluate it.
#
#   bash examples/train_on_your_dataset.sh <repo_id> [dataset_root] [output_dir]
#
# The dataset needs observation.state (joints + gripper) and action (joint targets + gripper),
# plus what the policy looks at: observation.pointcloud (N x 3 in the robot's base frame) and/or
# observation.images.<camera>. Nodes are computed from the joints when the data is loaded.
# Without arguments it records a small PushButtonElbow-v0 dataset first (cloud + two cameras).
# Pass --policy.robot=so101 (or --policy.robot_file=my_arm.json) for an arm other than the Panda.
set -euo pipefail
repo_id="${1:-local/example_elbow}"
root="${2:-outputs/examples/elbow_data}"
output="${3:-outputs/examples/kadp_elbow}"

if [ ! -d "$root" ]; then
  kadp-collect --task PushButtonElbow-v0 --episodes 20 --num-points 256 --cameras front,wrist \
      --root "$root" --repo-id "$repo_id"
fi
lerobot-train --policy.type=kadp --dataset.repo_id="$repo_id" --dataset.root="$root" \
    --policy.device=cpu --policy.push_to_hub=false --policy.optimizer_lr=1e-3 \
    --steps=4000 --batch_size=16 --save_freq=1000 --output_dir="$output"
lerobot-eval --policy.path="$output/checkpoints/last/pretrained_model" --env.type=kadp \
    --env.task=PushButtonElbow-v0 --env.num_points=256 --eval.n_episodes=50 --seed=1000 \
    --policy.device=cpu --output_dir="$output/eval"
