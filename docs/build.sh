#!/usr/bin/env bash
# Build the documentation site from a clean state, warnings as errors (what CI runs):
# the API pages, the CLI reference and the schemas are generated from the code, the gallery
# (examples/*.py) and the quickstart notebook are executed. Output: docs/_build/html/index.html.
# Usage: docs/build.sh [PYTHON]   (default: .venv/bin/python, else python3)
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-$( [ -x .venv/bin/python ] && echo .venv/bin/python || echo python3 )}"
# stale generated pages would hide a name removed from __all__ or a deleted example
rm -rf docs/_build docs/api/generated docs/auto_examples docs/jupyter_execute docs/tutorials
export MPLBACKEND=Agg
"$PY" -m sphinx -W --keep-going -b html docs docs/_build/html
