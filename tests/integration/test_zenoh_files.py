"""Routers and sessions from Zenoh config files, as a lab runs them: `swarm router --config`,
$ZENOH_SESSION_CONFIG_URI for the processes, and a hung process dropped after its file's lease."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(120)
SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "lease.py"


def test_a_router_and_a_session_from_files_drop_a_hung_process(tmp_path):
    out = tmp_path / "lease.json"
    subprocess.run(
        [sys.executable, str(SCRIPT), "--lease", "2000", "--rounds", "1", "--json", str(out)],
        check=True,
        capture_output=True,
        timeout=100,
    )
    (took,) = json.loads(out.read_text())["2000"]["all_s"]
    assert took is not None, "the hung process's token never went"


def test_swarm_router_refuses_a_bad_config_file_and_names_it(tmp_path):
    bad = tmp_path / "router.json5"
    bad.write_text("{ mode: router")
    done = subprocess.run(
        [sys.executable, "-m", "swarm", "router", "--config", str(bad)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert done.returncode != 0
    assert "router.json5" in done.stderr + done.stdout
