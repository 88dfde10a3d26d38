"""TLS, authentication and access control, with certificates this test makes itself.

A router on a TLS endpoint with a user/password dictionary and the role ACL of
swarm/protocol/security.py; every process of a lockstep swarm has its own credential. Nobody
without a credential gets in, and a robot's credential cannot forge the task or another
robot's state.
"""

import json
import shutil
import subprocess
import time
from pathlib import Path

import pytest
import zenoh

from swarm.protocol import bus, security, zenoh_config
from swarm.protocol import scarab_ros2 as ri
from swarm.protocol.messages import ObjectSpec, RobotState, Task, Trajectory, encode
from swarm.protocol.ros2 import deserialize, serialize, type_hash
from swarm.run.inprocess import run_inprocess
from swarm.run.processes import free_port
from swarm.scenario.config import Scenario
from tests.support.swarm_run import SwarmRun, agent_keys

pytestmark = pytest.mark.timeout(300)

USERS = ["supervisor", "world", "monitor", "dashboard", "r00", "r01", "r02", "r03"]
ROLES = {
    "supervisor": "supervisor",
    "world": "world",
    "monitor": "monitor",
    "dashboard": "dashboard",
    **{f"r{i:02d}": "robot" for i in range(4)},
}


def openssl(*argv: str, cwd: Path) -> None:
    subprocess.run(["openssl", *argv], cwd=cwd, check=True, capture_output=True)


@pytest.fixture
def pki(tmp_path):
    """A CA, the router's certificate (for 127.0.0.1), a password per user, and a security
    file per user and for the router."""
    if shutil.which("openssl") is None:
        pytest.skip("the security tests make their certificates with openssl, not found")
    d = tmp_path / "pki"
    d.mkdir()
    openssl(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-days",
        "2",
        "-subj",
        "/CN=swarm test CA",
        "-keyout",
        "ca-key.pem",
        "-out",
        "ca.pem",
        cwd=d,
    )
    openssl(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-subj",
        "/CN=127.0.0.1",
        "-keyout",
        "router-key.pem",
        "-out",
        "router.csr",
        cwd=d,
    )
    (d / "san.ext").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    openssl(
        "x509",
        "-req",
        "-in",
        "router.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca-key.pem",
        "-CAcreateserial",
        "-days",
        "2",
        "-extfile",
        "san.ext",
        "-out",
        "router.pem",
        cwd=d,
    )
    passwords = {u: f"pw-{u}-{i}" for i, u in enumerate(USERS)}
    (d / "users.txt").write_text("".join(f"{u}:{p}\n" for u, p in passwords.items()))
    for user, password in passwords.items():
        (d / f"{user}.toml").write_text(
            f'user = "{user}"\npassword = "{password}"\nroot_ca = "ca.pem"\n'
        )
    roles = "".join(f'{u} = "{r}"\n' for u, r in ROLES.items())
    (d / "router.toml").write_text(
        'root_ca = "ca.pem"\n[router]\ncertificate = "router.pem"\nprivate_key = "router-key.pem"\n'
        f'dictionary = "users.txt"\n[router.roles]\n{roles}'
    )
    return d


def session_as(pki: Path, endpoint: str, user: str | None, password: str | None = None):
    """A client session with `user`'s credential (a wrong `password` if given); None: none."""
    cfg = zenoh_config._base_config("client")
    cfg["connect"] = {"endpoints": [endpoint]}
    sec = {"root_ca": str(pki / "ca.pem")}
    if user is not None:
        sec |= security.load(pki / f"{user}.toml") | ({"password": password} if password else {})
        return zenoh.open(zenoh.Config.from_json5(json.dumps(security.apply(cfg, sec))))
    cfg["transport"]["link"]["tls"] = {"root_ca_certificate": sec["root_ca"]}
    return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))


def test_without_a_credential_nobody_gets_in(pki, procs):
    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    procs.start(
        "router", "router", "--listen", endpoint, env={security.ENV: str(pki / "router.toml")}
    )
    time.sleep(0.5)
    ok = session_as(pki, endpoint, "monitor")  # the credential works
    bus.close_quietly(ok)
    for who, password in ((None, None), ("monitor", "wrong")):
        with pytest.raises(zenoh.ZError):
            session_as(pki, endpoint, who, password)
    with pytest.raises(zenoh.ZError):  # no plain TCP either
        plain = zenoh_config._base_config("client")
        plain["connect"] = {"endpoints": [f"tcp/127.0.0.1:{port}"]}
        zenoh.open(zenoh.Config.from_json5(json.dumps(plain)))


def test_credentials_publish_only_their_own_keys(pki, procs, tmp_path, run_id):
    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    procs.start(
        "router", "router", "--listen", endpoint, env={security.ENV: str(pki / "router.toml")}
    )
    time.sleep(0.5)
    scenario = dict(
        object="torus", robots=4, clock="lockstep", seed=3, duration=50.0, trajectory="sinusoidal"
    )
    alone, _ = run_inprocess(Scenario(**scenario), keys=agent_keys(4))
    env = {security.ENV: str(pki / "monitor.toml")}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(security.ENV, env[security.ENV])
        run = SwarmRun(procs, endpoint, run_id, tmp_path, **scenario)  # watches as "monitor"
    for role in ("world", "supervisor", "r00", "r01", "r02", "r03"):
        run.env[role] = {security.ENV: str(pki / f"{role}.toml")}
    controls: list[bytes] = []
    ctl_sub = run.session.declare_subscriber(
        run.keys.supervisor_control, lambda s: controls.append(s.payload.to_bytes())
    )
    attacker = session_as(pki, endpoint, "r03")  # a robot's credential
    dashboard = session_as(pki, endpoint, "dashboard")
    try:
        run.start(4)
        run.wait_phase({"approach", "surround", "transport"}, 60)
        fake = Task(
            seq=2**62,
            stamp=0.0,
            object=ObjectSpec(0.5, 0.6, 0.1),
            trajectory=Trajectory(),
            flag="abort",
        )
        forged = RobotState(
            seq=2**62,
            tick=0,
            stamp=0.0,
            x=0.0,
            y=0.0,
            theta=0.0,
            vx=0.0,
            vy=0.0,
            mode=0,
            quorum=7777,  # the forger's mark
            closure=False,
        )
        for _ in range(20):
            attacker.put(run.keys.task, encode(fake))
            attacker.put(run.keys.state("r00"), encode(forged))
            dashboard.put(run.keys.task, encode(fake))
            dashboard.put(run.keys.supervisor_control, b"not a control")  # allowed, and junk
            time.sleep(0.05)
        data = run.wait_report(200)
    finally:
        ctl_sub.undeclare()
        bus.close_quietly(attacker)
        bus.close_quietly(dashboard)
        run.close()
    # The forgeries reached no one (not even the monitor), and the run is the run alone.
    assert run.tasks and all(t.seq < 2**62 and t.object.d_min != 0.5 for t in run.tasks)
    assert run.states and all(s.quorum != 7777 for _, s in run.states)
    assert b"not a control" in controls  # the dashboard may talk to the supervisor
    for key in ("phase", "t_first_closure", "rmse", "mode_regressions", "sim_time"):
        assert data[key] == pytest.approx(alone[key]), key


def test_ros2_topics_under_the_acl(pki, procs, tmp_path, run_id):
    """SCARAB HALs on the world's ROS 2 face with every credential in force: the robots run,
    and one robot's credential cannot drive another robot (its cmd_vel reaches nobody)."""
    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    procs.start(
        "router", "router", "--listen", endpoint, env={security.ENV: str(pki / "router.toml")}
    )
    time.sleep(0.5)
    scenario = tmp_path / "scenario.toml"
    scenario.write_text('object = "torus"\nrobots = 2\nclock = "realtime"\nseed = 1\n')
    common = ["--connect", endpoint, "--run", run_id, "--scenario", str(scenario)]
    procs.start("world", "world", *common, "--ros2", env={security.ENV: str(pki / "world.toml")})
    for key in ("r00", "r01"):
        procs.start(
            f"agent-{key}",
            "agent",
            *common,
            "--key",
            key,
            "--hal",
            "scarab",
            env={security.ENV: str(pki / f"{key}.toml")},
        )
    monitor = session_as(pki, endpoint, "monitor")
    attacker = session_as(pki, endpoint, "r01")
    twists: dict[str, list[tuple[float, float]]] = {"r00": [], "r01": []}
    states: set[str] = set()

    def on_twist(sample):
        msg = deserialize(sample.payload.to_bytes(), ri.TWIST)
        twists[str(sample.key_expr).split("/")[1]].append((msg.linear.x, msg.angular.z))

    subs = [
        monitor.declare_subscriber("0/*/cmd_vel/**", on_twist),
        monitor.declare_subscriber(
            bus.Keys(run_id).all_states, lambda s: states.add(bus.Keys.robot_of(str(s.key_expr)))
        ),
    ]
    try:
        deadline = time.monotonic() + 30
        while states != {"r00", "r01"} and time.monotonic() < deadline:
            time.sleep(0.2)
        assert states == {"r00", "r01"}  # frames in, states out: both HALs work under the ACL
        key = f"0/r00/cmd_vel/geometry_msgs::msg::dds_::Twist_/{type_hash(ri.TWIST)}"
        own = key.replace("/r00/", "/r01/")
        for _ in range(10):
            attacker.put(key, serialize(ri.twist_msg(0.2424, 0.0), ri.TWIST))
            attacker.put(own, serialize(ri.twist_msg(0.1313, 0.0), ri.TWIST))
            time.sleep(0.05)
        time.sleep(0.5)
    finally:
        for sub in subs:
            sub.undeclare()
        bus.close_quietly(attacker)
        bus.close_quietly(monitor)
    assert twists["r00"] and all(v != pytest.approx(0.2424) for v, _ in twists["r00"])
    assert any(v == pytest.approx(0.1313) for v, _ in twists["r01"])  # its own key: allowed
