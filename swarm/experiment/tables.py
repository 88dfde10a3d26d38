"""Markdown tables from a batch's rows: Table II and III in the paper's format, the ablation of
every deviation, the sweeps; and the tables in documents, each made again from its results file
(`refresh_doc_tables`)."""

from __future__ import annotations

import json
import re
import statistics
from collections import defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from swarm.experiment.stats import (
    PAPER_TABLE2,
    PAPER_TABLE3,
    SHAPES_TARGET,
    fisher_exact,
    paper_successes,
    wilson,
)

Row = dict[str, Any]

ROW_ORDER = {"alone": 0, "governor": 1, "both": 2, "paper": 3}
ROW_NAMES = {
    "alone": "method alone",
    "governor": "+ governor",
    "both": "+ governor + goal correction",
    "paper": "the paper's robots",
}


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


def group_rows(rows: Iterable[Row], key: Callable[[Row], Any]) -> dict[Any, list[Row]]:
    out: dict[Any, list[Row]] = defaultdict(list)
    for r in rows:
        out[key(r)].append(r)
    return dict(out)


def object_order(obj: str) -> tuple[int, str]:
    """The paper's order: the torus, then the L, then anything else by name."""
    return ({"torus": 0, "L": 1}.get(obj, 2), obj)


def row_of(r: Row) -> str:
    """A trial's supervisor row; batches from before the rows existed ran with both."""
    return r["labels"].get("supervisor", "both")


def _rate(rows: list[Row]) -> str:
    """Successes k/n and their Wilson 95 % interval, two cells."""
    k, n = sum(bool(r["success"]) for r in rows), len(rows)
    lo, hi = wilson(k, n)
    return f"{k}/{n} ({100 * k / n:.0f} %) | {100 * lo:.0f}–{100 * hi:.0f} %"


def _causes(rows: list[Row]) -> str:
    """Regressions by cause, summed: no adjacent neighbour / quorum / global closure."""
    if not any("regressions_by_cause" in r for r in rows):
        return "–"
    totals = [
        sum((r.get("regressions_by_cause") or {}).get(c, 0) for r in rows)
        for c in ("no_adjacent", "quorum", "global_closure")
    ]
    return " / ".join(str(t) for t in totals)


def _escapes(rows: list[Row]) -> str:
    """Trials with an escape from the ring (ESCAPE_RULE); '–' for rows judged before it."""
    from swarm.supervisor.judge import ESCAPE_RULES

    if any(r.get("escape_rule") not in ESCAPE_RULES.values() for r in rows):
        return "–"
    return str(sum(1 for r in rows if (r.get("escapes") or 0) > 0))


def _lost(rows: list[Row]) -> int:
    return sum(bool(r.get("lost", r.get("escaped"))) for r in rows)


CAGE_COLUMNS = (
    "regressions: median (mean ± sd) | regressions: no adjacent / quorum / global "
    "| overlap ticks | trials with escapes | lost"
)


def _cage_cells(rows: list[Row]) -> str:
    """Regressions (median, mean; by cause), overlaps, trials with escapes, lost."""
    return (
        f"{_median(rows, 'mode_regressions')} ({_mean_sd(rows, 'mode_regressions', 1)}) "
        f"| {_causes(rows)} | {sum(r['overlaps'] for r in rows)} | {_escapes(rows)} "
        f"| {_lost(rows)}"
    )


def _header(columns: str) -> list[str]:
    n = columns.count("|") + 1
    return [f"| {columns} |", "|" + "---|" * n]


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
    lines = _header(
        "object | band | n | robots and supervisor | trials | success | Wilson 95 % | paper "
        f"| Fisher p | t success (s) | {CAGE_COLUMNS} | goal corrections "
        "| failures: final distance to goal (m, median)"
    )
    key = lambda r: (r["labels"]["object"], r["labels"]["band"], row_of(r))  # noqa: E731
    for (obj, band, sup), group in sorted(
        group_rows(rows, key).items(),
        key=lambda item: (
            object_order(item[0][0]),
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
            f"| {fisher} | {_median(group, 't_success')} "
            f"| {_cage_cells(group)} | {sum(r.get('goal_corrections') or 0 for r in group)} "
            f"| {_median([r for r in group if not r['success']], 'goal_distance', 2)} |"
        )
    return "\n".join(lines) + "\n"


def table2_sizes_markdown(rows: list[Row]) -> str:
    """Table II per team size and supervisor row."""
    lines = _header(
        "object | n | robots and supervisor | trials | success | Wilson 95 % | t closure "
        "| t success | regressions (median)"
    )
    key = lambda r: (r["labels"]["object"], r["labels"]["n"], row_of(r))  # noqa: E731
    for (obj, n, sup), group in sorted(
        group_rows(rows, key).items(),
        key=lambda item: (object_order(item[0][0]), item[0][1], ROW_ORDER.get(item[0][2], 9)),
    ):
        lines.append(
            f"| {obj} | {n} | {ROW_NAMES.get(sup, sup)} | {len(group)} | {_rate(group)} "
            f"| {_median(group, 't_first_closure')} | {_median(group, 't_success')} "
            f"| {_median(group, 'mode_regressions')} |"
        )
    return "\n".join(lines) + "\n"


def table3_markdown(rows: list[Row]) -> str:
    """Table III: four robots on the torus along two trajectories, by row and closure rule: the
    error against the nominal, time-based reference c(t) as MSE, RMSE, mean |e| and cross-track
    RMS, beside the paper's figure, and the time to the goal against the nominal time."""
    lines = _header(
        "trajectory | robots and supervisor | closure | ċ feed-forward | trials | success "
        "| Wilson 95 % | MSE (m²) | RMSE (m) | mean abs error (m) | cross-track RMS (m) "
        "| paper 'MSE (m)' | time to goal / nominal (s) "
        "| regressions: median (mean ± sd) | overlap ticks | trials with escapes | lost"
    )

    def key(r: Row) -> tuple[Any, ...]:
        lab = r["labels"]
        return (
            lab["trajectory"],
            ROW_ORDER.get(row_of(r), 9),
            row_of(r),
            lab.get("closure", "global" if r["scenario"].get("global_closure") else "local"),
            # what the robots ran (a --set of it is not in the labels)
            r.get("controller", {}).get("feedforward", lab.get("feedforward", False)),
        )

    for (kind, _, sup, closure, ff), group in sorted(group_rows(rows, key).items()):
        lines.append(
            f"| {kind} | {ROW_NAMES.get(sup, sup)} | {closure} | {'on' if ff else 'off'} "
            f"| {len(group)} | {_rate(group)} "
            f"| {_mean_sd(group, 'mse_nominal')} | {_mean_sd(group, 'rmse_nominal')} "
            f"| {_mean_sd(group, 'mean_error_nominal')} | {_mean_sd(group, 'crosstrack_rms')} "
            f"| {PAPER_TABLE3.get(kind, '–')} "
            f"| {_median(group, 't_goal')} / {_median(group, 't_goal_nominal')} "
            f"| {_median(group, 'mode_regressions')} ({_mean_sd(group, 'mode_regressions', 1)}) "
            f"| {sum(r['overlaps'] for r in group)} | {_escapes(group)} | {_lost(group)} |"
        )
    return "\n".join(lines) + "\n"


def ablation_markdown(rows: list[Row]) -> str:
    """Every deviation from the paper against the defaults, per object, on the same seeds."""
    lines = _header(
        "deviation | object | trials | success | Wilson 95 % | Fisher p vs defaults "
        f"| t success (s) | {CAGE_COLUMNS}"
    )
    groups = group_rows(rows, lambda r: (r["labels"]["deviation"], r["labels"]["object"]))
    order = list(dict.fromkeys(r["labels"]["deviation"] for r in rows))
    if "defaults" in order:
        order.remove("defaults")
        order.insert(0, "defaults")
    for (dev, obj), group in sorted(
        groups.items(), key=lambda item: (object_order(item[0][1]), order.index(item[0][0]))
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


def faults_markdown(rows: list[Row]) -> str:
    """E5: success when k of n robots fail during TRANSPORT, per object and deviation (all cells
    together), then per (n, k); the deviations of a batch ran the same seeds and faults."""
    lines = _header(
        "object | deviation | n | k | trials | success | Wilson 95 % | Fisher p vs defaults "
        f"| t success (s) | {CAGE_COLUMNS}"
    )
    order = list(dict.fromkeys(r["labels"]["deviation"] for r in rows))
    if "defaults" in order:
        order.remove("defaults")
        order.insert(0, "defaults")

    def line(obj: str, dev: str, ns: str, ks: str, group: list[Row], base: list[Row] | None) -> str:
        k = sum(bool(r["success"]) for r in group)
        fisher = "–"
        if base is not None and dev != "defaults":
            kb = sum(bool(r["success"]) for r in base)
            fisher = f"{fisher_exact(k, len(group), kb, len(base)):.2g}"
        return (
            f"| {obj} | {dev} | {ns} | {ks} | {len(group)} | {_rate(group)} | {fisher} "
            f"| {_median(group, 't_success')} | {_cage_cells(group)} |"
        )

    lab = lambda r, *keys: tuple(r["labels"][k] for k in keys)  # noqa: E731
    whole = group_rows(rows, lambda r: lab(r, "object", "deviation"))
    for (obj, dev), group in sorted(
        whole.items(), key=lambda item: (object_order(item[0][0]), order.index(item[0][1]))
    ):
        ns = sorted({r["labels"]["n"] for r in group})
        ks = sorted({r["labels"]["k"] for r in group})
        base = whole.get((obj, "defaults"))
        lines.append(line(obj, dev, f"{ns[0]}–{ns[-1]}", f"{ks[0]}–{ks[-1]}", group, base))
    cells = group_rows(rows, lambda r: lab(r, "object", "n", "k", "deviation"))
    for (obj, n, k, dev), group in sorted(
        cells.items(),
        key=lambda item: (
            object_order(item[0][0]),
            item[0][1],
            item[0][2],
            order.index(item[0][3]),
        ),
    ):
        lines.append(line(obj, dev, str(n), str(k), group, cells.get((obj, n, k, "defaults"))))
    return "\n".join(lines) + "\n"


def sweep_markdown(rows: list[Row], parameter: str) -> str:
    """E3/E4: success per value of the sweep's axes (`parameter`, or `A+B` for a grid), object
    and team size."""
    axes = parameter.split("+")
    lines = _header(
        f"{' | '.join(axes)} | object | n | trials | success | Wilson 95 % | t closure "
        "| t success | regressions | overlap ticks"
    )

    def key(r: Row) -> tuple[Any, ...]:
        labels = r["labels"]
        return (*(str(labels[a]) for a in axes), labels["object"], labels["n"])

    for cell, group in sorted(group_rows(rows, key).items()):
        lines.append(
            f"| {' | '.join(str(v) for v in cell)} | {len(group)} | {_rate(group)} "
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
        axes = parameter.split("+")  # a grid's axes
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        cells = list(dict.fromkeys(tuple(r["labels"][a] for a in axes) for r in rows))
        for cell in cells:  # in run order
            group = [r for r in rows if tuple(r["labels"][a] for a in axes) == cell]
            wins = sum(bool(r["success"]) for r in group)
            regressions = statistics.fmean(r["mode_regressions"] or 0 for r in group)
            value = " / ".join(str(v) for v in cell)
            default = "yes" if len(axes) == 1 and defaults.get(parameter) == cell[0] else ""
            lines.append(
                f"| `{parameter}` | {value} | {wins}/{len(group)} | {regressions:.1f} "
                f"| {_median(group, 't_success')} | {sum(r['overlaps'] for r in group)} "
                f"| {default} |"
            )
    return "\n".join(lines) + "\n"


# --- the headline at a glance -------------------------------------------------------------------

SUMMARY_ROWS = ("alone", "paper")  # the rows the summary shows (the full tables show them all)


def _provenance_cells(folder: Path) -> str:
    """A batch folder's seed block(s) and commit(s), from its batches.jsonl."""
    batches = [json.loads(line) for line in (folder / "batches.jsonl").read_text().splitlines()]
    blocks = sorted({b.get("seeds") or "?" for b in batches})
    commits = sorted(
        {(b.get("provenance") or b.get("machine") or {}).get("commit", "")[:7] for b in batches}
    )
    return f"{', '.join(blocks)} | {', '.join(commits)}"


def batch_progress(folder: Path) -> tuple[int, int]:
    """(trials in FOLDER/results.jsonl, trials its last batch asked for); a batch that has not
    yet recorded itself (still running) counts as one trial short."""
    from swarm.experiment.records import read_records

    batches = read_records(folder / "batches.jsonl")
    done = len({r["id"] for r in read_records(folder / "results.jsonl")})
    return done, batches[-1]["trials"] if batches else done + 1  # no record yet: running


def _summary_table2(rows: list[Row], where: str) -> list[str]:
    """The summary's lines of a Table II batch: success per object, band and row."""
    out = []
    groups = group_rows(rows, lambda r: (r["labels"]["object"], r["labels"]["band"], row_of(r)))
    for (obj, band, sup), group in sorted(
        groups.items(),
        key=lambda i: (object_order(i[0][0]), i[0][1] != "small", ROW_ORDER[i[0][2]]),
    ):
        k, n = sum(bool(r["success"]) for r in group), len(group)
        goal = PAPER_TABLE2.get((obj, band))
        label = f"{100 * goal:.0f} %" if goal is not None else ""
        if goal is None:
            goal = SHAPES_TARGET[band]
            label = f"(≥ {100 * goal:.0f} %)"
        cut = "n ≤ n_max" if band == "small" else "n > n_max"
        out.append(
            f"| Table II | {obj}, {cut} | {ROW_NAMES[sup]} | {_rate(group)} | success "
            f"| {label} | {'yes' if k >= goal * n - 1e-9 else 'no'} | {where} |"
        )
    return out


def _summary_table3(rows: list[Row], where: str) -> list[str]:
    """The summary's lines of a Table III batch: RMSE against the nominal reference per row."""
    out = []
    groups = group_rows(
        rows, lambda r: (r["labels"]["trajectory"], row_of(r), r["labels"]["closure"])
    )
    for (kind, sup, closure), group in sorted(
        groups.items(), key=lambda i: (i[0][0], ROW_ORDER[i[0][1]], i[0][2])
    ):
        rmse = statistics.fmean(_values(group, "rmse_nominal"))
        paper = PAPER_TABLE3[kind]
        out.append(
            f"| Table III | {kind}, {closure} closure | {ROW_NAMES[sup]} | {_rate(group)} "
            f"| RMSE {rmse:.3f} m | {paper} m | {'yes' if rmse <= paper else 'no'} | {where} |"
        )
    return out


def summary_markdown(root: Path) -> str:
    """Every headline number in one table: for each batch folder under ROOT, its Table II bands
    or Table III rows of SUMMARY_ROWS, with the Wilson interval, the paper's figure (or the
    project's target for other objects), whether it is met, the seed block, commit and folder."""
    from swarm.experiment.batch import load_results

    lines = _header(
        "experiment | case | robots and supervisor | success | Wilson 95 % | measure "
        "| paper (target) | met | seed block | commit | folder"
    )
    folders = sorted(p.parent for p in root.glob("*/results.jsonl"))
    if not folders:
        raise ValueError(f"no results folders in {root}")
    pending = []
    batches = []
    for folder in folders:
        done, wanted = batch_progress(folder)
        if done < wanted:
            pending.append(f"`{folder.name}` ({done} of {wanted} trials)")
            continue
        rows = [r for r in load_results(folder / "results.jsonl") if row_of(r) in SUMMARY_ROWS]
        experiment = rows[0]["experiment"] if rows else ""
        first = min((object_order(r["scenario"]["object"]) for r in rows), default=(9, ""))
        batches.append(((experiment != "table2", first, folder.name), folder, rows, experiment))
    for _, folder, rows, experiment in sorted(batches, key=lambda b: b[0]):
        where = f"{_provenance_cells(folder)} | `{folder.name}`"
        if experiment == "table2":
            lines += _summary_table2(rows, where)
        elif experiment == "table3":
            lines += _summary_table3(rows, where)
    if pending:
        lines += ["", "Not finished, and so in no table yet: " + ", ".join(pending) + "."]
    return "\n".join(lines) + "\n"


# --- tables in documents -------------------------------------------------------------------------


# A table in a Markdown document made from a results file, between these two comments:
#   <!-- results: KIND PATH -->  ...  <!-- /results -->
# KIND names a generator in DOC_TABLES and PATH its results file or folder (relative to the
# repository). Refreshing the document rewrites every such block; a test checks that none
# differs from its file.


def _from_file(table: Callable[[list[Row]], str]) -> Callable[[Path], str]:
    def make(path: Path) -> str:
        from swarm.experiment.batch import load_results

        if not path.is_file():
            raise ValueError(f"no results file {path}")
        return table(load_results(path))

    return make


def _sweep(rows: list[Row]) -> str:
    """One sweep's or grid's table, its axes read from the experiment's name (`sweep-A+B`)."""
    if not rows:
        raise ValueError("no rows")
    return sweep_markdown(rows, rows[0]["experiment"].removeprefix("sweep-"))


def _sweeps(folder: Path) -> str:
    from swarm.control.params import ControllerParams

    if not folder.is_dir():
        raise ValueError(f"no results folder {folder}")
    return sweeps_summary(folder, ControllerParams().as_dict())


def _summary(folder: Path) -> str:
    if not folder.is_dir():
        raise ValueError(f"no results folder {folder}")
    return summary_markdown(folder)


DOC_TABLES: dict[str, Callable[[Path], str]] = {
    "table2": _from_file(table2_bands_markdown),
    "table2-sizes": _from_file(table2_sizes_markdown),
    "table3": _from_file(table3_markdown),
    "ablation": _from_file(ablation_markdown),
    "faults": _from_file(faults_markdown),
    "sweep": _from_file(_sweep),  # one sweep's or grid's results file
    "sweeps": _sweeps,  # PATH: a folder holding sweep-*/results.jsonl
    "summary": _summary,  # PATH: a headline's folder of batch folders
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
