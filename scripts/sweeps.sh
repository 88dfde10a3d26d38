#!/usr/bin/env bash
# E3: the sweeps behind the controller's tuned defaults (docs/RESULTS.md, "Tuning").
# Each runs Table II's setup at n_min, n_max and 20 for torus and L, 4 trials per cell.
set -euo pipefail
cd "$(dirname "$0")/.."
swarm=".venv/bin/swarm"
out="${1:-docs/results}"
run() { "$swarm" experiment sweep --trials 4 --out "$out/sweep-$1" --param "$1" --values "$2" --no-progress; }
run contact_guard_rule stop,project
run element_radius_rule r+l,r
run length_unit 0.2,0.4,0.8
run gain_surround 5,10,20
run gain_transport 15,30,60
run gain_approach 30,60,120
run adjacent_rule same_sign,literal,tangent
run pair_field_at neighbour,self
run d_near 0.3,0.4,0.6
run debounce_regress_ticks 3,20,60
