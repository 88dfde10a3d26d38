"""The benchmark suite's smoke run: it runs end to end and prints its tables (numbers printed,
never asserted: performance is measured by `python -m benchmarks.suite`, not by tests)."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(240)


def test_benchmark_suite_quick_run(tmp_path):
    out = tmp_path / "bench.json"
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks.suite", "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=220,
    )
    print(done.stdout)
    assert done.returncode == 0, done.stderr[-3000:]
    data = json.loads(out.read_text())
    assert {"controller", "world", "realtime", "lockstep", "table2"} <= set(data)
    assert "raw-Zenoh floor" in done.stdout


def test_scale_benchmark_runs_a_small_team(tmp_path):
    # The 100-robot scenario with six robots for a short while: the pipeline end to end.
    out = tmp_path / "scale.json"
    argv = ["--robots", "6", "--timeout", "25", "--json", str(out)]
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks.scale", *argv],
        capture_output=True,
        text=True,
        timeout=120,
    )
    print(done.stdout)
    assert done.returncode == 0, done.stderr[-3000:]
    (run,) = json.loads(out.read_text())["runs"]
    assert run["robots"] == 6 and run["rate_hz"] == 10.0
    assert run["startup_s"] is not None and run["frames"] > 0  # every robot came on the floor


def test_handler_benchmark_runs(capsys):
    from benchmarks.handlers import measure

    rows = measure(rounds=10)
    print(rows)
    assert [r["handler"] for r in rows] == ["thread", "direct", "fifo", "ring"] * 2
    assert all(r["messages"] == 190 for r in rows)  # 19 robots x 10 rounds, none lost


def test_ring_neighbours_are_symmetric():
    from benchmarks.floor import ring_neighbours

    n, k = 30, 6
    hears = {i: ring_neighbours(i, n, k) for i in range(n)}
    assert all(len(h) == k and i not in h for i, h in hears.items())
    assert all(i in hears[j] for i, h in hears.items() for j in h)
