"""A run's report (its seed, every parameter, the results) and its per-tick trace, as files."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarm.scenario.config import Scenario


# The run report's keys a person reads first: `swarm run` and `swarm up` print them at the end.
SUMMARY_KEYS = (
    "success",
    "phase",
    "t_first_closure",
    "t_all_transport",
    "t_success",
    "rmse",
    "overlaps",
    "min_robot_gap",
    "mode_regressions",
    "sim_time",
    "wall_time",
)


def summary(report: dict[str, Any]) -> dict[str, Any]:
    """The report's `SUMMARY_KEYS`, in that order."""
    return {key: report.get(key) for key in SUMMARY_KEYS}


def write_trace(path: Path, trace: list[dict[str, Any]]) -> None:
    """The per-tick trace (object, reference, robots' positions and modes) as JSON."""
    import json

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(trace, separators=(",", ":")))


def run_report(sc: Scenario, results: dict[str, Any]) -> dict[str, Any]:
    """One run's report: the seed and every parameter, then the results."""
    return {
        "seed": sc.seed,
        "scenario": sc.as_dict(),
        "controller": sc.params().as_dict(),
        **results,
    }


def write_report(path: Path, sc: Scenario, results: dict[str, Any]) -> None:
    """The run report as one JSON object."""
    import json

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(run_report(sc, results), indent=2, default=str))
