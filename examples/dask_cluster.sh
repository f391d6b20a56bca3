#!/bin/bash
# Run a study on a Dask distributed cluster: the client (`gearsweep run --dask`) plans the study,
# holds the dataset's lock and hands one task per part to the workers; each worker computes its
# part with Warp and writes the Parquet file straight into the output directory, so that
# directory must be on a file system every worker sees (give an absolute --output).
#
#     bash examples/dask_cluster.sh study/studies/default.toml
#
# This script starts a scheduler and two workers on this machine (127.0.0.1) to show the moving
# parts; on a real cluster start `dask scheduler` on one node and `dask worker tcp://HOST:8786
# --nthreads 1` on each compute node (one worker process per node or per GPU: the engine's own
# threads use the node's cores), then run only the last command.
set -euo pipefail
STUDY=${1:-study/studies/default.toml}
PORT=${PORT:-8786}
OUT=${OUT:-$PWD/data/dask-example}

dask scheduler --host 127.0.0.1 --port "$PORT" --no-dashboard >dask-scheduler.log 2>&1 &
SCHEDULER=$!
WORKERS=()
for i in 1 2; do
    dask worker "tcp://127.0.0.1:$PORT" --nthreads 1 --host 127.0.0.1 --no-dashboard \
        --name "worker-$i" >"dask-worker-$i.log" 2>&1 &
    WORKERS+=($!)
done
cleanup() { kill "${WORKERS[@]}" "$SCHEDULER" 2>/dev/null || true; wait 2>/dev/null || true; }
trap cleanup EXIT

python - "$PORT" <<'PY'
import sys
from distributed import Client
with Client(f"tcp://127.0.0.1:{sys.argv[1]}", timeout=60) as client:
    client.wait_for_workers(2, timeout=120)
PY

gearsweep run "$STUDY" --dask "tcp://127.0.0.1:$PORT" --output "$OUT"
gearsweep status "$OUT"
