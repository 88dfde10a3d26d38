"""The figures of a batch: success against team size, Fig. 11's object paths and Fig. 12's robot
paths (matplotlib, imported only when a figure is drawn)."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

from swarm.experiment.stats import wilson
from swarm.experiment.tables import (
    ROW_NAMES,
    ROW_ORDER,
    group_rows,
    object_order,
    row_of,
)

Row = dict[str, Any]

MODE_COLOURS = {0: "#9e9e9e", 1: "#1f77b4", 2: "#2ca02c", -1: "#d62728"}
MODE_NAMES = {0: "APPROACH", 1: "SURROUND", 2: "TRANSPORT"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_success_vs_n(rows: list[Row], path: Path) -> None:
    """Success rate (with Wilson intervals) against team size, one curve per object."""
    from swarm.experiment.trials import team_sizes

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    colours: dict[str, str] = {}
    groups = group_rows(rows, lambda r: (r["labels"]["object"], row_of(r)))
    for (obj, sup), group in sorted(
        groups.items(), key=lambda item: (object_order(item[0][0]), ROW_ORDER.get(item[0][1], 9))
    ):
        by_n = sorted(group_rows(group, lambda r: r["labels"]["n"]).items())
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
