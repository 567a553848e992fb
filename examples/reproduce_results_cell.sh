#!/usr/bin/env bash
# Reproduce one cell of the results table: one task, one variant, one training seed.
#
#   bash examples/reproduce_results_cell.sh [task] [variant] [seed]
#
# Records the task's 20 demonstrations (once), trains with the task's recipe through the real
# lerobot-train and evaluates 50 unseen episodes with lerobot-eval; the result JSON lands in
# outputs/experiment/results/ and the report in outputs/experiment/results.md.
# Variants: KADP, DP3-Joint, DP3-EE, DP3-ERJ, "KADP w/o KC", "KADP node5", "KADP node3".
set -euo pipefail
task="${1:-PushButtonElbow-v0}"
variant="${2:-KADP}"
seed="${3:-1000}"
kadp-experiment run --tasks "$task" --variants "$variant" --seeds "$seed"
