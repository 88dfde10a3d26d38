"""Zenoh configuration of every process: the project's defaults (multicast scouting off, a 1.5 s
lease, fast reconnection), or a router's or session's json5 file with only what a swarm process
needs put over it, TLS and the ACL from the security file, and rmw_zenoh's environment variables
(docs/DEPLOYMENT.md, "Zenoh configuration files").
"""

from __future__ import annotations

import json
import logging
import os
from typing import Any

import zenoh

from swarm.protocol import security

log = logging.getLogger("swarm.bus")

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
LEASE_MS = 1500
# Reconnect to a lost router within half a second of its return (Zenoh's default back-off grows
# to 4 s); the swarm's promise is to resume within 2 s of a router restart.
RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}

# Client processes run each of Zenoh's thread pools with one worker (the default gives rx two):
# docs/PERFORMANCE.md has the measurement that chose it. A ZENOH_RUNTIME in the environment
# wins; routers keep Zenoh's default.
CLIENT_RUNTIME = (
    "("
    + ", ".join(f"{pool}: (worker_threads: 1)" for pool in ("app", "acc", "tx", "rx", "net"))
    + ")"
)


def use_client_runtime() -> None:
    """Give this process's Zenoh runtime `CLIENT_RUNTIME` unless ZENOH_RUNTIME is set (Zenoh
    reads it when the first session opens)."""
    os.environ.setdefault("ZENOH_RUNTIME", CLIENT_RUNTIME)


def _base_config(mode: str) -> dict[str, Any]:
    return {
        "mode": mode,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": mode == "router"}},
        "transport": {"link": {"tx": {"lease": LEASE_MS, "keep_alive": 4}}},
    }


# rmw_zenoh's environment variables (docs/DEPLOYMENT.md): a router's and a session's config
# file, and `key=value;key=value` insertions applied over everything else.
ROUTER_CONFIG_ENV = "ZENOH_ROUTER_CONFIG_URI"
SESSION_CONFIG_ENV = "ZENOH_SESSION_CONFIG_URI"
OVERRIDE_ENV = "ZENOH_CONFIG_OVERRIDE"


def _insert(config: zenoh.Config, path: str, value: Any) -> None:
    """Put `value` at `path`, leaf by leaf so the file's other settings there stay; where a
    table is not in the config yet (Zenoh has no leaves under it), the table whole."""
    if isinstance(value, dict):
        if not value:
            return
        try:
            for key, inner in value.items():
                _insert(config, f"{path}/{key}", inner)
            return
        except zenoh.ZError:
            pass
    config.insert_json5(path, json.dumps(value))


def _overrides(text: str) -> list[tuple[str, str]]:
    """`ZENOH_CONFIG_OVERRIDE`'s `key=json5;key=json5` pairs, with the pair that is wrong named."""
    pairs = []
    for item in filter(None, (part.strip() for part in text.split(";"))):
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"${OVERRIDE_ENV}: {item!r} is not KEY=VALUE")
        pairs.append((key.strip(), value.strip()))
    return pairs


def _config(cfg: dict[str, Any], file: str | os.PathLike[str] | None = None) -> zenoh.Config:
    """A Zenoh config: the project's `cfg`, or the config file `file` (json5) with only `cfg`'s
    mode, scouting and endpoints put over it; then TLS, authentication and access control when
    $SWARM_SECURITY names a security file (swarm/protocol/security.py); then the insertions of
    $ZENOH_CONFIG_OVERRIDE. A bad file or insertion is an error that names it."""
    secured = security.apply(cfg, security.load())
    if file is None:
        config = zenoh.Config.from_json5(json.dumps(secured))
        over = {}
    else:
        try:
            config = zenoh.Config.from_file(str(file))
        except Exception as exc:  # zenoh raises its own error type for a bad file
            raise ValueError(f"zenoh config file {file}: {exc}") from None
        # Over the file: the role's mode, scouting off, the endpoints asked for, and whatever
        # security adds; not the project's lease and keep-alive (transport/link/tx).
        over = {k: v for k, v in secured.items() if k != "transport"}
        transport = dict(secured.get("transport", {}))
        transport["link"] = {k: v for k, v in transport.get("link", {}).items() if k != "tx"}
        over["transport"] = transport
    for key, value in over.items():
        _insert(config, key, value)
    for path, value in _overrides(os.environ.get(OVERRIDE_ENV, "")):
        try:
            config.insert_json5(path, value)
        except Exception as exc:
            raise ValueError(f"${OVERRIDE_ENV}: {path}={value}: {exc}") from None
    return config


def router_config(
    listen: str | list[str] | None = DEFAULT_ENDPOINT,
    connect: list[str] | None = None,
    file: str | os.PathLike[str] | None = None,
) -> zenoh.Config:
    """A router listening on `listen`; `connect` names routers on other hosts (retried forever,
    so hosts may come up in any order). `file` (default $ZENOH_ROUTER_CONFIG_URI) is a router
    config file to start from; `listen` None keeps the file's endpoints."""
    file = file or os.environ.get(ROUTER_CONFIG_ENV) or None
    cfg = _base_config("router")
    if listen is not None or file is None:
        listen = DEFAULT_ENDPOINT if listen is None else listen
        cfg["listen"] = {"endpoints": [listen] if isinstance(listen, str) else list(listen)}
    if connect:
        cfg["connect"] = {
            "endpoints": connect,
            "timeout_ms": -1,
            "exit_on_failure": False,
            "retry": RETRY,
        }
    return _config(cfg, file)


def client_config(connect: str = DEFAULT_ENDPOINT, wait_for_router: bool = True) -> zenoh.Config:
    """A client of the router at `connect`. With `wait_for_router` it retries forever instead of
    failing when no router is there yet. With $ZENOH_SESSION_CONFIG_URI the session starts from
    that file (its lease, its TLS), still as a client of `connect`."""
    cfg = _base_config("client")
    cfg["connect"] = {"endpoints": [connect], "retry": RETRY}
    if wait_for_router:
        cfg["connect"]["timeout_ms"] = -1
        cfg["connect"]["exit_on_failure"] = False
    return _config(cfg, os.environ.get(SESSION_CONFIG_ENV) or None)
