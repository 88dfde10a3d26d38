#!/usr/bin/env bash
# Set up everything on a fresh machine and run the test suite:
#   bash scripts/test.sh            (extra arguments go to pytest)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check swarm dashboard tests benchmarks scripts
.venv/bin/python -m pytest "$@"
