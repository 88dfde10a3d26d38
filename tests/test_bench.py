"""The benchmark suite's smoke run: it runs end to end and prints its tables (numbers printed,
never asserted: performance is measured by `python -m benchmarks.suite`, not by tests)."""

import json
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.multiprocess, pytest.mark.timeout(240)]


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
