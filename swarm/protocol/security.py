"""Security for deployments beyond one machine: TLS, user/password authentication and ACLs.

Every process reads one security file, named by the `SWARM_SECURITY` environment variable (TOML;
paths relative to the file):

```toml
user = "r01"              # this process's credential
password = "..."
root_ca = "ca.pem"        # clients: the CA that signed the router's certificate

[router]                  # routers only
certificate = "router.pem"
private_key = "router-key.pem"
dictionary = "users.txt"  # user:password lines
[router.roles]            # user → role: supervisor, world, dashboard, launcher, monitor, robot,
                          # router (another host's router, linked to this one)
supervisor = "supervisor"
r01 = "robot"             # a robot may publish only under its own key: swarm/*/robot/r01/**
```

The router enforces the roles with Zenoh's access control, default deny. Everyone may subscribe,
query and receive. Only the roles below may publish, declare queryables, reply or hold liveliness
tokens, each on its own keys (`ROLE_RIGHTS`). Without the variable nothing changes: loopback
deployments stay open.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

import msgspec

ENV = "SWARM_SECURITY"
ROLES = ("supervisor", "world", "tracker", "dashboard", "launcher", "monitor", "robot", "router")
PUBLISH = ["put", "delete", "liveliness_token", "declare_queryable", "reply"]
LISTEN = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query"]
EVERY = [*PUBLISH, *LISTEN]

ANSWER = ["declare_queryable", "reply"]

# The ROS 2 side (swarm/protocol/ros2.py, rmw_zenoh layout, any domain): a robot's topics are
# `<domain>/<key>/...` and its entities' liveliness tokens carry its namespace `%<key>` as the
# seventh chunk. The world's ROS 2 face and the tracker publish the lab's side of them (default
# topic names).
ROS_ROBOT = ["*/{key}/**", "@ros2_lv/*/*/*/*/*/*/%{key}/**"]
ROS_LAB = ["*/*/odom/**", "*/*/scan/**", "*/*/battery_state/**", "*/*/pose/**", "*/object/**"]

# What each role may send (ingress), under every run: (messages, key expressions); `{key}` is a
# robot's own key.
ROLE_RIGHTS: dict[str, list[tuple[list[str], list[str]]]] = {
    "supervisor": [(PUBLISH, ["swarm/*/task", "swarm/*/status", "swarm/*/supervisor/**"])],
    "world": [(PUBLISH, ["swarm/*/robot/*/sensors", "swarm/*/world/**", *ROS_LAB, "@ros2_lv/**"])],
    "tracker": [(PUBLISH, ["swarm/*/world/**", "@ros2_lv/**"])],
    "dashboard": [(["put"], ["swarm/*/supervisor/control"])],
    "launcher": [(PUBLISH, ["swarm/*/launcher/**"])],
    "monitor": [],
    # A robot publishes under its own key, and answers task queries (late joiners, a restarted
    # supervisor) without being able to broadcast a task.
    "robot": [(PUBLISH, ["swarm/*/robot/{key}/**", *ROS_ROBOT]), (ANSWER, ["swarm/*/task"])],
    # Another host's router: it relays what its own ACL let in (each router checks its own
    # clients), so a router trusts the routers it is linked with by their credentials.
    "router": [(EVERY, ["**"])],
}


class RouterSecurity(msgspec.Struct, forbid_unknown_fields=True):
    """A router's [router] table: its certificate and key, the users and their roles."""

    certificate: str
    private_key: str
    dictionary: str | None = None
    roles: dict[str, str] = {}
    # Routers linked with routers on other hosts: both ends show their certificate (mutual TLS),
    # which is how the ACL knows a linked router (by its certificate's common name, = its user).
    mutual_tls: bool = False


class SecurityFile(msgspec.Struct, forbid_unknown_fields=True):
    """A process's security file ($SWARM_SECURITY): its credential, the CA, a router's table."""

    user: str | None = None
    password: str | None = None
    root_ca: str | None = None
    router: RouterSecurity | None = None


def load(path: str | Path | None = None) -> dict[str, Any] | None:
    """The security file named by `path` or $SWARM_SECURITY, paths made absolute; None if
    neither is set. Errors name the file and the key."""
    path = path or os.environ.get(ENV)
    if not path:
        return None
    path = Path(path)
    try:
        msgspec.toml.decode(path.read_bytes(), type=SecurityFile)  # keys and types
        data = tomllib.loads(path.read_text())
    except (OSError, msgspec.DecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{path}: {exc}") from exc

    def absolute(value: str) -> str:
        return str(value if Path(value).is_absolute() else (path.parent / value).resolve())

    if "root_ca" in data:
        data["root_ca"] = absolute(data["root_ca"])
    router = data.get("router", {})
    for key in ("certificate", "private_key", "dictionary"):
        if key in router:
            router[key] = absolute(router[key])
    for user, role in router.get("roles", {}).items():
        if role not in ROLES:
            raise ValueError(f"{path}: role of {user!r} must be one of {ROLES}, got {role!r}")
    return data


def apply(cfg: dict[str, Any], security: dict[str, Any] | None) -> dict[str, Any]:
    """Add TLS, authentication and (routers) access control to a Zenoh config dict."""
    if security is None:
        return cfg
    transport = cfg.setdefault("transport", {})
    link = transport.setdefault("link", {})
    if cfg["mode"] == "router":
        router = security.get("router")
        if not router:
            raise ValueError(f"the security file has no [router] table (${ENV})")
        link["tls"] = {
            "listen_certificate": router["certificate"],
            "listen_private_key": router["private_key"],
            **({"root_ca_certificate": security["root_ca"]} if "root_ca" in security else {}),
        }
        if router.get("mutual_tls"):
            link["tls"] |= {
                "connect_certificate": router["certificate"],
                "connect_private_key": router["private_key"],
                "enable_mtls": True,
            }
        transport["auth"] = {"usrpwd": {"dictionary_file": router["dictionary"]}}
        if "user" in security:  # how this router presents itself to the routers it connects to
            transport["auth"]["usrpwd"].update(user=security["user"], password=security["password"])
        cfg["access_control"] = access_control(router.get("roles", {}))
    else:
        if "root_ca" in security:
            link["tls"] = {"root_ca_certificate": security["root_ca"]}
        transport["auth"] = {"usrpwd": {"user": security["user"], "password": security["password"]}}
    return cfg


def access_control(roles: dict[str, str]) -> dict[str, Any]:
    """Zenoh's access_control block for `roles` (user → role): default deny; anyone
    authenticated listens and receives; each user publishes only on its role's keys."""
    rules: list[dict[str, Any]] = [
        {
            "id": "listen",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": LISTEN,
            "key_exprs": ["**"],
        },
        {
            "id": "receive",
            "permission": "allow",
            "flows": ["egress"],
            "messages": EVERY,
            "key_exprs": ["**"],
        },
    ]
    subjects: list[dict[str, Any]] = [
        {"id": "everyone", "usernames": sorted(u for u, r in roles.items() if r != "router")}
    ]
    policies: list[dict[str, Any]] = [
        {"id": "everyone", "rules": ["listen", "receive"], "subjects": ["everyone"]}
    ]
    for user, role in sorted(roles.items()):
        ids = []
        for i, (messages, keys) in enumerate(ROLE_RIGHTS[role]):
            ids.append(f"{user}-{i}")
            rules.append(
                {
                    "id": ids[-1],
                    "permission": "allow",
                    "flows": ["ingress", "egress"] if role == "router" else ["ingress"],
                    "messages": messages,
                    "key_exprs": [k.format(key=user) for k in keys],
                }
            )
        if ids:
            # A linked router carries no user name on its link: it is known by its certificate.
            who = "cert_common_names" if role == "router" else "usernames"
            subjects.append({"id": f"user-{user}", who: [user]})
            policies.append({"id": f"user-{user}", "rules": ids, "subjects": [f"user-{user}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
