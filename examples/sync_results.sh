#!/usr/bin/env bash
# Copy a kadp-experiment grid's results into the repository: result JSONs, the report, its charts,
# and a success / failure strip of frames per finished run.
#   bash examples/sync_results.sh [GRID] [DEST]
set -euo pipefail
grid="${1:-outputs/experiment}"
dest="${2:-examples/results/experiment}"
python="${PYTHON:-.venv/bin/python}"
mkdir -p "$grid/strips" "$dest/results" "$dest/strips"
for result in "$grid"/results/*.json; do
  name="$(basename "$result" .json)"
  run="$grid/${name%%__*}/$name"
  [ -f "$grid/strips/$name.png" ] && continue
  # A result imported from another folder has no run here to take frames from.
  if [ -d "$run" ]; then
    "$python" examples/video_strips.py "$run" "$grid/strips/$name.png" --frames 4 >/dev/null
  else
    echo "no run folder for $name: no strip"
  fi
done
"$(dirname "$python")/kadp-experiment" report --output "$grid" >/dev/null
cp "$grid"/results/*.json "$dest/results/"
cp "$grid"/strips/*.png "$dest/strips/"
cp "$grid"/results.md "$grid"/*.png "$dest/"
echo "copied $(ls "$dest/results" | wc -l) results to $dest"
