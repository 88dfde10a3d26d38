"""Trajectories pinned bit for bit: a fixed set of short scenarios and the digest of each run's
trace and report.

A change of layout, a rename or a refactor must leave every digest as it is; a change of the
science changes them, and then the new digests go in with the commit that explains why. The
digests hold for the package versions the project installs (pip's constraints); the trajectory
itself does not depend on the CPU's kernels (tests/integration/test_reproducible.py).
"""

import hashlib
import json

import pytest

from swarm.experiment.trials import PAPER_ROBOTS
from swarm.run.inprocess import run_inprocess
from swarm.scenario.config import Scenario

SCENARIOS: dict[str, tuple[dict, str]] = {
    "torus, waypoint, 5 robots": (
        {"object": "torus", "robots": 5, "seed": 11, "duration": 90.0},
        "49a5a57d6aca94d5",
    ),
    "L, governor and goal correction, 7 robots": (
        {
            "object": "L",
            "robots": 7,
            "seed": 12,
            "duration": 90.0,
            "reference_governor": True,
            "goal_correction": True,
        },
        "ae5f90b9fb52bd75",
    ),
    "torus, sinusoid, global closure, 4 robots": (
        {
            "object": "torus",
            "robots": 4,
            "seed": 13,
            "duration": 90.0,
            "trajectory": "sinusoidal",
            "global_closure": True,
        },
        "df6cc6d7a3230be9",
    ),
    "tee, the paper's robots, 8 robots": (
        {"object": "tee", "robots": 8, "seed": 14, "duration": 90.0, "controller": PAPER_ROBOTS},
        "75742b25548fe3d4",
    ),
}


def run_digest(scenario: dict) -> str:
    """sha256 (16 hex digits) of the run's trace and its report without the wall time (and
    without the link model's counts, which a run with the link off does not have, and the
    operator's alert counts, which describe the run for a person and steer nothing)."""
    results, trace = run_inprocess(Scenario(**scenario), trace=True, scans=False)
    results.pop("wall_time", None)
    results.pop("link", None)
    results.pop("alerts", None)
    blob = json.dumps([trace, results], sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_trajectory_digest(name):
    scenario, digest = SCENARIOS[name]
    assert run_digest(scenario) == digest, f"{name}: the trajectory changed"


# A link model that impairs nothing, run through the model's path (any `link` but "off" is).
ZERO_LINK = {"preset": "off", "state": {"delay_ms": 0.0}, "outage_every_s": 0.0}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_a_link_model_with_no_delay_and_no_loss_changes_no_trajectory(name):
    scenario, digest = SCENARIOS[name]
    assert run_digest({**scenario, "link": ZERO_LINK}) == digest, f"{name}: the link changed it"
    results, _ = run_inprocess(Scenario(**scenario, link=ZERO_LINK), scans=False, max_ticks=40)
    counts = results["link"]["counts"]
    assert set(counts) == {"state", "sensors", "task", "command"}
    for kind, c in counts.items():
        assert c["sent"] > 0 and c["delivered"] == c["sent"] and c["late"] == 0, kind


def test_recording_an_in_process_run_leaves_its_trajectory_as_it_was(tmp_path):
    """`swarm run --record` taps the in-process run; the tap observes and changes nothing."""
    from rosbags.rosbag2 import Reader

    from swarm.record.bag import BagWriter

    scenario, digest = SCENARIOS["torus, waypoint, 5 robots"]
    writer = BagWriter(tmp_path / "bag", "run")
    try:
        results, trace = run_inprocess(
            Scenario(**scenario),
            trace=True,
            scans=False,
            tap=lambda key, t, payload: writer.record(key, round(t * 1e9), payload),
        )
    finally:
        writer.close()
    results.pop("wall_time", None)
    results.pop("alerts", None)  # as `run_digest` leaves them out
    blob = json.dumps([trace, results], sort_keys=True, default=str).encode()
    assert hashlib.sha256(blob).hexdigest()[:16] == digest
    with Reader(tmp_path / "bag") as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/tf"] == results["ticks"]
    assert counts["/robots/r000/cmd_vel"] == results["ticks"]
