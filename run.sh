#!/usr/bin/env bash
# tail_buffet_ros: one script for a fresh machine.
#   ./run.sh          set up .venv (pinned requirements) and run the main job on the default tail
#                     (a short summary at the end, out/report.html; -v: every stage's output)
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
    verbose=0
    if [ "${1:-}" = "-v" ]; then verbose=1; shift; fi
    # The report's provenance names the commit of the checkout installed into the venv.
    TAIL_BUFFET_COMMIT=$(git rev-parse HEAD 2>/dev/null || true)
    export TAIL_BUFFET_COMMIT
    # One stage: its figures in out/<stage>/summary.json, its output in out/<stage>/log.txt
    # (on the terminal with -v), one line here.
    stage() {
      local name=$1 t0=$SECONDS
      shift
      mkdir -p "out/$name"
      if [ "$verbose" = 1 ]; then
        "$VENV/bin/tail-buffet" "$name" --out "out/$name" "$@" || exit $?
      elif ! "$VENV/bin/tail-buffet" "$name" --out "out/$name" "$@" >"out/$name/log.txt" 2>&1; then
        tail -n 20 "out/$name/log.txt" >&2
        echo "run.sh: $name failed (its output: out/$name/log.txt)" >&2
        exit 1
      fi
      echo "run.sh: $name done in $((SECONDS - t0)) s" >&2
    }
    # Structure (Eqs. 1-17), aeroelasticity (18-30), buffet loads (31-53), control (54-63).
    stage model "$@"
    stage aero "$@"
    stage buffet "$@"
    stage design "$@"
    stage simulate "$@"
    # The design checked over the tail's uncertainty set on a local Dask cluster (the verdict).
    stage clearance "$@"
    # The controller in a real ROS 2 loop (plant, controller, recorder nodes; MCAP; analysis).
    stage sil "$@"
    # One page for a design review: every figure beside its target, every plot, the provenance.
    exec "$VENV/bin/tail-buffet" report out
    ;;
  *)
    echo "usage: ./run.sh [main|test] [extra args]" >&2
    exit 2
    ;;
esac
