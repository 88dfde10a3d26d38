"""Processes this program starts, and stops by PID (never by name): the launcher's, the tests'
and the benchmarks' one way to run the swarm's roles."""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

log = logging.getLogger("swarm.launcher")


def free_port() -> int:
    """A free TCP port below Linux's ephemeral range (32768-60999), so no client socket takes it
    between this check and the listener's bind."""
    for port in range(17000 + os.getpid() % 5000, 32000):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free port")


class ProcessGroup:
    """Processes started here, stopped here by PID: SIGTERM, then SIGKILL after a grace period.

    `procs` maps a name to its newest process; a name started again (a restart) keeps the older
    process on the books too, so `stop` never leaves one behind.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.started: list[tuple[str, subprocess.Popen[bytes]]] = []

    def start(
        self,
        name: str,
        argv: list[str],
        module: str = "swarm",
        env: dict[str, str] | None = None,
    ) -> subprocess.Popen[bytes]:
        """Run `python -m MODULE ARGV` (with `env` over this process's environment), its output
        appended to FOLDER/NAME.log."""
        out = open(self.folder / f"{name}.log", "ab")
        proc = subprocess.Popen(
            [sys.executable, "-m", module, *argv],
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env={**os.environ, **env} if env else None,
        )
        out.close()
        self.procs[name] = proc
        self.started.append((name, proc))
        return proc

    def log(self, name: str) -> str:
        return (self.folder / f"{name}.log").read_text(errors="replace")

    def stop(self, names: list[str] | None = None, grace: float = 5.0) -> None:
        targets = [(n, p) for n, p in self.started if names is None or n in names]
        for _, p in reversed(targets):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace
        for name, p in targets:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) ignored SIGTERM; killing", name, p.pid)
                p.kill()
                p.wait()
