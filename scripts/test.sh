#!/usr/bin/env bash
# Run the whole test suite, slow tests included, on a fresh machine: sets up .venv, installs
# Debian's calculix-ccx when `ccx` is missing (the solver's cross-check tests run it), starts a
# local Redis on 127.0.0.1:6379 when none answers (and stops it afterwards), then runs pytest
# (printing the 15 slowest tests, so that a CI log shows where the suite's time goes).
# Extra arguments go to pytest (e.g. scripts/test.sh -m "not slow" -x).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }
apt_install() {
    as_root apt-get update -qq
    DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq "$@" >/dev/null
}
command -v ccx >/dev/null || { echo "test: installing calculix-ccx" >&2; apt_install calculix-ccx; }

started_redis=""
if ! (command -v redis-cli >/dev/null && redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1); then
    command -v redis-server >/dev/null || { echo "test: installing redis-server" >&2; apt_install redis-server; }
    echo "test: starting redis-server on 127.0.0.1:6379" >&2
    redis-server --daemonize yes --bind 127.0.0.1 --port 6379 --save "" --appendonly no \
        --logfile "${TMPDIR:-/tmp}/havsim-test-redis.log"
    started_redis=1
    for _ in $(seq 50); do redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1 && break; sleep 0.1; done
fi
cleanup() { if [ -n "$started_redis" ]; then redis-cli -h 127.0.0.1 -p 6379 shutdown nosave >/dev/null 2>&1 || true; fi; }
trap cleanup EXIT

status=0
.venv/bin/python -m pytest -ra --durations=15 "$@" || status=$?
if [ "$status" -eq 5 ]; then echo "test: pytest collected no tests" >&2; fi
exit "$status"
