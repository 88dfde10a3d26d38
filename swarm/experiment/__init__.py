"""Experiments: batches of trials and what they leave.

- `trials`: the experiments (Tables II and III, the ablation, faults, sweeps) as lists of
  `Trial`s, and the deviations from the paper by name.
- `batch`: running them, in parallel and resumable, on a Dask cluster (`cluster`: local, a
  scheduler's address, or Slurm); a realtime trial by `realtime_trial`.
- `ledger`: the seed blocks and the ledger that seals an evaluation block to its code.
- `provenance`: a result's commit, code tree, clean or dirty, package versions.
- `records`: the append-only JSON Lines files (results, batches, the ledger).
- `results`: what a batch leaves (one row per trial), with `tables`, `figures` and `stats`.
"""

from swarm import lazy_face

# The public face, imported when first asked for (`swarm experiment --help` needs none of it).
_FACE = {
    "Trial": "swarm.experiment.trials",
    "table2_trials": "swarm.experiment.trials",
    "table3_trials": "swarm.experiment.trials",
    "ablation_trials": "swarm.experiment.trials",
    "faults_trials": "swarm.experiment.trials",
    "sweep_trials": "swarm.experiment.trials",
    "run_batch": "swarm.experiment.batch",
    "load_results": "swarm.experiment.batch",
    "write_outputs": "swarm.experiment.results",
}
__all__ = sorted(_FACE)

__getattr__ = lazy_face(__name__, _FACE)
