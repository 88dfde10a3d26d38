import time
import uuid

import pytest
import zenoh

from swarm import bus
from swarm.launcher import free_port
from tests.procs import Procs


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
    s = zenoh.open(bus.client_config(router))
    yield s
    bus.close_quietly(s)


@pytest.fixture
def run_id():
    return "t" + uuid.uuid4().hex[:8]
