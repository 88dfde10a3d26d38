"""Where a batch's trials run: a Dask cluster, local by default (docs/EXPERIMENTS.md, "Batches
on a cluster").

- no address: a `LocalCluster` of worker processes on this machine's loopback, one trial each
  at a time (the batch's `workers`), no dashboard;
- `tcp://HOST:8786`: an existing scheduler (`dask scheduler` and `dask worker` on the cluster's
  machines, each with this project installed at the same commit);
- `slurm`: a `dask_jobqueue.SLURMCluster` of `workers` jobs (its queue, cores and memory from
  Dask's configuration, `~/.config/dask/jobqueue.yaml`).

The client hands out the trials and gets each row back as it finishes; the batch writes it
(swarm/experiment/batch.py), so a batch stays resumable whatever ran it. A worker that dies
takes its trial with it: the scheduler runs that trial once more elsewhere, and a second death
reports it as crashed (`allowed-failures` = 1). Trials are pure functions of their scenario,
so the same seeds give the same rows on any cluster.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

log = logging.getLogger("swarm.experiment")

Job = TypeVar("Job")
Row = TypeVar("Row")

# A trial a worker died under is run once more, then reported as crashed.
ALLOWED_FAILURES = 1


class TrialRunner:
    """A batch's view of its cluster: run a function over jobs, results as they complete."""

    def __init__(self, client: Any) -> None:
        self.client = client

    def run(
        self,
        call: Callable[[Job], Row],
        jobs: Sequence[Job],
        crashed: Callable[[Job, str], Row],
    ) -> Iterator[Row]:
        """`call(job)` for every job on the cluster, each result as it completes; a job whose
        worker died twice gives `crashed(job, why)` instead."""
        from dask.distributed import as_completed

        if not jobs:
            return
        futures = self.client.map(call, list(jobs), pure=False)
        job_of = {future.key: job for future, job in zip(futures, jobs, strict=True)}
        try:
            for future in as_completed(futures):
                try:
                    yield future.result()
                except Exception as exc:  # KilledWorker, or the call's own error
                    yield crashed(job_of[future.key], repr(exc))
        finally:
            self.client.cancel(futures)


@contextmanager
def trial_cluster(address: str | None, workers: int) -> Iterator[TrialRunner]:
    """The cluster a batch runs on (this module's docstring), closed on the way out."""
    import dask
    from dask.distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
        cluster: Any = None
        if address is None:
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                # The scheduler's HTTP server starts whatever it is told (dask/distributed
                # #8136): on loopback, on a port of its own, so two batches never collide.
                dashboard_address="127.0.0.1:0",
                silence_logs=logging.WARNING,
            )
        elif address == "slurm":
            try:
                from dask_jobqueue import SLURMCluster
            except ImportError as exc:
                raise ValueError(
                    "--cluster slurm needs dask-jobqueue (pip install dask-jobqueue)"
                ) from exc
            cluster = SLURMCluster()
            cluster.scale(jobs=workers)
        elif not address.startswith(("tcp://", "tls://")):
            raise ValueError(
                f"--cluster is tcp://HOST:PORT, tls://HOST:PORT or slurm, got {address!r}"
            )
        client = Client(cluster if cluster is not None else address)
        log.info("trials on %s", client.dashboard_link if cluster is None else cluster)
        try:
            yield TrialRunner(client)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
