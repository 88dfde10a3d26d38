"""The Zenoh config files of a lab (deploy/lab/zenoh/): the operator's router, each robot's
`rmw_zenohd`, and the session file of a robot's processes, with TLS between hosts, user/password
authentication and the role ACL of swarm/protocol/security.py on every router.

    python -m swarm.run.lab_configs deploy/lab/zenoh      # write them again

The files are made here from one description of the lab (`OPERATOR`, `ROBOTS`, `USERS`), so the
ACL in them is the one the tests exercise, and `tests/unit/test_bus_config.py` fails if a file
differs from what this module makes. Certificates and the user dictionary are the lab's own:
the paths below are where the files expect them (`/etc/swarm/`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from swarm.protocol import security

LEASE_MS = 10_000  # rmw_zenohd's default: a lab runs its routers with it (docs/DEPLOYMENT.md)
KEEP_ALIVE = 4  # keep-alive messages per lease
PORT = 7447
OPERATOR = {"address": "192.168.10.1", "user": "operator"}
ROBOTS = {"r01": "192.168.10.11", "r02": "192.168.10.12"}
CERTS = "/etc/swarm"
# Who may do what on every router of the lab (swarm/protocol/security.py's roles): the
# operator's processes, each robot's processes (agent and ROS 2 driver share its credential)
# and the routers linked with each other.
USERS = {
    "supervisor": "supervisor",
    "tracker": "tracker",
    "dashboard": "dashboard",
    "launcher": "launcher",
    "operator": "router",
    **{key: "robot" for key in ROBOTS},
    **{f"router-{key}": "router" for key in ROBOTS},
}


def _transport(user: str) -> dict[str, Any]:
    return {
        "link": {
            "tx": {"lease": LEASE_MS, "keep_alive": KEEP_ALIVE},
            "tls": {
                "listen_certificate": f"{CERTS}/{user}.pem",
                "listen_private_key": f"{CERTS}/{user}-key.pem",
                "root_ca_certificate": f"{CERTS}/ca.pem",
                "connect_certificate": f"{CERTS}/{user}.pem",
                "connect_private_key": f"{CERTS}/{user}-key.pem",
                "enable_mtls": True,
            },
        },
        "auth": {
            "usrpwd": {
                "user": user,
                "password": f"<the password of {user} in {CERTS}/users.txt>",
                "dictionary_file": f"{CERTS}/users.txt",
            }
        },
    }


def _router(user: str, listen: list[str], connect: list[str]) -> dict[str, Any]:
    cfg: dict[str, Any] = {
        "mode": "router",
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        "transport": _transport(user),
        "access_control": security.access_control(USERS),
    }
    if connect:
        cfg["connect"] = {"endpoints": connect, "timeout_ms": -1, "exit_on_failure": False}
    return cfg


def configs() -> dict[str, dict[str, Any]]:
    """File name → config of every Zenoh process of the lab."""
    out = {
        "operator-router.json5": _router(
            OPERATOR["user"],
            [f"tcp/127.0.0.1:{PORT}", f"tls/{OPERATOR['address']}:{PORT}"],
            [f"tls/{address}:{PORT}" for address in ROBOTS.values()],
        )
    }
    for key, address in ROBOTS.items():
        # The robot's rmw_zenohd: its ROS 2 nodes and the agent on loopback, the operator over TLS.
        out[f"robot-{key}-rmw_zenohd.json5"] = _router(
            f"router-{key}", [f"tcp/127.0.0.1:{PORT}", f"tls/{address}:{PORT}"], []
        )
        out[f"robot-{key}-session.json5"] = {
            "mode": "client",
            "connect": {"endpoints": [f"tcp/127.0.0.1:{PORT}"]},
            "scouting": {"multicast": {"enabled": False}},
            "transport": {
                "link": {"tx": {"lease": LEASE_MS, "keep_alive": KEEP_ALIVE}},
                "auth": {
                    "usrpwd": {
                        "user": key,
                        "password": f"<the password of {key} in {CERTS}/users.txt>",
                    }
                },
            },
        }
    return out


HEADER = (
    "// Made by swarm/run/lab_configs.py (python -m swarm.run.lab_configs deploy/lab/zenoh);\n"
    "// docs/DEPLOYMENT.md says where each goes. Edit the addresses there, not here.\n"
)


def render(cfg: dict[str, Any]) -> str:
    """A config as the json5 file the lab installs (JSON is json5)."""
    return HEADER + json.dumps(cfg, indent=2) + "\n"


def main(argv: list[str]) -> int:
    folder = Path(argv[0] if argv else "deploy/lab/zenoh")
    folder.mkdir(parents=True, exist_ok=True)
    for name, cfg in configs().items():
        (folder / name).write_text(render(cfg))
        print(folder / name)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
