#!/usr/bin/env bash
# softarm's two commands on a fresh machine (each sets itself up the first time):
#   bash run.sh pipeline [--out DIR] [--quick]   the whole study on the embedded default arm
#   bash run.sh test [pytest args]               the test suite: the fast tests, then the slow end-to-end ones
#                                                (with pytest args: just those, e.g. -m slow or tests/cli)
# Any other arguments run that softarm subcommand:  bash run.sh verify --quick
set -euo pipefail
cd "$(dirname "$0")"

PY=${PYTHON:-python3}
VENV=.venv
STAMP="$VENV/.installed-$(cat pyproject.toml constraints.txt | sha256sum | cut -c1-16)"

setup() {
  if [ ! -x "$VENV/bin/python" ]; then
    echo "[setup] creating virtual environment $VENV" >&2
    "$PY" -m venv "$VENV"
  fi
  if [ ! -f "$STAMP" ]; then
    echo "[setup] installing softarm and its pinned dependencies (first run only)" >&2
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
    # constraints.txt holds the exact tested versions (torch 2.13.0: the CPU build, no multi-GB CUDA download)
    "$VENV/bin/python" -m pip install --quiet -c constraints.txt -e '.[dev]'
    rm -f "$VENV"/.installed-*
    touch "$STAMP"
  fi
}

cmd=${1:-help}
[ $# -gt 0 ] && shift
case "$cmd" in
  test)
    setup
    if [ $# -gt 0 ]; then
      exec "$VENV/bin/python" -m pytest "$@"
    fi
    "$VENV/bin/ruff" check .                        # lint (configured in pyproject.toml)
    "$VENV/bin/ruff" format --check .               # formatting
    "$VENV/bin/mypy"                                # the type checker (configured in pyproject.toml)
    "$VENV/bin/python" -m pytest -n auto            # fast tests, a worker per core (pytest-xdist)
    exec "$VENV/bin/python" -m pytest -m slow -n auto --dist loadfile  # end-to-end runs, a file per worker
    ;;
  help|-h|--help)
    sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//'
    ;;
  *)
    setup
    exec "$VENV/bin/softarm" "$cmd" "$@"
    ;;
esac
