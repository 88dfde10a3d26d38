"""Running a batch of trials: in parallel, resumable, nothing lost to a crash or Ctrl-C.

Each trial is run by the in-process runner (the real agent, world and supervisor code, in lockstep),
or, when its scenario says realtime, by `swarm up` as separate processes in real time, one at a time
(`swarm/experiment/realtime_trial.py`). Finished trials are appended to `results.jsonl`, one run
report per line with the provenance of the code that ran it, as they complete, so an interrupted
batch resumes where it stopped; `batches.jsonl` records each batch's machine, provenance, seed block
and wall time, and the seed ledger (`swarm/experiment/ledger.py`) each batch's block, refusing one
its protocol forbids.
"""

from __future__ import annotations

import os
import platform
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from swarm.experiment import ledger
from swarm.experiment.cluster import trial_cluster
from swarm.experiment.provenance import provenance
from swarm.experiment.records import append_record, read_records
from swarm.experiment.trials import Trial
from swarm.scenario.config import Scenario


def run_trial(trial: Trial, traces: Path | None = None, bags: Path | None = None) -> dict[str, Any]:
    """Run one trial in this process; its run report plus the trial's id and labels. With
    `bags`, the trial is recorded as a bag in BAGS/<trial id> (docs/RECORDING.md); a realtime
    trial then records as `swarm up` does, into its own run folder."""
    from swarm.run.inprocess import run_inprocess
    from swarm.supervisor.report import run_report, write_trace

    sc = Scenario(**trial.scenario)
    if sc.clock == "realtime":  # as users run it: separate processes, in real time
        from swarm.experiment.realtime_trial import run_trial_realtime

        folder = (traces or Path(".")).parent
        report = run_trial_realtime(trial.scenario, trial.id, folder, record=bags is not None)
        return {"id": trial.id, "experiment": trial.experiment, "labels": trial.labels, **report}
    if bags is None:
        results, trace = run_inprocess(sc, trace=trial.trace, scans=False)
    else:
        from swarm.record.bag import BagWriter

        bag = bags / trial.id
        if bag.exists():  # a trial that crashed mid-run: its bag starts again
            shutil.rmtree(bag)
        writer = BagWriter(bag, "run", sc.params().robot_radius)
        start_ns = time.time_ns()
        try:
            results, trace = run_inprocess(
                sc,
                trace=trial.trace,
                scans=False,
                tap=lambda key, t, payload: writer.record(key, start_ns + round(t * 1e9), payload),
            )
        finally:
            writer.close()
    if trace is not None and traces is not None:
        write_trace(traces / f"{trial.id}.json", trace)
    return {
        "id": trial.id,
        "experiment": trial.experiment,
        "labels": trial.labels,
        **run_report(sc, results),
    }


def _guarded_trial(
    job: tuple[Trial, Path | None, Path | None],
) -> tuple[Trial, dict[str, Any] | None, str]:
    """A worker's call: a crashed trial comes back as an error instead of ending the batch."""
    trial, traces, bags = job
    try:
        return trial, run_trial(trial, traces, bags), ""
    except Exception as exc:
        return trial, None, repr(exc)


def _crashed(
    job: tuple[Trial, Path | None, Path | None], why: str
) -> tuple[Trial, dict[str, Any] | None, str]:
    """What `_guarded_trial` gives for a trial whose worker died under it (twice)."""
    return job[0], None, why


def load_results(path: Path) -> list[dict[str, Any]]:
    """The run reports in a results file; a torn last line (killed mid-write) is skipped."""
    return read_records(path)


def machine() -> dict[str, Any]:
    """Where a batch ran (every figure says which machine it came from)."""
    return {
        "host": platform.node(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }


def run_batch(
    trials: list[Trial],
    folder: Path,
    workers: int | None = None,
    progress: bool = True,
    seeds: str | None = None,
    record: bool = False,
    cluster: str | None = None,
) -> list[dict[str, Any]]:
    """Run every trial not yet in FOLDER/results.jsonl; each finished trial is appended as it
    completes, so a second call with the same trials only runs what is missing (resume).

    Args:
        trials: the batch (`swarm.experiment.trials`).
        folder: where results.jsonl, batches.jsonl (machine, provenance, wall time) and the
            traces go.
        workers: trials at a time (default: every core).
        progress: show a progress bar.
        seeds: the seed block the trials drew from: a batch the ledger's protocol forbids is
            refused (`ledger.SealedBlockError`) before anything runs.
        record: record each trial run now as a bag in FOLDER/bags/<trial id>.
        cluster: where the trials run (`trial_cluster`): None, a local Dask cluster of
            `workers` processes; a scheduler's address (tcp://HOST:8786); or "slurm".

    Returns:
        Every row of FOLDER/results.jsonl, old and new.
    """
    from tqdm import tqdm

    prov = provenance()  # at the start: the code the workers run
    book = ledger.ledger_path(folder)
    if seeds is not None:
        ledger.check_batch(seeds, prov, ledger.known_entries(book))
    folder.mkdir(parents=True, exist_ok=True)
    results = folder / "results.jsonl"
    traces = folder / "traces"
    traces.mkdir(exist_ok=True)
    bags = folder / "bags" if record else None
    if bags is not None:
        bags.mkdir(exist_ok=True)
    wanted = {t.id for t in trials}
    done = {row["id"] for row in load_results(results)}
    todo = [t for t in trials if t.id not in done]
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    if any(t.scenario.get("clock") == "realtime" for t in todo):
        workers = 1  # real time on a CPU other trials share is not real time
    where = machine()
    if seeds is not None:
        ledger.record_batch(
            book, seeds, trials[0].experiment if trials else "", folder, len(trials), prov
        )
    t0 = time.monotonic()
    bar = tqdm(
        total=len(trials),
        initial=len(trials) - len(todo),
        desc=trials[0].experiment if trials else "batch",
        unit="trial",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    failures = 0
    ok = sum(1 for r in load_results(results) if r["id"] in wanted and r["success"])
    # Leaving the `with` stops the workers, so Ctrl-C stops a batch at once; finished trials,
    # written here by the client as they come, stay.
    interrupted = True
    try:
        with trial_cluster(cluster, workers) as runner:
            try:
                jobs = [(t, traces, bags) for t in todo]
                for trial, row, error in runner.run(_guarded_trial, jobs, _crashed):
                    if row is None:
                        failures += 1
                        print(f"trial {trial.id} crashed: {error}", file=sys.stderr)
                        continue
                    append_record(results, {**row, "provenance": prov})
                    ok += bool(row["success"])
                    bar.update(1)
                    bar.set_postfix(ok=ok)
            finally:
                bar.close()
        interrupted = False
    finally:
        # Recorded even when interrupted: the trials it appended ran on this commit.
        append_record(
            folder / "batches.jsonl",
            {
                "experiment": trials[0].experiment if trials else "",
                "trials": len(trials),
                # What this batch appended, read back: exact even when an interrupt came
                # between a trial's line and the count.
                "ran": len({r["id"] for r in load_results(results)} & wanted) - len(done & wanted),
                "crashed": failures,
                "interrupted": interrupted,
                "workers": workers,
                "cluster": cluster or "local",
                "seeds": seeds,  # the seed block (swarm/experiment/ledger.py) the trials drew from
                "seed_base": None if seeds is None else ledger.seed_base(seeds),
                "wall_time": time.monotonic() - t0,
                "machine": where,
                "provenance": prov,
            },
        )
    return [r for r in load_results(results) if r["id"] in wanted]
