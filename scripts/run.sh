#!/usr/bin/env bash
# Run havsim on the embedded default (SQLite store, filesystem broker; no servers to install):
# sets up .venv, starts one worker in the background and the API in the foreground, and prints
# the API URL, the docs URL and the API key. Ctrl-C stops both.
#   HAVSIM_HOST / HAVSIM_PORT   where the API listens (127.0.0.1:8000)
#   HAVSIM_DATA_DIR             store, broker, key and worker log (./.havsim)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
export HAVSIM_DATA_DIR="${HAVSIM_DATA_DIR:-$PWD/.havsim}"
mkdir -p "$HAVSIM_DATA_DIR"
.venv/bin/havsim worker >"$HAVSIM_DATA_DIR/worker.log" 2>&1 &
worker=$!
stop_worker() {
    kill -TERM "$worker" 2>/dev/null || return 0
    for _ in $(seq 50); do kill -0 "$worker" 2>/dev/null || return 0; sleep 0.2; done
    kill -KILL "$worker" 2>/dev/null || true   # a job it held is requeued by the lease reaper
}
trap stop_worker EXIT
echo "worker       pid $worker, log $HAVSIM_DATA_DIR/worker.log"
.venv/bin/havsim serve --host "${HAVSIM_HOST:-127.0.0.1}" --port "${HAVSIM_PORT:-8000}"
