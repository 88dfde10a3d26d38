"""Experiments: batches of trials and what they leave.

- `trials`: the experiments (Tables II and III, the ablation, faults, sweeps) as lists of
  `Trial`s, and the deviations from the paper by name.
- `batch`: running them, in parallel and resumable; a realtime trial by `realtime_trial`.
- `ledger`: the seed blocks and the ledger that seals an evaluation block to its code.
- `provenance`: a result's commit, code tree, clean or dirty, package versions.
- `records`: the append-only JSON Lines files (results, batches, the ledger).
- `results`: what a batch leaves (one row per trial), with `tables`, `figures` and `stats`.
"""
