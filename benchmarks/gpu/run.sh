#!/usr/bin/env bash
# Every GPU measurement in one device call; see benchmarks/gpu/README.md and run.py.
#   bash benchmarks/gpu/run.sh [--dry] [--only STEP,...] [--budget SECONDS]
# On a device machine: installs the wheels of .gpu/whl (made by `make gpu-bundle`) into /tmp/site
# and puts the fetched peers' sources (.gpu/src) on PYTHONPATH. Off it (--dry, CI) it uses the
# interpreter it finds: the project's .venv when there is one.
set -uo pipefail
cd "$(dirname "$0")/../.."
PY=${PYTHON:-}
if [ -z "$PY" ]; then
  if [ -x .venv/bin/python ]; then PY=.venv/bin/python; else PY=python3; fi
fi
case " $* " in
  *" --dry "*) ;;
  *)
    if command -v nvidia-smi >/dev/null && ls .gpu/whl/*.whl >/dev/null 2>&1; then
      PY=python3  # the device image's interpreter (jax + CUDA, torch); the carried wheels beside it
      "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site \
        .gpu/whl/*.whl || { echo "run.sh: installing .gpu/whl failed" >&2; exit 2; }
      export PYTHONPATH="/tmp/site${PYTHONPATH:+:$PYTHONPATH}"
    fi
    ;;
esac
if [ -d .gpu/src ]; then export PYTHONPATH="$PWD/.gpu/src${PYTHONPATH:+:$PYTHONPATH}"; fi
exec "$PY" benchmarks/gpu/run.py "$@"
