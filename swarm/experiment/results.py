"""What a batch leaves beside its results file: the tables and figures of its experiment
(`write_outputs`), and one row per trial for pandas and polars (`write_trials`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from swarm.experiment.figures import (
    load_trace,
    plot_object_paths,
    plot_robot_paths,
    plot_success_vs_n,
)
from swarm.experiment.tables import (
    ROW_ORDER,
    ablation_markdown,
    faults_markdown,
    row_of,
    sweep_markdown,
    table2_markdown,
    table3_markdown,
)

Row = dict[str, Any]


def write_outputs(
    experiment: str, rows: list[Row], folder: Path, parameter: str | None = None
) -> list[Path]:
    """The table (table.md) and figures of a batch, in FOLDER; returns what was written."""
    written = []
    if experiment == "ablation":
        (folder / "table.md").write_text(ablation_markdown(rows))
        written.append(folder / "table.md")
    elif experiment == "faults":
        (folder / "table.md").write_text(faults_markdown(rows))
        written.append(folder / "table.md")
    elif experiment == "table2":
        (folder / "table.md").write_text(table2_markdown(rows))
        plot_success_vs_n(rows, folder / "success_vs_n.png")
        written += [folder / "table.md", folder / "success_vs_n.png"]
    elif experiment == "table3":
        (folder / "table.md").write_text(table3_markdown(rows))
        written.append(folder / "table.md")
        # One trace per trajectory for the figures: the method alone with local closure, if run.
        best: dict[str, tuple[tuple[int, int, int], Path]] = {}
        for r in rows:
            trace_path = folder / "traces" / f"{r['id']}.json"
            if not trace_path.exists():
                continue
            labels = r["labels"]
            rank = (
                ROW_ORDER.get(row_of(r), 9),
                labels.get("closure", "local") != "local",
                bool(labels.get("feedforward")),
            )
            kind = labels["trajectory"]
            if kind not in best or rank < best[kind][0]:
                best[kind] = (rank, trace_path)
        traces = {kind: load_trace(path) for kind, (_, path) in best.items()}
        if traces:
            plot_object_paths(traces, folder / "fig11_object_paths.png")
            written.append(folder / "fig11_object_paths.png")
            kind = "linear" if "linear" in traces else next(iter(traces))
            plot_robot_paths(
                traces[kind], folder / "fig12_robot_paths.png", f"4 robots, torus, {kind}"
            )
            written.append(folder / "fig12_robot_paths.png")
    else:
        assert parameter is not None
        (folder / "table.md").write_text(sweep_markdown(rows, parameter))
        written.append(folder / "table.md")
    return written


# --- one row per trial, for pandas and polars ---------------------------------------------------

_NOT_METRICS = {"id", "experiment", "labels", "seed", "scenario", "controller"}


def trial_rows(rows: list[Row]) -> list[dict[str, Any]]:
    """One flat row per trial: id, experiment, seed, its labels, every scenario and controller
    key whose value varies in the batch (`scenario.` and `controller.` prefixed), and every
    metric of the run report (dicts flattened with a `.`: `regressions_by_cause.quorum`)."""
    varying: dict[str, list[str]] = {}
    for part in ("scenario", "controller"):
        keys = sorted({k for r in rows for k in r.get(part, {})})
        varying[part] = [
            k for k in keys if len({json.dumps(r.get(part, {}).get(k)) for r in rows}) > 1
        ]
    out = []
    for r in rows:
        flat: dict[str, Any] = {"id": r["id"], "experiment": r["experiment"], "seed": r["seed"]}
        flat.update({f"label.{k}": v for k, v in r.get("labels", {}).items()})
        for part, keys in varying.items():
            flat.update({f"{part}.{k}": _cell(r.get(part, {}).get(k)) for k in keys})
        for key, value in r.items():
            if key in _NOT_METRICS:
                continue
            if isinstance(value, dict):
                flat.update({f"{key}.{k}": _cell(v) for k, v in value.items()})
            else:
                flat[key] = _cell(value)
        out.append(flat)
    return out


def _cell(value: Any) -> Any:
    """A scalar for a table cell: lists and dicts as JSON text."""
    return json.dumps(value) if isinstance(value, list | dict | tuple) else value


def write_trials(rows: list[Row], path: Path, fmt: str) -> Path:
    """`trial_rows` as CSV, or as Parquet (needs the `parquet` extra: pyarrow)."""
    table = trial_rows(rows)
    columns = list(dict.fromkeys(k for row in table for k in row))
    if fmt == "csv":
        import csv

        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows(table)
        return path
    if fmt == "parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise ValueError(
                "--format parquet needs pyarrow: pip install 'swarm-caging[parquet]'"
            ) from None
        pq.write_table(pa.Table.from_pylist(table), path)
        return path
    raise ValueError(f"unknown table format {fmt!r}; known: csv, parquet")
