#!/usr/bin/env bash
# Deploy a point-cloud KADP checkpoint with LeRobot's own engine on the simulated arm.
#
#   bash examples/deploy_with_lerobot_rollout.sh <pretrained_model folder> [task]
#
# A robot sends depth images, not a cloud: kadp-add-depth-step writes a copy of the checkpoint
# whose preprocessor first builds the cloud from the robot's depth cameras (for a real arm,
# give it --cameras_file=cameras.json with their calibration; see docs/deployment.md).
# Every command the robot receives is finite, inside the joint limits and rate-limited.
set -euo pipefail
checkpoint="${1:?a pretrained_model folder trained on point clouds}"
task="${2:-PickCube-v0}"
kadp-add-depth-step --policy_path="$checkpoint" --output_dir="${checkpoint}_kadp_sim" --robot.task="$task" --overwrite=true
lerobot-rollout --strategy.type=base --robot.type=kadp_sim --robot.task="$task" --robot.seed=1000 \
    --robot.num_episodes=5 --robot.episode_log=outputs/examples/rollout_episodes.jsonl \
    --policy.path="${checkpoint}_kadp_sim" --fps=10 --device=cpu --return_to_initial_position=false
