"""Real processes for multi-process tests: the launcher's process group, stopped by PID."""

from __future__ import annotations

import subprocess

from swarm.run.processes import ProcessGroup


class Procs(ProcessGroup):
    def start(  # type: ignore[override]
        self, name: str, *argv: str, env: dict[str, str] | None = None
    ) -> subprocess.Popen[bytes]:
        return super().start(name, list(argv), env=env)

    @property
    def last(self) -> subprocess.Popen[bytes]:
        return self.started[-1][1]

    def stop_all(self) -> None:
        self.stop()
