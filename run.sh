#!/usr/bin/env bash
# tail_buffet_ros: one script for a fresh machine.
#   ./run.sh          set up .venv (pinned requirements) and run the main job on the default tail
#   ./run.sh test     set up .venv and run the whole test suite (what CI runs)
set -euo pipefail
cd "$(dirname "$0")"
VENV=${TAIL_BUFFET_VENV:-.venv}
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3

if [ ! -x "$VENV/bin/python" ]; then
  echo "run.sh: creating $VENV" >&2
  "$PY" -m venv "$VENV"
fi
stamp="$VENV/.installed-$(cat requirements.txt setup.py setup.cfg package.xml | sha256sum | cut -c1-16)"
if [ ! -f "$stamp" ]; then
  echo "run.sh: installing pinned requirements and the package" >&2
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r requirements.txt
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps .
  rm -f "$VENV"/.installed-*
  touch "$stamp"
else
  # Source may have changed since the last install: reinstall the package itself (seconds).
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps .
fi

mode=${1:-main}
case "$mode" in -*) mode=main; set -- main "$@" ;; esac
case "$mode" in
  test)
    shift || true
    cd test && exec "../$VENV/bin/python" -m pytest -q -p no:cacheprovider --rootdir=.. "$@" .
    ;;
  main)
    shift || true
    # Structure (Eqs. 1-17), aeroelasticity (18-30), buffet loads (31-53), control (54-63).
    "$VENV/bin/tail-buffet" model --out out/model "$@"
    "$VENV/bin/tail-buffet" aero --out out/aero "$@"
    "$VENV/bin/tail-buffet" buffet --out out/buffet "$@"
    "$VENV/bin/tail-buffet" design --out out/design "$@"
    "$VENV/bin/tail-buffet" simulate --out out/simulate "$@"
    # The design checked over the tail's uncertainty set on a local Dask cluster (the verdict).
    "$VENV/bin/tail-buffet" clearance --out out/clearance "$@"
    # The controller in a real ROS 2 loop (plant, controller, recorder nodes; MCAP; analysis).
    exec "$VENV/bin/tail-buffet" sil --out out/sil "$@"
    ;;
  *)
    echo "usage: ./run.sh [main|test] [extra args]" >&2
    exit 2
    ;;
esac
