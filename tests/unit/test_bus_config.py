"""Zenoh configuration as files, as rmw_zenoh users give it: a router's and a session's json5
file, the rmw_zenoh environment variables, and the lab's shipped files."""

import json
from pathlib import Path

import pytest
import zenoh

from swarm.protocol import zenoh_config
from swarm.run import lab_configs

LAB = Path(__file__).resolve().parents[2] / "deploy" / "lab" / "zenoh"
ROUTER_FILE = """{
  // a router as a lab writes it: rmw_zenohd's lease, its own endpoint
  mode: "router",
  listen: { endpoints: ["tcp/127.0.0.1:17601"] },
  scouting: { multicast: { enabled: true } },
  transport: { link: { tx: { lease: 10000, keep_alive: 4 } } },
}
"""


def value(config: zenoh.Config, key: str):
    return json.loads(config.get_json(key))


@pytest.fixture
def router_file(tmp_path):
    path = tmp_path / "router.json5"
    path.write_text(ROUTER_FILE)
    return path


def test_a_router_file_keeps_its_lease_and_endpoints_and_loses_multicast(router_file):
    config = zenoh_config.router_config(None, None, router_file)
    assert value(config, "transport/link/tx/lease") == 10000
    assert value(config, "listen/endpoints") == ["tcp/127.0.0.1:17601"]
    assert value(config, "scouting/multicast/enabled") is False  # never on (README)
    over = zenoh_config.router_config(["tcp/127.0.0.1:17602"], ["tcp/127.0.0.1:17603"], router_file)
    assert value(over, "listen/endpoints") == ["tcp/127.0.0.1:17602"]
    assert value(over, "connect/endpoints") == ["tcp/127.0.0.1:17603"]
    assert value(over, "transport/link/tx/lease") == 10000


def test_the_rmw_zenoh_variables_are_honoured(router_file, tmp_path, monkeypatch):
    monkeypatch.setenv(zenoh_config.ROUTER_CONFIG_ENV, str(router_file))
    assert value(zenoh_config.router_config(None), "listen/endpoints") == ["tcp/127.0.0.1:17601"]
    session = tmp_path / "session.json5"
    session.write_text('{ mode: "peer", transport: { link: { tx: { lease: 7000 } } } }')
    monkeypatch.setenv(zenoh_config.SESSION_CONFIG_ENV, str(session))
    client = zenoh_config.client_config("tcp/127.0.0.1:17604")
    assert value(client, "mode") == "client"  # a swarm process is a client of its router
    assert value(client, "transport/link/tx/lease") == 7000
    assert value(client, "connect/endpoints") == ["tcp/127.0.0.1:17604"]
    monkeypatch.setenv(zenoh_config.OVERRIDE_ENV, 'transport/link/tx/lease=3000;mode="client"')
    assert value(zenoh_config.client_config(), "transport/link/tx/lease") == 3000
    assert value(zenoh_config.router_config(None), "transport/link/tx/lease") == 3000


def test_without_files_the_projects_own_lease(monkeypatch):
    for name in (
        zenoh_config.ROUTER_CONFIG_ENV,
        zenoh_config.SESSION_CONFIG_ENV,
        zenoh_config.OVERRIDE_ENV,
    ):
        monkeypatch.delenv(name, raising=False)
    assert value(zenoh_config.client_config(), "transport/link/tx/lease") == zenoh_config.LEASE_MS
    assert value(zenoh_config.router_config(), "listen/endpoints") == [
        zenoh_config.DEFAULT_ENDPOINT
    ]


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("lease", r"ZENOH_CONFIG_OVERRIDE: 'lease' is not KEY=VALUE"),
        ('transport/link/tx/lease="soon"', r"ZENOH_CONFIG_OVERRIDE: transport/link/tx/lease="),
        ("no/such/key=1", r"ZENOH_CONFIG_OVERRIDE: no/such/key=1"),
    ],
)
def test_a_bad_override_is_named(monkeypatch, override, match):
    monkeypatch.setenv(zenoh_config.OVERRIDE_ENV, override)
    with pytest.raises(ValueError, match=match):
        zenoh_config.client_config()


def test_a_bad_config_file_is_named(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: router ")
    with pytest.raises(ValueError, match=r"zenoh config file .*bad\.json5"):
        zenoh_config.router_config(None, None, bad)
    with pytest.raises(ValueError, match=r"zenoh config file .*missing\.json5"):
        zenoh_config.router_config(None, None, tmp_path / "missing.json5")


def test_the_shipped_lab_files_are_what_the_lab_description_makes():
    made = lab_configs.configs()
    assert sorted(p.name for p in LAB.glob("*.json5")) == sorted(made)
    for name, cfg in made.items():
        path = LAB / name
        again = "python -m swarm.run.lab_configs deploy/lab/zenoh"
        assert path.read_text() == lab_configs.render(cfg), f"{name} differs: run {again}"
        config = zenoh.Config.from_file(str(path))
        assert value(config, "transport/link/tx/lease") == lab_configs.LEASE_MS
        assert value(config, "scouting/multicast/enabled") is False


def test_every_lab_router_denies_by_default_and_lets_a_robot_publish_only_its_own_keys():
    for name, cfg in lab_configs.configs().items():
        if cfg["mode"] != "router":
            continue
        acl = cfg["access_control"]
        assert acl["enabled"] and acl["default_permission"] == "deny", name
        rules = {r["id"]: r for r in acl["rules"]}
        r01 = [rules[i] for p in acl["policies"] if p["id"] == "user-r01" for i in p["rules"]]
        keys = {k for r in r01 for k in r["key_exprs"]}
        assert "swarm/*/robot/r01/**" in keys and "*/r01/**" in keys
        published = {k for r in r01 if "put" in r["messages"] for k in r["key_exprs"]}
        assert not any("r02" in k or k in ("**", "swarm/*/task") for k in published), name
