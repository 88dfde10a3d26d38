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


def test_swarm_relay_delays_a_tcp_stream_both_ways_and_loses_no_byte(tmp_path):
    """`swarm relay` as its own process between a client and an echo server on loopback: every
    byte comes back, in order, no sooner than the two delays of the round trip."""
    import json
    import signal
    import socket
    import subprocess
    import sys
    import threading
    import time

    from swarm.run.processes import free_port

    server = socket.create_server(("127.0.0.1", 0))
    echo_port = server.getsockname()[1]

    def echo() -> None:
        conn, _ = server.accept()
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    threading.Thread(target=echo, daemon=True).start()
    port = free_port()
    report = tmp_path / "relay.json"
    argv = [sys.executable, "-m", "swarm", "relay", "--listen", f"tcp/127.0.0.1:{port}"]
    argv += ["--to", f"tcp/127.0.0.1:{echo_port}", "--delay-ms", "150", "--jitter-ms", "0"]
    relay = subprocess.Popen([*argv, "--report", str(report)])
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                client = socket.create_connection(("127.0.0.1", port), timeout=5)
                break
            except OSError:
                assert time.monotonic() < deadline, "the relay never listened"
                time.sleep(0.1)
        payload = bytes(range(256)) * 4000  # 1 MB in many chunks
        with client:
            t0 = time.monotonic()
            client.sendall(payload[:10])
            first = client.recv(10)
            round_trip = time.monotonic() - t0
            client.sendall(payload[10:])
            back = bytearray(first)
            while len(back) < len(payload):
                back += client.recv(65536)
        assert bytes(back) == payload
        assert round_trip >= 0.3 - 0.01, round_trip  # 150 ms each way, never less
    finally:
        relay.send_signal(signal.SIGTERM)
        relay.wait(20)
        server.close()
    passed = json.loads(report.read_text())
    assert passed["connections"] == 1 and passed["bytes"] == 2 * len(payload)
    assert passed["max_delay_s"] >= 0.15
