#!/usr/bin/env bash
# The validation report: docs/validation.md and docs/validation/*.png from solver runs
# (scripts/validate.py --help for the options). Does its own set-up, like scripts/test.sh.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup.sh
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
exec .venv/bin/python scripts/validate.py "$@"
