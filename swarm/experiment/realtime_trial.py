"""A batch's trial as users run it: `swarm up` on this host, every robot its own process over a
loopback router, in real time; its run report read back from the run folder.

`swarm/experiment/batch.py` runs a trial this way when its scenario's clock is realtime (`--set
clock=realtime`), one at a time: real time on a shared CPU is not real time.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from swarm.run.processes import free_port

# The launcher's own margin beyond the scenario's duration: startup, closure, shutdown.
WALL_MARGIN_S = 180.0


def run_trial_realtime(
    scenario: dict[str, Any], trial_id: str, folder: Path, record: bool = False
) -> dict[str, Any]:
    """`swarm up` on `scenario` (realtime, no dashboard) in FOLDER/realtime/<trial id>; the run
    report it wrote, with `runner` "realtime". `record`: its recorder on, as by default for
    users (the bag in the trial's run folder). A run that leaves no report is an error naming
    its log."""
    where = folder / "realtime" / trial_id
    where.mkdir(parents=True, exist_ok=True)
    spec = where / "scenario.json"
    spec.write_text(json.dumps({**scenario, "clock": "realtime"}, default=list))
    port = free_port()
    run = f"trial{port}"
    argv = [sys.executable, "-m", "swarm", "up", "--scenario", str(spec), "--run", run]
    argv += ["--clock", "realtime", "--no-dashboard", "--port", str(port)]
    argv += [] if record else ["--no-record"]
    argv += ["--runs-dir", str(where)]
    log = where / "swarm-up.log"
    with log.open("wb") as out:
        subprocess.run(
            argv,
            stdout=out,
            stderr=subprocess.STDOUT,
            timeout=float(scenario.get("duration", 600.0)) * 1.5 + WALL_MARGIN_S,
            check=False,
        )
    report = where / run / "report.json"
    if not report.exists():
        raise RuntimeError(f"swarm up left no report for {trial_id} (its log: {log})")
    results: dict[str, Any] = json.loads(report.read_text())
    results["runner"] = "realtime"
    results["recorded"] = record
    return results
