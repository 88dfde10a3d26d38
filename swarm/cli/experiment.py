"""`swarm experiment`: the paper's experiments as batches, and their reports. One subcommand per
verb, each with only its own options; the batch verbs share how a batch runs (`_batch_options`)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from swarm.experiment.ledger import SEED_BLOCKS
from swarm.log import configure

if TYPE_CHECKING:  # imported late otherwise: `swarm --help` starts without numpy
    from swarm.experiment.trials import Trial


def _value(text: str) -> object:
    """A sweep value: JSON (numbers, true/false) or else a plain string (a rule's name)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _names(text: str) -> list[str]:
    return [item for item in text.split(",") if item]


def _settings(items: list[str] | None) -> tuple[dict[str, object], dict[str, object]]:
    """`--set NAME=VALUE` items as (controller parameters, scenario keys)."""
    from swarm.scenario.config import Scenario

    scenario_fields = set(Scenario.__struct_fields__)
    controller: dict[str, object] = {}
    scenario: dict[str, object] = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"--set wants NAME=VALUE, got {item!r}")
        (scenario if name in scenario_fields else controller)[name] = _value(text)
    return controller, scenario


def _seed_block(args: argparse.Namespace, kind: str) -> tuple[str, int]:
    from swarm.experiment import trials as ex
    from swarm.experiment.ledger import DEFAULT_BLOCK

    block = args.seeds or DEFAULT_BLOCK.get(kind, "tuning")
    return block, ex.seed_base(block)


def _table2(args: argparse.Namespace) -> int:
    from swarm.experiment import trials as ex

    block, seed = _seed_block(args, "table2")
    controller, scenario = _settings(args.set)
    objects = _names(args.objects)
    per_band = None
    if args.per_band is not None:
        per_band = {(o, band): args.per_band for o in objects for band in ("small", "large")}
    trials = ex.table2_trials(
        objects,
        [int(n) for n in _names(args.sizes)] if args.sizes else None,
        per_band,
        seed,
        args.duration,
        controller,
        scenario,
        rows=_names(args.rows) or tuple(ex.SUPERVISOR_ROWS),
    )
    return _run("table2", trials, args, block)


def _table3(args: argparse.Namespace) -> int:
    from swarm.experiment import trials as ex

    block, seed = _seed_block(args, "table3")
    controller, scenario = _settings(args.set)
    trials = ex.table3_trials(
        args.trials,
        seed,
        (False, True) if args.ablation else None,
        args.duration,
        controller,
        scenario,
        rows=_names(args.rows),
    )
    return _run("table3", trials, args, block)


def _ablation(args: argparse.Namespace) -> int:
    from swarm.experiment import trials as ex

    block, seed = _seed_block(args, "sweep")
    trials = ex.ablation_trials(
        _names(args.objects),
        args.per_band,
        seed,
        args.duration,
        _names(args.deviations) or tuple(ex.DEVIATIONS),
        args.row,
    )
    return _run("ablation", trials, args, block)


def _faults(args: argparse.Namespace) -> int:
    from swarm.experiment import trials as ex

    block, seed = _seed_block(args, "faults")
    controller, scenario = _settings(args.set)
    trials = ex.faults_trials(
        _names(args.objects),
        [int(e) for e in _names(args.extra)],
        args.trials,
        seed,
        args.duration,
        _names(args.deviations),
        controller,
        scenario,
    )
    return _run("faults", trials, args, block)


def _sweep(args: argparse.Namespace) -> int:
    from swarm.experiment import trials as ex

    block, seed = _seed_block(args, "sweep")
    controller, scenario = _settings(args.set)
    sizes: list[str | int] = [s if s.startswith("n_") else int(s) for s in _names(args.sizes)]
    trials = ex.grid_trials(
        _axes(args),
        _names(args.objects),
        sizes,
        args.trials,
        seed,
        args.duration,
        controller,
        scenario,
    )
    parameter = trials[0].experiment.removeprefix("sweep-")
    args.out = args.out or str(Path("results") / f"sweep-{parameter}")
    return _run("sweep", trials, args, block, parameter)


def _axes(args: argparse.Namespace) -> dict[str, list[object]]:
    """The sweep's axes: `--param NAME --values V1,V2` (one), or `--grid NAME=V1,V2` (each)."""
    if args.grid and (args.param or args.values):
        raise ValueError("sweep takes --param/--values or --grid, not both")
    if not args.grid:
        if not (args.param and args.values):
            raise ValueError("sweep needs --param NAME --values V1,V2,... or --grid NAME=V1,V2")
        return {args.param: [_value(v) for v in args.values.split(",")]}
    axes: dict[str, list[object]] = {}
    for item in args.grid:
        name, sep, values = item.partition("=")
        if not sep or not name or not values or name in axes:
            raise ValueError(f"--grid wants NAME=V1,V2,... once per name, got {item!r}")
        axes[name] = [_value(v) for v in values.split(",")]
    return axes


def _run(
    which: str,
    trials: list[Trial],
    args: argparse.Namespace,
    block: str,
    parameter: str | None = None,
) -> int:
    """Run a batch into `--out` (resumable), then write its tables and figures."""
    from swarm.experiment import batch
    from swarm.experiment.ledger import SealedBlockError
    from swarm.experiment.results import write_outputs

    configure("experiment", level=args.log_level)
    out = Path(args.out or Path("results") / which)
    print(f"{len(trials)} trials -> {out / 'results.jsonl'}", flush=True)

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    # SIGTERM too (and SIGINT even where a background shell ignored it): stop and keep results.
    signal.signal(signal.SIGTERM, interrupt)
    signal.signal(signal.SIGINT, interrupt)
    try:
        rows = batch.run_batch(
            trials,
            out,
            args.workers,
            progress=not args.no_progress,
            seeds=block,
            record=args.record,
            cluster=args.cluster,
        )
    except KeyboardInterrupt:
        print("interrupted: finished trials are kept; run the same command to resume")
        return 130
    except SealedBlockError as exc:
        print(f"swarm experiment: refused: {exc}", file=sys.stderr)
        return 2
    for path in write_outputs(which, rows, out, parameter):
        print(path)
    print((out / "table.md").read_text())
    return 0


def _report(args: argparse.Namespace) -> int:
    """Tables and figures again from a results folder; or a Markdown file's results tables made
    again from their files (`--doc`); or one row per trial as a table file (`--format`)."""
    from swarm.experiment import batch
    from swarm.experiment.results import write_outputs

    configure("experiment", level=args.log_level)
    if args.doc:
        from swarm.experiment.tables import doc_table_blocks, refresh_doc_tables

        doc = Path(args.doc)
        doc.write_text(refresh_doc_tables(doc.read_text(), Path.cwd()))
        for kind, source in doc_table_blocks(doc.read_text()):
            print(f"{doc}: {kind} from {source}")
        return 0
    if args.out is None:
        raise ValueError("report needs --out FOLDER (a batch's results) or --doc FILE")
    out = Path(args.out)
    rows = batch.load_results(out / "results.jsonl")
    if args.format:
        from swarm.experiment.results import write_trials

        written = write_trials(rows, out / f"trials.{args.format}", args.format)
        print(f"{written}: {len(rows)} trials")
        return 0
    experiment = rows[0]["experiment"] if rows else ""
    parameter = experiment.removeprefix("sweep-") if experiment.startswith("sweep-") else None
    for path in write_outputs(experiment.split("-")[0], rows, out, parameter):
        print(path)
    return 0


def _sweeps(args: argparse.Namespace) -> int:
    """Every sweep under `--out` at a glance, as OUT/sweeps.md."""
    from swarm.control.params import ControllerParams
    from swarm.experiment.tables import sweeps_summary

    out = Path(args.out)
    table = sweeps_summary(out, ControllerParams().as_dict())
    (out / "sweeps.md").write_text(table)
    print(table)
    return 0


def _batch_options(settable: bool = True) -> argparse.ArgumentParser:
    """What every batch verb shares: where it writes, how it runs, its seed block."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--out", help="results folder (default results/<experiment>); resumable")
    p.add_argument("--workers", type=int, help="parallel trials (default: every core)")
    p.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="run the trials on a Dask scheduler (tcp://HOST:8786) or on Slurm (slurm, needs "
        "dask-jobqueue); default: a local Dask cluster of --workers processes",
    )
    p.add_argument(
        "--seeds",
        choices=list(SEED_BLOCKS),
        help="seed block (swarm/experiment/ledger.py; default: the sealed evaluation block for "
        "table2 and table3, tuning for the others). A batch on an evaluation block is refused "
        "from a dirty tree or from other code than the one that opened the block",
    )
    if settable:
        p.add_argument(
            "--set",
            action="append",
            metavar="NAME=VALUE",
            help="override a controller parameter or a scenario key (repeatable)",
        )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--record", action="store_true", help="record each trial run as a bag in OUT/bags/"
    )
    p.add_argument("--log-level", default="WARNING")
    return p


def add_experiment_command(sub: argparse._SubParsersAction) -> None:
    """The paper's experiments as batches, and their reports."""
    p = sub.add_parser("experiment", help="run the paper's experiments (E1-E5) as batches")
    verbs = p.add_subparsers(dest="which", required=True, metavar="VERB")
    batch = _batch_options()

    t2 = verbs.add_parser("table2", parents=[batch], help="E1: success vs team size (Table II)")
    t2.add_argument(
        "--rows",
        default="",
        help="of alone,governor,both,paper (the paper's robots with the method alone's "
        "supervisor; default: all four)",
    )
    t2.add_argument("--objects", default="torus,L")
    t2.add_argument("--sizes", help="team sizes (default n_min..20)")
    t2.add_argument("--per-band", type=int, help="trials per band instead of the paper's")
    t2.add_argument("--duration", type=float, default=600.0, help="simulated timeout (s)")
    t2.set_defaults(handler=_table2)

    t3 = verbs.add_parser("table3", parents=[batch], help="E2: tracking error (Table III)")
    t3.add_argument("--rows", default="alone,both,paper", help="of alone,governor,both,paper")
    t3.add_argument("--trials", type=int, default=10, help="trials per cell")
    t3.add_argument("--ablation", action="store_true", help="also with and without ċ")
    t3.add_argument("--duration", type=float, default=400.0, help="simulated timeout (s)")
    t3.set_defaults(handler=_table3)

    ab = verbs.add_parser(
        "ablation",
        parents=[_batch_options(settable=False)],
        help="every deviation from the paper alone, against the defaults",
    )
    ab.add_argument("--deviations", default="", help="which deviations (default: all)")
    ab.add_argument("--row", "--rows", default="both", help="the supervisor row it runs")
    ab.add_argument("--objects", default="torus,L")
    ab.add_argument("--per-band", type=int, default=36, help="trials per band")
    ab.add_argument("--duration", type=float, default=600.0, help="simulated timeout (s)")
    ab.set_defaults(handler=_ablation)

    fa = verbs.add_parser("faults", parents=[batch], help="E5: k robots fail mid-transport")
    fa.add_argument("--deviations", default="defaults", help="which deviations")
    fa.add_argument("--objects", default="torus,L")
    fa.add_argument(
        "--extra", "--sizes", default="1,2,3", help="robots beyond n_min (the team sizes)"
    )
    fa.add_argument("--trials", type=int, default=10, help="seeds per (n, k)")
    fa.add_argument("--duration", type=float, default=600.0, help="simulated timeout (s)")
    fa.set_defaults(handler=_faults)

    sw = verbs.add_parser(
        "sweep", parents=[batch], help="E3/E4: one parameter over values, or a grid of several"
    )
    sw.add_argument("--param", help="a controller parameter or scenario key")
    sw.add_argument("--values", help="comma-separated values")
    sw.add_argument(
        "--grid",
        action="append",
        metavar="NAME=V1,V2",
        help="an axis of a grid (repeatable; every combination runs): a controller parameter, "
        "a scenario key, or link.FIELD / link.KIND.FIELD (link.delay_ms=0,50,100)",
    )
    sw.add_argument("--objects", default="torus,L")
    sw.add_argument("--sizes", default="n_min,n_max,20", help="team sizes")
    sw.add_argument("--trials", type=int, default=5, help="trials per cell")
    sw.add_argument("--duration", type=float, default=600.0, help="simulated timeout (s)")
    sw.set_defaults(handler=_sweep)

    rp = verbs.add_parser("report", help="tables and figures again from results files")
    rp.add_argument("--out", help="a batch's results folder")
    rp.add_argument(
        "--doc", help="refresh the results tables of this Markdown file (run from the repository)"
    )
    rp.add_argument(
        "--format",
        choices=["csv", "parquet"],
        help="one row per trial as OUT/trials.csv or .parquet (parquet needs pyarrow)",
    )
    rp.add_argument("--log-level", default="WARNING")
    rp.set_defaults(handler=_report)

    ss = verbs.add_parser("sweeps", help="every sweep under a folder at a glance")
    ss.add_argument("--out", default="results", help="the folder holding sweep-* batches")
    ss.set_defaults(handler=_sweeps)
