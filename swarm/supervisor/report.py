"""A run's report (its seed, every parameter, the results) and its per-tick trace, as files."""

from __future__ import annotations

from typing import Any


def write_trace(path: Any, trace: list[dict[str, Any]]) -> None:
    """The per-tick trace (object, reference, robots' positions and modes) as JSON."""
    import json
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(trace, separators=(",", ":")))


def run_report(sc: Any, results: dict[str, Any]) -> dict[str, Any]:
    """One run's report: the seed and every parameter, then the results."""
    return {
        "seed": sc.seed,
        "scenario": sc.as_dict(),
        "controller": sc.params().as_dict(),
        **results,
    }


def write_report(path: Any, sc: Any, results: dict[str, Any]) -> None:
    """The run report as one JSON object."""
    import json
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(run_report(sc, results), indent=2, default=str))
