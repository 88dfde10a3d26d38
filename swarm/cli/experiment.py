"""`swarm experiment`: the paper's experiments as batches, and their reports."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from swarm.log import configure
from swarm.run.ledger import SEED_BLOCKS


def _value(text: str) -> object:
    """A sweep value: JSON (numbers, true/false) or else a plain string (a rule's name)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _experiment(args: argparse.Namespace) -> int:
    from swarm.run import batch
    from swarm.run import experiments as ex
    from swarm.run.ledger import DEFAULT_BLOCK, SealedBlockError
    from swarm.run.results import write_outputs

    configure("experiment", level=args.log_level)
    out = Path(args.out or Path("results") / args.which)
    objects = [o for o in args.objects.split(",") if o]
    from dataclasses import fields

    from swarm.scenario.config import Scenario

    scenario_fields = {f.name for f in fields(Scenario)}
    overrides: dict[str, object] = {}  # controller parameters
    scenario: dict[str, object] = {}  # scenario keys (e.g. goal_correction=false)
    for item in args.set or []:
        name, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"--set wants NAME=VALUE, got {item!r}")
        (scenario if name in scenario_fields else overrides)[name] = _value(text)
    parameter = None
    kind = "sweep" if args.which == "ablation" else args.which
    block = args.seeds or DEFAULT_BLOCK.get(kind, "tuning")
    seed = ex.seed_base(block)
    supervisor_rows = [r for r in (args.rows or "").split(",") if r]
    if args.which == "table2":
        sizes = [int(n) for n in args.sizes.split(",")] if args.sizes else None
        per_band = None
        if args.per_band is not None:
            per_band = {(o, b): args.per_band for o in objects for b in ("small", "large")}
        trials = ex.table2_trials(
            objects,
            sizes,
            per_band,
            seed,
            args.duration or 600.0,
            overrides,
            scenario,
            rows=supervisor_rows or tuple(ex.SUPERVISOR_ROWS),
        )
    elif args.which == "table3":
        ff = (False, True) if args.ablation else None
        trials = ex.table3_trials(
            args.trials or 10,
            seed,
            ff,
            args.duration or 400.0,
            overrides,
            scenario,
            rows=supervisor_rows or ("alone", "both", "paper"),
        )
    elif args.which == "ablation":
        if overrides or scenario:
            raise ValueError("ablation runs each deviation against the defaults: no --set")
        deviations = [d for d in (args.deviations or "").split(",") if d]
        trials = ex.ablation_trials(
            objects,
            args.per_band or 36,
            seed,
            args.duration or 600.0,
            deviations or tuple(ex.DEVIATIONS),
            *(supervisor_rows[:1] or ["both"]),
        )
        if len(supervisor_rows) > 1:
            raise ValueError("ablation runs one supervisor row (--rows ROW)")
    elif args.which == "faults":
        trials = ex.faults_trials(
            objects,
            [int(e) for e in (args.sizes or "1,2,3").split(",")],
            args.trials or 10,
            seed,
            args.duration or 600.0,
            [d for d in (args.deviations or "defaults").split(",") if d],
            overrides,
            scenario,
        )
    elif args.which == "sweep":
        if not args.param or not args.values:
            raise ValueError("sweep needs --param NAME and --values V1,V2,...")
        parameter = args.param
        named = (args.sizes or "n_min,n_max,20").split(",")
        sweep_sizes: list[str | int] = [s if s.startswith("n_") else int(s) for s in named]
        values = [_value(v) for v in args.values.split(",")]
        trials = ex.sweep_trials(
            parameter,
            values,
            objects,
            sweep_sizes,
            args.trials or 5,
            seed,
            args.duration or 600.0,
            overrides,
            scenario,
        )
        out = Path(args.out or Path("results") / f"sweep-{parameter}")
    elif args.which == "sweeps":  # every sweep under --out at a glance
        from swarm.control.params import ControllerParams
        from swarm.run.tables import sweeps_summary

        table = sweeps_summary(out, ControllerParams().as_dict())
        (out / "sweeps.md").write_text(table)
        print(table)
        return 0
    elif args.doc:  # report --doc FILE: FILE's results tables made again from their files
        from swarm.run.tables import doc_table_blocks, refresh_doc_tables

        doc = Path(args.doc)
        doc.write_text(refresh_doc_tables(doc.read_text(), Path.cwd()))
        for kind, source in doc_table_blocks(doc.read_text()):
            print(f"{doc}: {kind} from {source}")
        return 0
    elif args.format:  # report --format csv|parquet: one row per trial
        from swarm.run.results import write_trials

        rows = batch.load_results(out / "results.jsonl")
        written = write_trials(rows, out / f"trials.{args.format}", args.format)
        print(f"{written}: {len(rows)} trials")
        return 0
    else:  # report: tables and figures again from what the results file holds
        rows = batch.load_results(out / "results.jsonl")
        experiment = rows[0]["experiment"] if rows else ""
        if experiment.startswith("sweep-"):
            parameter = experiment.removeprefix("sweep-")
        for path in write_outputs(experiment.split("-")[0], rows, out, parameter):
            print(path)
        return 0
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
        )
    except KeyboardInterrupt:
        print("interrupted: finished trials are kept; run the same command to resume")
        return 130
    except SealedBlockError as exc:
        print(f"swarm experiment: refused: {exc}", file=sys.stderr)
        return 2
    for path in write_outputs(args.which, rows, out, parameter):
        print(path)
    print((out / "table.md").read_text())
    return 0


def add_experiment_command(sub: argparse._SubParsersAction) -> None:
    """The paper's experiments as batches, and their reports."""
    p = sub.add_parser("experiment", help="run the paper's experiments (E1-E3) as batches")
    p.add_argument(
        "which", choices=["table2", "table3", "ablation", "faults", "sweep", "report", "sweeps"]
    )
    p.add_argument("--out", help="results folder (default results/<experiment>)")
    p.add_argument("--workers", type=int, help="parallel trials (default: every core)")
    p.add_argument(
        "--seeds",
        choices=list(SEED_BLOCKS),
        help="seed block (swarm/run/ledger.py; default: the sealed evaluation block for table2 "
        "and table3, tuning for sweeps and the ablation). A batch on an evaluation block is "
        "refused from a dirty tree or from other code than the one that opened the block",
    )
    p.add_argument(
        "--rows",
        help="table2/table3: rows, of alone,governor,both,paper (the paper's robots with the "
        "method alone's supervisor; default: all four for table2, alone,both,paper for "
        "table3); ablation: the one row it runs (default both)",
    )
    p.add_argument(
        "--deviations",
        help="ablation: which deviations (default: all); faults: which (default: defaults)",
    )
    p.add_argument(
        "--format",
        choices=["csv", "parquet"],
        help="report: one row per trial as trials.csv or trials.parquet (parquet needs pyarrow)",
    )
    p.add_argument(
        "--doc",
        help="report: refresh the results tables of this Markdown file (run from the repository)",
    )
    p.add_argument("--duration", type=float, help="simulated timeout per trial (s)")
    p.add_argument("--objects", default="torus,L")
    p.add_argument(
        "--sizes",
        help="table2: team sizes (default n_min..20); sweep: n_min,n_max,20; "
        "faults: robots beyond n_min (default 1,2,3)",
    )
    p.add_argument(
        "--per-band", type=int, help="table2: trials per band instead of the paper's; ablation: 36"
    )
    p.add_argument("--trials", type=int, help="trials per cell (table3: 10, sweep: 5, faults: 10)")
    p.add_argument("--ablation", action="store_true", help="table3: also with ċ feed-forward")
    p.add_argument("--param", help="sweep: controller parameter")
    p.add_argument("--values", help="sweep: comma-separated values")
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
    p.set_defaults(handler=_experiment)
