#!/usr/bin/env bash
# Evaluate a KADP checkpoint from the Hugging Face Hub (or a local folder) on the shipped suite.
#
#   bash examples/evaluate_hub_checkpoint.sh <user>/<checkpoint> PickCube-v0 256
#
# The checkpoint's model card gives the task and the cloud size it was trained with; the
# point count must match the one it was trained on. Push your own with
# `lerobot-train ... --policy.push_to_hub=true --policy.repo_id=<user>/<name>`.
set -euo pipefail
checkpoint="${1:?a Hub repo id or a pretrained_model folder}"
task="${2:-PickCube-v0}"
points="${3:-256}"
lerobot-eval --policy.path="$checkpoint" --env.type=kadp --env.task="$task" --env.num_points="$points" \
    --eval.n_episodes=50 --seed=1000 --policy.device=cpu --output_dir="outputs/examples/eval_$(basename "$checkpoint")"
