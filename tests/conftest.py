import time
import uuid

import pytest
import zenoh

from swarm.protocol import bus, zenoh_config
from swarm.run.processes import free_port
from tests.support.procs import Procs
from tests.support.swarm_run import SwarmRun

TIERS = ("unit", "integration", "multihost", "browser")


def pytest_collection_modifyitems(config, items):
    """Each test's tier is the folder it lives in (tests/unit, tests/integration, ...)."""
    for item in items:
        tier = item.path.parent.name
        if tier in TIERS:
            item.add_marker(getattr(pytest.mark, tier))


@pytest.fixture
def procs(tmp_path):
    group = Procs(tmp_path)
    yield group
    group.stop_all()


@pytest.fixture
def router(procs):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    procs.start("router", "router", "--listen", endpoint)
    time.sleep(0.3)
    return endpoint


@pytest.fixture
def session(router):
    s = zenoh.open(zenoh_config.client_config(router))
    yield s
    bus.close_quietly(s)


@pytest.fixture
def run_id():
    return "t" + uuid.uuid4().hex[:8]


@pytest.fixture
def swarm(procs, router, run_id, tmp_path):
    """make(suffix, **scenario) → a SwarmRun on the test's router; closed after the test."""
    runs = []

    def make(suffix="", **scenario):
        run = SwarmRun(procs, router, run_id + suffix, tmp_path, **scenario)
        runs.append(run)
        return run

    yield make
    for run in runs:
        run.close()
