#!/usr/bin/env bash
# Print the path of a Python 3.12 interpreter, or explain where it was looked for.
# Order: $KADP_PYTHON, python3.12 on PATH, pyenv's installed 3.12 versions.
set -euo pipefail

works() { "$1" -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; }

if [ -n "${KADP_PYTHON:-}" ] && works "$KADP_PYTHON"; then echo "$KADP_PYTHON"; exit 0; fi
if command -v python3.12 >/dev/null 2>&1 && works python3.12; then command -v python3.12; exit 0; fi
if command -v pyenv >/dev/null 2>&1; then
  for candidate in "$(pyenv root)"/versions/3.12*/bin/python3.12; do
    if [ -x "$candidate" ] && works "$candidate"; then echo "$candidate"; exit 0; fi
  done
fi
for candidate in "$HOME"/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do
  if [ -x "$candidate" ] && works "$candidate"; then echo "$candidate"; exit 0; fi
done
echo "No Python 3.12 found (looked at \$KADP_PYTHON, python3.12 on PATH and pyenv's versions)." >&2
echo "Install Python 3.12 (e.g. 'pyenv install 3.12') or set KADP_PYTHON to its path." >&2
exit 1
