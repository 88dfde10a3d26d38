"""A swarm spread over three "hosts" (network namespaces), a Zenoh router in each.

Host 1 runs its router, the world server (ROS 2 face), the supervisor and two robots' agents;
hosts 2 and 3 run a router connected to host 1's and two agents each, all with the SCARAB HAL.
Every host is configured by its own deployment file, as docs/DEPLOYMENT.md describes. Hosts 2
and 3 reach host 1 through an impairment relay (`swarm relay`, the `wifi-lab` preset: 20 ± 10 ms
and outages of nothing else) on their own side, as over a lab's Wi-Fi. Cutting host 3's link must
stop host 3's robots (the motor watchdog) while the others carry on; once the link is back, the
swarm finishes the task.
"""

import json
import signal
import time
import uuid
from pathlib import Path

import pytest

from tests.support.swarm_run import toml

pytestmark = pytest.mark.timeout(480)

ROUTER_PORT = 7447
RELAY_PORT = 7450


class Observed:
    def __init__(self, path: Path) -> None:
        self.path = path

    def records(self, kind: str) -> list[dict]:
        if not self.path.exists():
            return []
        lines = self.path.read_text().splitlines()
        out = []
        for line in lines:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line being written
            if rec["kind"] == kind:
                out.append(rec)
        return out

    def wait(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = predicate()
            if found:
                return found
            time.sleep(0.5)
        raise AssertionError(f"timed out waiting for {what}; last: {self.records('status')[-1:]}")


def test_three_hosts_cage_and_a_cut_host_stops_safely(hosts, tmp_path):
    run = "mh" + uuid.uuid4().hex[:8]
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(
        toml(
            {
                "object": "torus",
                "robots": 6,
                "clock": "realtime",
                "trajectory": "waypoint",
                "goal": [1.0, 0.6],
                "seed": 3,
                "duration": 400.0,
            }
        )
        # Two of six stop mid-transport when their host is cut: with the default spacing the
        # survivors' hole lets the torus out in some runs (issue 33; docs/RELIABILITY.md), which
        # is not what this test is about. The ring's spacing closes it.
        + '\n[controller]\nspacing_neighbours = "ring"\n'
    )
    local = f"tcp/127.0.0.1:{ROUTER_PORT}"
    configs = {
        1: {
            "roles": ["router", "world", "supervisor", "agents"],
            "listen": [local] + [f"tcp/{hosts.hub_address(i)}:{ROUTER_PORT}" for i in (2, 3)],
            "robot_keys": ["r000", "r001"],
        },
        2: {
            "roles": ["router", "agents"],
            "listen": [local],
            "peers": [f"tcp/127.0.0.1:{RELAY_PORT}"],  # the relay, to host 1
            "robot_keys": ["r002", "r003"],
        },
        3: {
            "roles": ["router", "agents"],
            "listen": [local],
            "peers": [f"tcp/127.0.0.1:{RELAY_PORT}"],  # the relay, to host 1
            "robot_keys": ["r004", "r005"],
        },
    }
    procs = []
    report = tmp_path / "report.json"
    relays = {i: tmp_path / f"relay{i}.json" for i in (2, 3)}
    try:
        for i, relay_report in relays.items():
            relay = ["-m", "swarm", "relay", "--listen", f"tcp/127.0.0.1:{RELAY_PORT}"]
            relay += ["--to", f"tcp/{hosts.hub_address(i)}:{ROUTER_PORT}", "--link", "wifi-lab"]
            relay += ["--seed", str(i), "--report", str(relay_report)]
            procs.append(hosts.popen(i, relay, tmp_path / f"relay{i}.log"))
        for host, cfg in configs.items():
            path = tmp_path / f"host{host}.toml"
            path.write_text(
                toml({"run": run, "agent": {"hal": "scarab"}, "scenario": "scenario.toml", **cfg})
            )
            argv = [
                "-m",
                "swarm",
                "up",
                "--host-config",
                str(path),
                "--exit-when-done",
                "--no-record",  # not what this test is about, and the 2-core VM has no CPU to spare
                "--runs-dir",
                str(tmp_path / f"runs{host}"),
            ]
            if host == 1:
                argv += ["--report", str(report)]
            procs.append(hosts.popen(host, argv, tmp_path / f"up{host}.log"))
            if host == 1:
                hub_up = procs[-1]  # it ends the run when the task ends
        seen = Observed(tmp_path / "observed.jsonl")
        procs.append(
            hosts.popen(
                1,
                [
                    "-m",
                    "tests.support.observer",
                    "--connect",
                    local,
                    "--run",
                    run,
                    "--out",
                    str(seen.path),
                ],
                tmp_path / "observer.log",
            )
        )
        keys = {f"r{i:03d}" for i in range(6)}
        cut_keys, kept_keys = {"r004", "r005"}, keys - {"r004", "r005"}
        # All six robots, from three hosts, carry the object.
        seen.wait(
            lambda: [s for s in seen.records("status") if s["modes"].get("TRANSPORT", 0) == 6],
            200,
            "all six robots in TRANSPORT",
        )
        truth = seen.records("truth")[-1]
        assert set(truth["robots"]) == keys and set(truth["seqs"]) == keys

        hosts.cut(3)
        cut_at = time.time()
        time.sleep(5.0)
        after = [r for r in seen.records("truth") if r["wall"] >= cut_at]
        late = [r for r in after if r["wall"] >= cut_at + 2.0]  # watchdog 0.5 s, then decelerate
        assert late, "no truth after the cut"
        for rec in late:
            for key in cut_keys:
                v, w = rec["robots"][key][2:]
                assert abs(v) < 1e-3 and abs(w) < 1e-3, (key, rec["t"], v, w)
        first, last = after[0], after[-1]
        for key in kept_keys:  # the others carry on: still sensing, deciding, publishing
            assert last["seqs"][key] - first["seqs"][key] >= 40, (key, first["seqs"], last["seqs"])
        for key in cut_keys:  # nothing of host 3's gets through
            assert last["seqs"].get(key) == first["seqs"].get(key)

        stopped = min(
            r["wall"]
            for r in after
            if all(
                abs(v) < 1e-3 and abs(w) < 1e-3 for v, w in (r["robots"][k][2:] for k in cut_keys)
            )
        )
        hosts.restore(3)
        restored_at = time.time()
        back = seen.wait(
            lambda: [
                r
                for r in seen.records("truth")
                if r["wall"] > restored_at and all(r["seqs"][k] > last["seqs"][k] for k in cut_keys)
            ],
            30,
            "host 3's robots back",
        )
        print(
            f"host 3 cut: its robots stopped {stopped - cut_at:.2f} s after the cut; "
            f"back {back[0]['wall'] - restored_at:.2f} s after the link was restored"
        )
        hub_up.wait(360)
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(30)
            except Exception:
                p.kill()
                p.wait()
    data = json.loads(report.read_text())
    logs = "\n".join((tmp_path / f"up{h}.log").read_text()[-1500:] for h in (1, 2, 3))
    for relay_report in relays.values():  # every byte between the hosts went through a relay
        passed = json.loads(relay_report.read_text())
        assert passed["connections"] >= 1 and passed["bytes"] > 0, passed
    assert data["success"], logs
    assert data["overlaps"] == 0
