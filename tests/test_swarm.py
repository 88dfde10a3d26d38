"""The swarm end to end: `swarm up` starts real processes that cage and carry the torus."""

import json
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.multiprocess, pytest.mark.timeout(300)]


def test_four_robots_cage_and_carry_the_torus_in_lockstep(tmp_path):
    report = tmp_path / "report.json"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "swarm",
            "up",
            "--robots",
            "4",
            "--object",
            "torus",
            "--trajectory",
            "linear",
            "--clock",
            "lockstep",
            "--seed",
            "1",
            "--duration",
            "300",
            "--runs-dir",
            str(tmp_path / "runs"),
            "--report",
            str(report),
        ],
        capture_output=True,
        text=True,
        timeout=280,
    )
    assert report.exists(), out.stdout + out.stderr
    data = json.loads(report.read_text())
    assert data["seed"] == 1 and data["controller"]["length_unit"] == 0.4
    assert data["success"], data
    assert data["overlaps"] == 0
    assert data["t_first_closure"] is not None and data["t_all_transport"] is not None
    assert out.returncode == 0
