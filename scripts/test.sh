#!/usr/bin/env bash
# Set up everything on a fresh machine, lint, type-check and run the test suite:
#   bash scripts/test.sh            (extra arguments go to pytest, e.g. -m unit)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check swarm dashboard tests benchmarks scripts
.venv/bin/ruff format --check swarm dashboard tests benchmarks scripts
.venv/bin/mypy
.venv/bin/mypy --strict swarm/protocol swarm/control  # the wire and the equations, strictly
.venv/bin/python -m pytest "$@"
