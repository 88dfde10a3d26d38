"""Test "hosts": network namespaces joined by veth links, made and removed by the test itself.

Host 1 is the hub: host i (i ≥ 2) has one link to it, 10.77.<i>.i ↔ 10.77.<i>.1 (/24), so
cutting host i's link isolates exactly that host. Addresses exist only inside the namespaces.
Needs root and iproute2; `unavailable()` says why not.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path


def unavailable() -> str | None:
    """Why network namespaces cannot be made here, or None."""
    if os.geteuid() != 0:
        return "network-namespace tests need root"
    if shutil.which("ip") is None:
        return "network-namespace tests need iproute2's `ip` (scripts/setup.sh installs it)"
    probe = f"swp{uuid.uuid4().hex[:6]}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` failed here: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], check=False)
    return None


def _ip(*argv: str) -> None:
    subprocess.run(["ip", *argv], check=True, capture_output=True, text=True)


class Hosts:
    def __init__(self, count: int) -> None:
        tag = uuid.uuid4().hex[:5]
        self.names = [f"sw{tag}h{i}" for i in range(1, count + 1)]
        self.made: list[str] = []
        try:
            for name in self.names:
                _ip("netns", "add", name)
                self.made.append(name)
                _ip("-n", name, "link", "set", "lo", "up")
            for i in range(2, count + 1):
                hub_end, host_end = f"v{i}hub", f"v{i}"
                _ip(
                    "-n",
                    self.names[0],
                    "link",
                    "add",
                    hub_end,
                    "type",
                    "veth",
                    "peer",
                    "name",
                    host_end,
                    "netns",
                    self.names[i - 1],
                )
                _ip("-n", self.names[0], "addr", "add", f"10.77.{i}.1/24", "dev", hub_end)
                _ip("-n", self.names[i - 1], "addr", "add", f"10.77.{i}.{i}/24", "dev", host_end)
                _ip("-n", self.names[0], "link", "set", hub_end, "up")
                _ip("-n", self.names[i - 1], "link", "set", host_end, "up")
        except Exception:
            self.close()
            raise

    def hub_address(self, host: int) -> str:
        """Host 1's address on its link to `host` (2..)."""
        return f"10.77.{host}.1"

    def address(self, host: int) -> str:
        return f"10.77.{host}.{host}"

    def popen(
        self, host: int, argv: list[str], log: Path, env: dict[str, str] | None = None
    ) -> subprocess.Popen[bytes]:
        """`python ARGV` inside host `host` (1-based); `ip netns exec` execs, so the PID is
        python's and stopping it by PID stops the process itself."""
        out = open(log, "ab")
        try:
            return subprocess.Popen(
                ["ip", "netns", "exec", self.names[host - 1], sys.executable, *argv],
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                cwd=Path(__file__).resolve().parents[2],
                env={**os.environ, **env} if env else None,
            )
        finally:
            out.close()

    def cut(self, host: int) -> None:
        _ip("-n", self.names[host - 1], "link", "set", f"v{host}", "down")

    def restore(self, host: int) -> None:
        _ip("-n", self.names[host - 1], "link", "set", f"v{host}", "up")

    def close(self) -> None:
        for name in reversed(self.made):
            subprocess.run(["ip", "netns", "del", name], check=False, capture_output=True)
        self.made.clear()
