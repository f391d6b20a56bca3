#!/usr/bin/env bash
# CUDA check in one short call (a few minutes): CUDA vs CPU statistics, then instance-steps/s at
# N = 1e5 and 1e6 on the GPU. Usage: bench/cuda_check.sh [cuda:0] [--json FILE]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
[ -x "$PY" ] || PY=python3
DEVICE=${1:-cuda:0}
shift || true
exec "$PY" -m gearsweep.bench.cuda_check --device "$DEVICE" "$@"
