import os
import socket
import time
import uuid

import pytest
import zenoh

from swarm import bus
from tests.procs import Procs


def free_port() -> int:
    for port in range(20000 + (os.getpid() * 7) % 9000, 32000):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free port")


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
