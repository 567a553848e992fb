#!/usr/bin/env bash
# Create the project's virtual environment with Python 3.12 and install the project,
# its test extra and everything they depend on. Usage: scripts/bootstrap.sh [VENV_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${1:-.venv}"
python="$(scripts/find-python.sh)"
if [ ! -x "$venv/bin/python" ]; then
  echo "Creating $venv with $python"
  "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet --progress-bar off -e ".[test]"
echo "Installed lerobot_policy_kadp into $venv"
