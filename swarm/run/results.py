"""Tables and figures from a batch's results file: Table II and III in the paper's format, with
Wilson intervals and Fisher's exact test against the paper's counts, the ablation of every
deviation, and the figures (success vs team size, Fig. 11 paths, Fig. 12 robot paths)."""

from __future__ import annotations

import itertools
import json
import math
import re
import statistics
from collections import defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

Row = dict[str, Any]

PAPER_TABLE2 = {
    ("torus", "small"): 1.00,
    ("torus", "large"): 0.90,
    ("L", "small"): 1.00,
    ("L", "large"): 0.95,
}
# The paper's trial counts per band (docs/EXPERIMENTS.md, E1); its successes are rate × trials.
PAPER_TRIALS = {
    ("torus", "small"): 63,
    ("torus", "large"): 40,
    ("L", "small"): 70,
    ("L", "large"): 80,
}
PAPER_TABLE3 = {"linear": 0.33, "sinusoidal": 0.38}
MODE_COLOURS = {0: "#9e9e9e", 1: "#1f77b4", 2: "#2ca02c", -1: "#d62728"}
MODE_NAMES = {0: "APPROACH", 1: "SURROUND", 2: "TRANSPORT"}
ROW_ORDER = {"alone": 0, "governor": 1, "both": 2}
ROW_NAMES = {
    "alone": "method alone",
    "governor": "+ governor",
    "both": "+ governor + goal correction",
}
Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson(successes: int, trials: int) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if trials == 0:
        return (0.0, 1.0)
    p, n, z2 = successes / trials, trials, Z95**2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half))


def fisher_exact(a: int, n_a: int, b: int, n_b: int) -> float:
    """Two-sided Fisher's exact p for successes a of n_a against b of n_b: the probability,
    given the margins, of a table at most as likely as the one seen."""
    k, n = a + b, n_a + n_b

    def prob(x: int) -> float:
        return math.comb(n_a, x) * math.comb(n_b, k - x) / math.comb(n, k)

    seen = prob(a)
    lo, hi = max(0, k - n_b), min(k, n_a)
    return min(1.0, sum(p for x in range(lo, hi + 1) if (p := prob(x)) <= seen * (1 + 1e-7)))


def paper_successes(obj: str, band: str) -> tuple[int, int] | None:
    """The paper's (successes, trials) in a band of Table II, or None for our own objects."""
    if (obj, band) not in PAPER_TRIALS:
        return None
    n = PAPER_TRIALS[(obj, band)]
    return round(PAPER_TABLE2[(obj, band)] * n), n


def _values(rows: Iterable[Row], key: str) -> list[Any]:
    return [r[key] for r in rows if r.get(key) is not None]


def _median(rows: Iterable[Row], key: str, digits: int = 1) -> str:
    vals = _values(rows, key)
    return f"{statistics.median(vals):.{digits}f}" if vals else "–"


def _mean_sd(rows: Iterable[Row], key: str, digits: int = 3) -> str:
    vals = _values(rows, key)
    if not vals:
        return "–"
    sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return f"{statistics.fmean(vals):.{digits}f} ± {sd:.{digits}f}"


def _max(rows: Iterable[Row], key: str, digits: int = 2) -> str:
    vals = _values(rows, key)
    return f"{max(vals):.{digits}f}" if vals else "–"


def _group(rows: Iterable[Row], key: Callable[[Row], Any]) -> dict[Any, list[Row]]:
    out: dict[Any, list[Row]] = defaultdict(list)
    for r in rows:
        out[key(r)].append(r)
    return dict(out)


def _object_order(obj: str) -> tuple[int, str]:
    """The paper's order: the torus, then the L, then anything else by name."""
    return ({"torus": 0, "L": 1}.get(obj, 2), obj)


def _row_of(r: Row) -> str:
    """A trial's supervisor row; batches from before the rows existed ran with both."""
    return r["labels"].get("supervisor", "both")


def _rate(rows: list[Row]) -> str:
    k, n = sum(bool(r["success"]) for r in rows), len(rows)
    lo, hi = wilson(k, n)
    return f"{k}/{n} | {100 * k / n:.0f} % | {100 * lo:.0f}–{100 * hi:.0f} %"


def _causes(rows: list[Row]) -> str:
    """Regressions by cause, summed: no adjacent neighbour / quorum / global closure."""
    if not any("regressions_by_cause" in r for r in rows):
        return "–"
    totals = [
        sum((r.get("regressions_by_cause") or {}).get(c, 0) for r in rows)
        for c in ("no_adjacent", "quorum", "global_closure")
    ]
    return " / ".join(str(t) for t in totals)


def _cage_cells(rows: list[Row]) -> str:
    """Regressions (median, mean; by cause), overlaps, lost, escapes and how far (max)."""
    escaped_trials = sum(1 for r in rows if (r.get("escapes") or 0) > 0)
    return (
        f"{_median(rows, 'mode_regressions')} ({_mean_sd(rows, 'mode_regressions', 1)}) "
        f"| {_causes(rows)} "
        f"| {sum(r['overlaps'] for r in rows)} | {sum(bool(r['escaped']) for r in rows)} "
        f"| {escaped_trials} | {_max(rows, 'max_escape')}"
    )


def table2_markdown(rows: list[Row]) -> str:
    """Table II: success per object, band and supervisor row, then per team size."""
    return (
        table2_bands_markdown(rows)
        + "\nPer team size (medians over the trials; times in simulated seconds from the start):"
        + "\n\n"
        + table2_sizes_markdown(rows)
    )


def table2_bands_markdown(rows: list[Row]) -> str:
    """Table II: success per object, band (n ≤ n_max, n > n_max) and supervisor row, beside the
    paper with Fisher's exact p."""
    lines = [
        "| object | band | n | supervisor | trials | success | rate | Wilson 95 % | paper "
        "| Fisher p | t closure (s) | t success (s) | regressions: median (mean ± sd) "
        "| regressions: no adjacent / quorum / global | overlap ticks | lost "
        "| trials with escapes | max escape (m) | goal corrections "
        "| failures: final distance to goal (m, median) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    key = lambda r: (r["labels"]["object"], r["labels"]["band"], _row_of(r))  # noqa: E731
    for (obj, band, sup), group in sorted(
        _group(rows, key).items(),
        key=lambda item: (
            _object_order(item[0][0]),
            item[0][1] != "small",
            ROW_ORDER.get(item[0][2], 9),
        ),
    ):
        ns = sorted({r["labels"]["n"] for r in group})
        label = "n ≤ n_max" if band == "small" else "n > n_max"
        paper = paper_successes(obj, band)
        k = sum(bool(r["success"]) for r in group)
        fisher = "–" if paper is None else f"{fisher_exact(k, len(group), *paper):.2g}"
        lines.append(
            f"| {obj} | {label} | {ns[0]}–{ns[-1]} | {ROW_NAMES.get(sup, sup)} | {len(group)} "
            f"| {_rate(group)} "
            f"| {'–' if paper is None else f'{100 * paper[0] / paper[1]:.0f} % of {paper[1]}'} "
            f"| {fisher} | {_median(group, 't_first_closure')} | {_median(group, 't_success')} "
            f"| {_cage_cells(group)} | {sum(r.get('goal_corrections') or 0 for r in group)} "
            f"| {_median([r for r in group if not r['success']], 'goal_distance', 2)} |"
        )
    return "\n".join(lines) + "\n"


def table2_sizes_markdown(rows: list[Row]) -> str:
    """Table II per team size and supervisor row."""
    lines = [
        "| object | n | supervisor | trials | success | rate | Wilson 95 % | t closure "
        "| t success | regressions (median) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    key = lambda r: (r["labels"]["object"], r["labels"]["n"], _row_of(r))  # noqa: E731
    for (obj, n, sup), group in sorted(
        _group(rows, key).items(),
        key=lambda item: (_object_order(item[0][0]), item[0][1], ROW_ORDER.get(item[0][2], 9)),
    ):
        lines.append(
            f"| {obj} | {n} | {ROW_NAMES.get(sup, sup)} | {len(group)} | {_rate(group)} "
            f"| {_median(group, 't_first_closure')} | {_median(group, 't_success')} "
            f"| {_median(group, 'mode_regressions')} |"
        )
    return "\n".join(lines) + "\n"


def table3_markdown(rows: list[Row]) -> str:
    """Table III: four robots on the torus along two trajectories, by supervisor row and closure
    rule: errors against the time-based (nominal) reference beside those against the reference
    as the governor held it, and the time to the goal against the nominal time."""
    lines = [
        "| trajectory | supervisor | closure | ċ feed-forward | trials | success | rate "
        "| Wilson 95 % | RMSE nominal (m) | RMSE held (m) | paper 'MSE (m)' | cross-track RMS (m) "
        "| time to goal (s) | nominal time (s) | t closure (s) | regressions: median (mean ± sd) "
        "| regressions: no adjacent / quorum / global | overlap ticks | lost "
        "| trials with escapes | max escape (m) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def key(r: Row) -> tuple[Any, ...]:
        lab = r["labels"]
        return (
            lab["trajectory"],
            ROW_ORDER.get(_row_of(r), 9),
            _row_of(r),
            lab.get("closure", "global" if r["scenario"].get("global_closure") else "local"),
            lab.get("feedforward", False),
        )

    for (kind, _, sup, closure, ff), group in sorted(_group(rows, key).items()):
        lines.append(
            f"| {kind} | {ROW_NAMES.get(sup, sup)} | {closure} | {'on' if ff else 'off'} "
            f"| {len(group)} | {_rate(group)} "
            f"| {_mean_sd(group, 'rmse_nominal')} | {_mean_sd(group, 'rmse')} "
            f"| {PAPER_TABLE3.get(kind, '–')} | {_mean_sd(group, 'crosstrack_rms')} "
            f"| {_median(group, 't_goal')} | {_median(group, 't_goal_nominal')} "
            f"| {_median(group, 't_first_closure')} | {_cage_cells(group)} |"
        )
    return "\n".join(lines) + "\n"


def ablation_markdown(rows: list[Row]) -> str:
    """Every deviation from the paper against the defaults, per object, on the same seeds."""
    lines = [
        "| deviation | object | trials | success | rate | Wilson 95 % | Fisher p vs defaults "
        "| t success (s) | regressions: median (mean ± sd) "
        "| regressions: no adjacent / quorum / global | overlap ticks | lost "
        "| trials with escapes | max escape (m) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups = _group(rows, lambda r: (r["labels"]["deviation"], r["labels"]["object"]))
    order = list(dict.fromkeys(r["labels"]["deviation"] for r in rows))
    if "defaults" in order:
        order.remove("defaults")
        order.insert(0, "defaults")
    for (dev, obj), group in sorted(
        groups.items(), key=lambda item: (_object_order(item[0][1]), order.index(item[0][0]))
    ):
        base = groups.get(("defaults", obj))
        k = sum(bool(r["success"]) for r in group)
        fisher = "–"
        if base is not None and dev != "defaults":
            kb = sum(bool(r["success"]) for r in base)
            fisher = f"{fisher_exact(k, len(group), kb, len(base)):.2g}"
        lines.append(
            f"| {dev} | {obj} | {len(group)} | {_rate(group)} | {fisher} "
            f"| {_median(group, 't_success')} | {_cage_cells(group)} |"
        )
    return "\n".join(lines) + "\n"


def sweep_markdown(rows: list[Row], parameter: str) -> str:
    """E3: success per parameter value, object and team size."""
    lines = [
        f"| {parameter} | object | n | trials | success | rate | Wilson 95 % | t closure "
        "| t success | regressions | overlap ticks |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    key = lambda r: (str(r["labels"][parameter]), r["labels"]["object"], r["labels"]["n"])  # noqa: E731
    for (value, obj, n), group in sorted(_group(rows, key).items()):
        lines.append(
            f"| {value} | {obj} | {n} | {len(group)} | {_rate(group)} "
            f"| {_median(group, 't_first_closure')} | {_median(group, 't_success')} "
            f"| {_mean_sd(group, 'mode_regressions', 1)} | {sum(r['overlaps'] for r in group)} |"
        )
    return "\n".join(lines) + "\n"


def sweeps_summary(folder: Path, defaults: dict[str, Any]) -> str:
    """E3 at a glance: one row per value of every sweep under FOLDER (`sweep-*/results.jsonl`),
    pooled over its cells, marking the value `defaults` (the controller's) holds."""
    lines = [
        "| parameter | value | success | mean regressions per trial | median t success (s) "
        "| overlap ticks | default |",
        "|---|---|---|---|---|---|---|",
    ]
    for path in sorted(folder.glob("sweep-*/results.jsonl")):
        parameter = path.parent.name.removeprefix("sweep-")
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        values = list(dict.fromkeys(r["labels"][parameter] for r in rows))  # in run order
        for value in values:
            group = [r for r in rows if r["labels"][parameter] == value]
            wins = sum(bool(r["success"]) for r in group)
            regressions = statistics.fmean(r["mode_regressions"] or 0 for r in group)
            default = "yes" if defaults.get(parameter) == value else ""
            lines.append(
                f"| `{parameter}` | {value} | {wins}/{len(group)} | {regressions:.1f} "
                f"| {_median(group, 't_success')} | {sum(r['overlaps'] for r in group)} "
                f"| {default} |"
            )
    return "\n".join(lines) + "\n"


# --- figures -------------------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_success_vs_n(rows: list[Row], path: Path) -> None:
    """Success rate (with Wilson intervals) against team size, one curve per object."""
    from swarm.run.experiments import team_sizes

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    colours: dict[str, str] = {}
    groups = _group(rows, lambda r: (r["labels"]["object"], _row_of(r)))
    for (obj, sup), group in sorted(
        groups.items(), key=lambda item: (_object_order(item[0][0]), ROW_ORDER.get(item[0][1], 9))
    ):
        by_n = sorted(_group(group, lambda r: r["labels"]["n"]).items())
        ns = [n for n, _ in by_n]
        k = [sum(bool(r["success"]) for r in g) for _, g in by_n]
        t = [len(g) for _, g in by_n]
        rate = [a / b for a, b in zip(k, t, strict=True)]
        ci = [wilson(a, b) for a, b in zip(k, t, strict=True)]
        err = [
            [r - lo for r, (lo, _) in zip(rate, ci, strict=True)],
            [hi - r for r, (_, hi) in zip(rate, ci, strict=True)],
        ]
        style = {"alone": "-", "governor": "--", "both": ":"}.get(sup, "-")
        line = ax.errorbar(
            ns,
            rate,
            yerr=err,
            marker="o",
            capsize=3,
            ls=style,
            color=colours.get(obj),
            label=f"{obj}, {ROW_NAMES.get(sup, sup)}",
        )
        if obj not in colours:
            colours[obj] = line[0].get_color()
            ax.axvline(team_sizes(obj)[1] + 0.5, color=colours[obj], ls=":", lw=1)
    ax.set_xlabel("team size n (dotted: n_max)")
    ax.set_ylabel("success rate (95 % Wilson)")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def load_trace(path: Path) -> list[dict[str, Any]]:
    return json.loads(path.read_text())


def plot_object_paths(traces: dict[str, list[dict[str, Any]]], path: Path) -> None:
    """Fig. 11: the object's reference against its actual path, one panel per trajectory."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(traces), figsize=(6 * len(traces), 4), squeeze=False)
    for ax, (name, trace) in zip(axes[0], sorted(traces.items()), strict=True):
        ref = [row["reference"] for row in trace if row["reference"] is not None]
        obj = [row["object"][:2] for row in trace]
        ax.plot([p[0] for p in obj], [p[1] for p in obj], color="#d62728", label="object (actual)")
        if ref:
            ax.plot([p[0] for p in ref], [p[1] for p in ref], "k--", lw=1, label="reference c(t)")
        ax.set_title(name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_robot_paths(trace: list[dict[str, Any]], path: Path, title: str = "") -> None:
    """Fig. 12: every robot's path, coloured by its mode, and the object's path."""
    plt = _pyplot()
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(6, 6))
    robots = sorted({k for row in trace for k in row["robots"]})
    for key in robots:
        pts = [
            (row["robots"][key][0], row["robots"][key][1], row["robots"][key][2])
            for row in trace
            if key in row["robots"]
        ]
        segs = [[(a[0], a[1]), (b[0], b[1])] for a, b in itertools.pairwise(pts)]
        colours = [MODE_COLOURS.get(int(b[2]), "k") for b in pts[1:]]
        ax.add_collection(LineCollection(segs, colors=colours, linewidths=1.2))
        ax.plot(pts[0][0], pts[0][1], "o", color="k", ms=3)
    obj = [row["object"][:2] for row in trace]
    ax.plot([p[0] for p in obj], [p[1] for p in obj], color="#d62728", lw=2, label="object")
    for mode, name in MODE_NAMES.items():
        ax.plot([], [], color=MODE_COLOURS[mode], label=name)
    ax.autoscale()
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_title(title or "robot paths by mode")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_outputs(
    experiment: str, rows: list[Row], folder: Path, parameter: str | None = None
) -> list[Path]:
    """The table (table.md) and figures of a batch, in FOLDER; returns what was written."""
    written = []
    if experiment == "ablation":
        (folder / "table.md").write_text(ablation_markdown(rows))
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
                ROW_ORDER.get(_row_of(r), 9),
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


# --- tables in documents -------------------------------------------------------------------------


# A table in a Markdown document made from a results file, between these two comments:
#   <!-- results: KIND PATH -->  ...  <!-- /results -->
# KIND names a generator in DOC_TABLES and PATH its results file or folder (relative to the
# repository). Refreshing the document rewrites every such block; a test checks that none
# differs from its file.


def _from_file(table: Callable[[list[Row]], str]) -> Callable[[Path], str]:
    def make(path: Path) -> str:
        from swarm.run.experiments import load_results

        if not path.is_file():
            raise ValueError(f"no results file {path}")
        return table(load_results(path))

    return make


def _sweeps(folder: Path) -> str:
    from swarm.control.params import ControllerParams

    if not folder.is_dir():
        raise ValueError(f"no results folder {folder}")
    return sweeps_summary(folder, ControllerParams().as_dict())


DOC_TABLES: dict[str, Callable[[Path], str]] = {
    "table2": _from_file(table2_bands_markdown),
    "table2-sizes": _from_file(table2_sizes_markdown),
    "table3": _from_file(table3_markdown),
    "ablation": _from_file(ablation_markdown),
    "sweeps": _sweeps,  # PATH: a folder holding sweep-*/results.jsonl
}
_BLOCK = re.compile(
    r"(<!-- results: (?P<kind>[\w-]+) (?P<path>\S+) -->\n)(?P<body>.*?)(<!-- /results -->)",
    re.DOTALL,
)


def refresh_doc_tables(text: str, root: Path) -> str:
    """`text` with every results block made again from its results file."""

    def block(m: re.Match[str]) -> str:
        kind = m["kind"]
        if kind not in DOC_TABLES:
            raise ValueError(f"unknown results table {kind!r}; known: {', '.join(DOC_TABLES)}")
        try:
            table = DOC_TABLES[kind](root / m["path"])
        except ValueError as exc:
            raise ValueError(f"results table {kind} {m['path']}: {exc}") from exc
        return m[1] + "\n" + table + "\n" + m[5]

    return _BLOCK.sub(block, text)


def doc_table_blocks(text: str) -> list[tuple[str, str]]:
    """(kind, path) of every results block in `text`."""
    return [(m["kind"], m["path"]) for m in _BLOCK.finditer(text)]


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
