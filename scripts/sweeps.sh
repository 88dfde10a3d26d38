#!/usr/bin/env bash
# E3: the sweeps behind the controller's defaults (docs/RESULTS.md, "Tuning"). Each runs
# Table II's setup at n_min, n_max and 20 for the torus and the L, TRIALS trials per cell.
set -euo pipefail
cd "$(dirname "$0")/.."
swarm=".venv/bin/swarm"
out="${1:-docs/results}"
trials="${TRIALS:-2}"
run() {
    "$swarm" experiment sweep --trials "$trials" --out "$out/sweep-$1" --param "$1" \
        --values "$2" --no-progress
}
run contact_guard_rule stop,project
run element_radius_rule r+l,r
run length_unit 0.2,0.4,0.8
run gain_surround 5,10,20
run gain_transport 15,30,60
run adjacent_rule same_sign,literal,tangent
run pair_field_at neighbour,self
"$swarm" experiment sweeps --out "$out"   # every sweep at a glance -> $out/sweeps.md
