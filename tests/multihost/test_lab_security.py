"""Security in the lab topology: an operator host and two robot hosts (network namespaces), each
with its own router, linked over mutual TLS, every user authenticated and the role ACL of
swarm/protocol/security.py on every router (docs/DEPLOYMENT.md).

Robot r02's own credential, on its own host, tries to drive r01 (its ROS 2 `cmd_vel`), to set the
task and to ack a tick; a process without credentials tries to join at all. Nothing of it reaches
robot r01's host, while the legitimate traffic does: the supervisor's task from the operator's
host and r02's own state from the other robot's host, both across two router links.
"""

import json
import time

import pytest

from tests.support import pki

pytestmark = pytest.mark.timeout(180)

PORT = 7447
LOCAL = f"tcp/127.0.0.1:{PORT}"
USERS = {"supervisor": "supervisor", "r01": "robot", "r02": "robot"}
ROUTERS = {"operator": 1, "router-r01": 2, "router-r02": 3}  # user (and certificate name): host
CMD_VEL_R01 = "0/r01/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_x"


def write_security(d, hosts):
    """The CA, a certificate per router (its user name as common name), the user dictionary, a
    security file per router and per user."""
    pki.make_ca(d)
    ips = {
        1: [hosts.hub_address(2), hosts.hub_address(3)],
        2: [hosts.address(2)],
        3: [hosts.address(3)],
    }
    for name, host in ROUTERS.items():
        pki.make_cert(d, name, name, ["127.0.0.1", *ips[host]])
    every = [*USERS, *ROUTERS]
    passwords = {u: f"pw-{u}-{i}" for i, u in enumerate(every)}
    (d / "users.txt").write_text("".join(f"{u}:{p}\n" for u, p in passwords.items()))
    everyone = {**USERS, **dict.fromkeys(ROUTERS, "router")}
    roles = "".join(f'"{u}" = "{r}"\n' for u, r in everyone.items())
    for name in ROUTERS:
        (d / f"{name}.toml").write_text(
            f'user = "{name}"\npassword = "{passwords[name]}"\nroot_ca = "ca.pem"\n'
            f'[router]\ncertificate = "{name}.pem"\nprivate_key = "{name}-key.pem"\n'
            f'dictionary = "users.txt"\nmutual_tls = true\n[router.roles]\n{roles}'
        )
    for user in USERS:
        (d / f"{user}.toml").write_text(
            f'user = "{user}"\npassword = "{passwords[user]}"\nroot_ca = "ca.pem"\n'
        )


def test_no_credential_and_no_robot_drives_another_robot_across_the_lab(hosts, tmp_path):
    if not pki.available():
        pytest.skip("openssl is not installed (the test makes its certificates with it)")
    d = tmp_path / "pki"
    d.mkdir()
    write_security(d, hosts)
    procs = []

    def start(host, argv, name, credential=None):
        env = {"SWARM_SECURITY": str(d / f"{credential}.toml")} if credential else None
        procs.append(hosts.popen(host, argv, tmp_path / f"{name}.log", env))
        return procs[-1]

    seen = tmp_path / "seen.jsonl"
    try:
        for name, host in ROUTERS.items():
            argv = ["-m", "swarm", "router", "--listen", LOCAL]
            if host == 1:
                for robot_host in (2, 3):
                    argv += ["--peer", f"tls/{hosts.address(robot_host)}:{PORT}"]
            else:
                argv += ["--listen", f"tls/{hosts.address(host)}:{PORT}"]
            start(host, argv, name, name)
        time.sleep(2.0)
        keys = ["swarm/lab/task", "swarm/lab/supervisor/ack", "0/r01/**", "swarm/lab/robot/**"]
        watch = ["-m", "tests.support.lab_party", "watch", LOCAL, str(seen), *keys]
        start(2, watch, "watch", "r01")
        time.sleep(3.0)  # the routers link up and the subscription spreads
        put = ["-m", "tests.support.lab_party", "put", LOCAL, "4"]
        start(1, [*put, "swarm/lab/task=legit-task"], "supervisor", "supervisor")
        start(
            3,
            [
                *put,
                f"{CMD_VEL_R01}=forged-cmd",
                "swarm/lab/task=forged-task",
                "swarm/lab/supervisor/ack=forged-ack",
                "swarm/lab/robot/r02/state=legit-r02",
            ],
            "r02",
            "r02",
        )
        intruder = start(3, ["-m", "tests.support.lab_party", "try", LOCAL], "intruder")
        intruder.wait(30)
        time.sleep(6.0)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except Exception:
                p.kill()
    logs = {p.name: p.read_text() for p in tmp_path.glob("*.log")}
    assert "refused" in logs["intruder.log"], logs["intruder.log"]
    received = [json.loads(line) for line in seen.read_text().splitlines()] if seen.exists() else []
    texts = {text for _, text in received}
    assert not {t for t in texts if t.startswith("forged")}, received
    assert "legit-task" in texts, ("the operator's task did not cross to r01's host", logs)
    assert "legit-r02" in texts, ("r02's own state did not cross two router links", logs)
