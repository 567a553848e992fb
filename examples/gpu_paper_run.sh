#!/usr/bin/env bash
# One paper-scale KADP run on one GPU: the `paper` preset (U-Net 256-512-1024, every point of a
# 1024-point cloud), full IK at every denoising step, DP3's schedule (AdamW 1e-4, cosine with
# 500 warm-up steps, batch 128), on PushButtonElbow-v0 by default, then lerobot-eval on 50
# episodes whose seeds no demonstration used.
#
#   bash examples/gpu_paper_run.sh [TASK] [OUTPUT] [STEPS]
#
# DEVICE, EPISODES, BATCH and EVAL_EPISODES override the device (cuda), the demonstrations (20),
# the batch (128) and the evaluation episodes (50). A tiny run checks the script end to end on a
# machine without a GPU:
#   DEVICE=cpu EPISODES=2 BATCH=4 EVAL_EPISODES=1 bash examples/gpu_paper_run.sh PushButtonElbow-v0 outputs/gpu_smoke 4
# On 2 shared CPU cores that took 14 minutes: recording, 4 training steps, one 120-step episode.
#
# Expected time, not yet measured on a GPU:
# - Training: the `cpu` preset trains at about 60 samples/s on one CPU core. The paper preset
#   does about 20x the work per sample, which one data-centre GPU should run at a few thousand
#   samples/s. At the default 20000 steps of batch 128 (about 2000 epochs of 20
#   demonstrations), that is roughly 15-30 minutes.
# - Evaluation: the IK (mink) runs on the CPU, one env after the other, and here it solves in
#   full at every denoising step. 50 PushButtonElbow episodes are 1500 chunks of 4 actions. The
#   `cpu` preset's chunk, whose intermediate IK is capped, takes about 0.1 s, which would make
#   2.5 minutes. The uncapped chunk of a trained paper-preset policy has not been timed. The
#   4-step policy of the tiny run took 9 s a chunk, but its predictions were 41 cm from
#   anything reachable, so the IK ran far longer than it would for a trained policy's.
# On a machine lent for a short time, train and evaluate in separate calls, e.g. STEPS 6000
# first, then only the lerobot-eval line.
set -euo pipefail
task="${1:-PushButtonElbow-v0}"
out="${2:-outputs/gpu_paper}"
steps="${3:-20000}"
device="${DEVICE:-cuda}"
episodes="${EPISODES:-20}"
batch="${BATCH:-128}"
eval_episodes="${EVAL_EPISODES:-50}"
bin="$(dirname "$(command -v python)")"
[ -x "$bin/lerobot-train" ] || bin=".venv/bin"
started=$(date +%s)

"$bin/kadp-collect" --task "$task" --episodes "$episodes" --num-points 1024 --root "$out/data" \
    --repo-id "local/gpu_$task" --resume
"$bin/lerobot-train" --policy.type=kadp --policy.preset=paper --policy.intermediate_ik_iterations=0 \
    --policy.device="$device" --policy.push_to_hub=false --policy.optimizer_lr=1e-4 \
    --dataset.repo_id="local/gpu_$task" --dataset.root="$out/data" \
    --env.type=kadp --env.task="$task" --env.num_points=1024 \
    --steps="$steps" --batch_size="$batch" --num_workers=8 --env_eval_freq=0 --save_freq="$steps" \
    --log_freq=200 --seed=1000 --output_dir="$out/train"
"$bin/lerobot-eval" --policy.path="$out/train/checkpoints/last/pretrained_model" \
    --env.type=kadp --env.task="$task" --env.num_points=1024 --eval.n_episodes="$eval_episodes" --seed=1000 \
    --policy.device="$device" --output_dir="$out/eval"
echo "wall time: $(( $(date +%s) - started )) s"
