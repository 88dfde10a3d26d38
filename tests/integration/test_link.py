"""The link model in the runners: the in-process runner replays it by the seed and counts what it
did per kind; realtime `swarm up` runs it at every robot's receiving end and its report adds up
the robots' counts. Lockstep processes run it as the in-process runner does
(tests/integration/test_inprocess.py)."""

import math

import pytest

from swarm.run.inprocess import run_inprocess
from swarm.scenario.config import Scenario

LOSSY = {"state": {"loss": 0.2, "delay_ms": 60.0, "jitter_ms": 20.0}, "sensors": {"loss": 0.05}}


def within_binomial(k: int, n: int, p: float, sigmas: float = 4.5) -> bool:
    return abs(k - n * p) <= sigmas * math.sqrt(n * p * (1 - p)) + 1


def test_the_in_process_runner_replays_the_link_and_counts_it():
    sc = Scenario(object="torus", robots=6, seed=21, duration=40.0, link=LOSSY)
    first, _ = run_inprocess(sc, scans=False)
    again, _ = run_inprocess(sc, scans=False)
    first.pop("wall_time")
    again.pop("wall_time")
    assert first == again  # the same seed, the same fates
    counts = first["link"]["counts"]
    state, sensors = counts["state"], counts["sensors"]
    assert state["sent"] == state["delivered"] + state["lost"]
    assert within_binomial(state["lost"], state["sent"], 0.2)
    assert within_binomial(sensors["lost"], sensors["sent"], 0.05)
    assert state["late"] == 0  # 60 ± 20 ms is within the staleness limit of 150 ms
    assert counts["task"]["lost"] == counts["command"]["lost"] == 0
    assert first["link"]["model"]["state"]["loss"] == 0.2
    # Robots step only on frames that reached them: about 5 % fewer steps than ticks.
    assert sensors["sent"] == 6 * first["ticks"]
    other, _ = run_inprocess(Scenario(**{**sc.as_dict(), "seed": 22}), scans=False)
    assert other["link"]["counts"] != counts


@pytest.mark.timeout(200)
def test_swarm_up_runs_the_link_at_every_robots_end_and_reports_it(tmp_path):
    from tests.support.swarm_run import swarm_up_report, toml

    scenario = tmp_path / "link.toml"
    scenario.write_text(
        toml({"object": "torus", "robots": 5, "trajectory": "linear", "seed": 5})
        + '\n[link]\npreset = "wifi-lab"\nstate = { loss = 0.1 }\n'
    )
    report, out, _ = swarm_up_report(scenario, tmp_path, duration=20, timeout=180)
    link = report["link"]
    assert link["model"]["preset"] == "wifi-lab" and link["model"]["state"]["loss"] == 0.1, out
    state = link["counts"]["state"]
    assert state["sent"] > 1000, out  # five robots hearing four others at 20 Hz
    assert within_binomial(state["lost"], state["sent"], 0.1), state
    assert within_binomial(
        link["counts"]["sensors"]["lost"], link["counts"]["sensors"]["sent"], 0.005
    )
    assert link["counts"]["command"]["lost"] == 0
