"""Three "hosts" (network namespaces, host 1 the hub), made for a test and removed after it."""

import pytest

from tests.support import hosts as test_hosts

WHY = test_hosts.unavailable()


@pytest.fixture
def hosts():
    if WHY:
        pytest.skip(WHY)
    h = test_hosts.Hosts(3)
    yield h
    h.close()
