#!/usr/bin/env bash
# Create the venv (if missing) with a Python >= 3.12 and install feseg with its test extras.
set -euo pipefail
venv=${1:-.venv}
cd "$(dirname "$0")/.."
find_python() {
  for c in "${FESEG_PYTHON:-}" python3.12 python3.13 python3.14 python3 python; do
    [ -n "$c" ] || continue
    p=$(command -v "$c" 2>/dev/null) || continue
    if "$p" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' 2>/dev/null; then
      echo "$p"; return 0
    fi
  done
  # pyenv keeps versions outside PATH when no .python-version applies
  for p in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.1[2-9]*/bin/python3; do
    [ -x "$p" ] && { echo "$p"; return 0; }
  done
  return 1
}
if [ ! -x "$venv/bin/python" ]; then
  py=$(find_python) || {
    echo "feseg setup: no Python >= 3.12 found (tried python3.12, python3.13, python3, pyenv)." >&2
    echo "Install Python 3.12 (e.g. 'pyenv install 3.12') or set FESEG_PYTHON=/path/to/python3.12." >&2
    exit 1
  }
  echo "feseg setup: creating $venv with $py ($("$py" --version))"
  "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -m pip install -q -e ".[test]"
"$venv/bin/python" -c "import feseg, dolfinx; print('feseg setup: feseg', feseg.__version__, 'with DOLFINx', dolfinx.__version__)"
