"""Faults as scenario events in the in-process runner (swarm/scenario/faults.py): two agents of
a torus's eight killed and a third frozen once every robot is in TRANSPORT, replayed exactly by
the seed, listed in the report, and the frozen robot never kept as a live neighbour."""

import json

import pytest

from swarm.agent_core import STALE_PERIODS
from swarm.run import inprocess
from swarm.run.inprocess import run_inprocess
from swarm.scenario.config import Scenario

KILL_2_FREEZE_1 = [
    {"kind": "kill", "robot": 1, "phase": "transport", "after": 1.0, "body": "removed"},
    {"kind": "kill", "robot": 4, "phase": "transport", "after": 1.0},
    {"kind": "freeze", "robot": 6, "phase": "transport", "after": 1.0},
]


def _scenario(seed: int, **extra) -> Scenario:
    fields = {"object": "torus", "robots": 8, "trajectory": "linear", "seed": seed}
    fields |= {"clock": "lockstep", "duration": 200.0, "laser": False, "faults": KILL_2_FREEZE_1}
    return Scenario(**(fields | extra))


def test_kill_two_freeze_one_on_the_torus_is_replayed_and_reported():
    """Tuning seed 42: five robots left, the torus's n_min. The run's first 45 s replay bit for
    bit, the report lists the three faults at the tick they fell due, nothing overlaps, and the
    stopped bodies stand still and publish nothing."""
    ticks = 900  # 45 s: the faults fall due at about 22 s
    first, trace = run_inprocess(_scenario(42), trace=True, scans=False, max_ticks=ticks)
    again, _ = run_inprocess(_scenario(42), scans=False, max_ticks=ticks)
    first.pop("wall_time"), again.pop("wall_time")
    assert first == again
    applied = first["faults"]
    assert [(f["key"], f["kind"], f["body"]) for f in applied] == [
        ("r001", "kill", "removed"), ("r004", "kill", "stays"), ("r006", "freeze", "stays"),
    ]  # fmt: skip
    t_fault = applied[0]["t"]
    assert all(f["t"] == t_fault for f in applied) and t_fault > first["t_all_transport"]
    assert first["overlaps"] == 0
    # After the faults: r001 is off the floor, r004's and r006's bodies stay on it (where the
    # others may push them) and publish nothing (the judge sees no state of theirs).
    after = [row for row in trace if row["t"] > t_fault]
    assert after and all("r001" not in row["robots"] for row in after)
    for key in ("r004", "r006"):
        assert all(row["robots"][key][2] == -1 for row in after), key


def test_no_robot_keeps_a_frozen_neighbour_beyond_its_staleness_limit(monkeypatch):
    """Every survivor's neighbour table, each period after the freeze: the frozen robot's state
    is used for at most STALE_PERIODS periods."""
    used_after: list[float] = []
    real_neighbours = inprocess.AgentCore.neighbours

    def watched(self, frame, q):
        table = real_neighbours(self, frame, q)
        if "r006" in self.heard and frozen_at and "r006" in table.ids:
            used_after.append(frame.stamp - frozen_at[0])
        return table

    frozen_at: list[float] = []
    real_record = inprocess.FaultSchedule.record

    def record(self, fault, key, now):
        frozen_at.append(now)
        real_record(self, fault, key, now)

    monkeypatch.setattr(inprocess.AgentCore, "neighbours", watched)
    monkeypatch.setattr(inprocess.FaultSchedule, "record", record)
    results, _ = run_inprocess(_scenario(42, duration=40.0), scans=False)
    assert frozen_at, results["reason"]
    assert max(used_after, default=0.0) <= STALE_PERIODS * 0.05 + 1e-9


def test_a_fault_the_team_cannot_have_is_refused():
    with pytest.raises(ValueError, match="robot 9 is not in a team of 8"):
        Scenario(robots=8, faults=[{"kind": "kill", "robot": 9}])
    with pytest.raises(ValueError, match="kind must be one of kill, freeze"):
        Scenario(robots=8, faults=[{"kind": "explode", "robot": 1}])
    with pytest.raises(ValueError, match="a frozen robot's body stays"):
        Scenario(robots=8, faults=[{"kind": "freeze", "robot": 1, "body": "removed"}])
    with pytest.raises(ValueError, match="more than one fault"):
        Scenario(robots=8, faults=[{"kind": "kill", "robot": 1}, {"kind": "freeze", "robot": 1}])
    with pytest.raises(ValueError, match="after must be a finite number"):
        Scenario(robots=8, faults=[{"kind": "kill", "robot": 1, "after": float("nan")}])


@pytest.mark.xfail(
    strict=True,
    reason="issue 33, open: with the default spacing (quorum) the survivors' chain keeps a hole "
    "wider than D_min and the torus leaves through it (docs/RELIABILITY.md, faults mid-transport)",
)
def test_the_survivors_carry_the_torus_home_without_an_escape():
    results, _ = run_inprocess(_scenario(42), scans=False)
    assert results["success"] and results["escapes"] == 0, results["reason"]


def test_spacing_across_the_hole_carries_the_torus_home_and_the_departed_stay_obstacles():
    """Kill two, freeze one of eight, deterministic: with `spacing_neighbours = ring` the ends of
    the survivors' chain spread across the hole and the torus arrives with no escape; with
    `departed_obstacle_s` too, no survivor pushes into the killed robot whose body stays."""
    ring, _ = run_inprocess(_scenario(42, controller={"spacing_neighbours": "ring"}), scans=False)
    assert ring["success"] and ring["escapes"] == 0, ring["reason"]
    assert len(ring["faults"]) == 3 and ring["overlaps"] > 0  # r007 against r004's body
    both = {"spacing_neighbours": "ring", "departed_obstacle_s": 30.0}
    guarded, _ = run_inprocess(_scenario(42, controller=both), scans=False)
    assert guarded["success"] and guarded["escapes"] == 0, guarded["reason"]
    assert guarded["overlaps"] == 0


@pytest.mark.timeout(240)
def test_swarm_up_applies_the_scenarios_faults_to_its_agent_processes(tmp_path):
    """`swarm up` in real time, the faults in the scenario file: once the status says every
    robot is in TRANSPORT, the launcher SIGKILLs two agents and SIGSTOPs a third by PID, takes
    the first one's body off the floor, lists the three in the run report, and still stops
    every process at the end (the frozen one continued first)."""
    from tests.integration.test_launcher import processes_of
    from tests.support.swarm_run import swarm_up_report, toml

    scenario = tmp_path / "faults.toml"
    scenario.write_text(
        toml({"object": "torus", "robots": 8, "trajectory": "linear", "seed": 42})
        + "".join("\n[[faults]]\n" + toml(f) for f in KILL_2_FREEZE_1)
    )
    report, out, run = swarm_up_report(scenario, tmp_path, duration=45, timeout=220)
    port = int(run.removeprefix("faults"))
    applied = report["faults"]
    assert [(f["key"], f["kind"]) for f in applied] == [
        ("r001", "kill"), ("r004", "kill"), ("r006", "freeze"),
    ], out  # fmt: skip
    assert all(f["t"] >= report["t_all_transport"] for f in applied), out
    assert "fault: freeze r006" in out
    assert json.loads((tmp_path / run / "faults.json").read_text()) == applied
    assert processes_of(run) == [] and processes_of(f"tcp/127.0.0.1:{port}") == []
