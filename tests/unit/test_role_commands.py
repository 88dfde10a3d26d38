"""`swarm up`'s children start from typed role specs (swarm/run/role_spec.py) made in one place
(swarm/run/launcher.py): each is written, started as `swarm ROLE --spec FILE`, and read back by
the real parser and the role's own loader; an option renamed fails here, not in a lab."""

import json
from pathlib import Path

import msgspec
import pytest

from swarm.cli import build_parser
from swarm.cli.options import role_spec
from swarm.run import role_spec as rs
from swarm.run.host_plan import HostSettings, UpOptions, host_plan
from swarm.run.launcher import RoleCommands
from swarm.scenario.config import Scenario
from swarm.scenario.faults import Fault

REPORT = Path("/runs/lab/report.json")
OPTIONS = {
    "router": rs.RouterOptions,
    "world": rs.WorldOptions,
    "tracker": rs.TrackerOptions,
    "agent": rs.AgentOptions,
    "supervisor": rs.SupervisorOptions,
    "dashboard": rs.DashboardOptions,
    "record": rs.RecordOptions,
}


def _commands(options: UpOptions, folder: Path, sc: Scenario | None = None) -> RoleCommands:
    sc = sc or Scenario(robots=3)
    return RoleCommands(host_plan(options, sc), options, sc, REPORT, folder)


def _parse(argv: list[str]):
    return build_parser().parse_args(argv)


def _started(commands: RoleCommands, name: str, spec: rs.RoleSpec):
    """What the process `name` reads when started from `spec` as the launcher starts it."""
    argv = commands.argv(name, spec)
    assert argv[1:] == ["--spec", str(commands.folder / "specs" / f"{name}.json")]
    read, options = role_spec(_parse(argv), OPTIONS[argv[0]])
    assert read == spec
    return read, options


def test_every_role_of_a_simulated_host_starts_from_what_it_was_given(tmp_path):
    host = HostSettings(run="lab", listen=["tcp/127.0.0.1:7999"])
    host = msgspec.structs.replace(
        host, supervisor=rs.SupervisorOptions(trace="t.json", wait_start=True)
    )
    options = UpOptions(host=host)
    sc = Scenario(robots=3, faults=(Fault("kill", 1, 2.0),), link="wifi-lab")
    commands = _commands(options, tmp_path, sc)
    _, router = _started(commands, "router", commands.router())
    assert router.listen == ["tcp/127.0.0.1:7999"] and not router.peer
    for name, spec in (
        ("world", commands.world()),
        ("supervisor", commands.supervisor(True)),
        ("agent-000", commands.agent("r002")),
    ):
        read, _ = _started(commands, name, spec)
        assert (read.connect, read.run, read.scenario) == ("tcp/127.0.0.1:7999", "lab", sc)
    _, world = _started(commands, "world", commands.world())
    assert world.supervised and world.departed == "keep"  # a killed robot's body stays
    _, sup = _started(commands, "supervisor", commands.supervisor(exit_when_done=True))
    assert sup.report == str(REPORT) and sup.exit_when_done and sup.wait_start
    assert sup.trace == str(Path("t.json").resolve())
    assert not commands.supervisor(exit_when_done=False).options.exit_when_done
    _, agent = _started(commands, "agent-000", commands.agent("r002"))
    assert agent.key == "r002" and agent.hal == "simulated"
    dash, dash_options = _started(commands, "dashboard", commands.dashboard())
    assert (dash.run, dash_options.port, dash.scenario) == ("lab", 8080, None)
    record, record_options = _started(commands, "record", commands.record(Path("/runs/lab/bag")))
    assert record_options.out == "/runs/lab/bag" and record.run == "lab"


def test_a_scarab_host_gives_its_ros2_configs_to_world_tracker_and_agents(tmp_path):
    options = UpOptions(
        host=HostSettings(
            run="lab",
            roles=["router", "tracker", "supervisor", "agents"],
            peers=["tcp/10.0.0.2:7447"],
            agent=rs.AgentOptions(hal="scarab", hal_config="/etc/robot.toml"),
            tracker=rs.TrackerOptions(smoothing=2.0),
        )
    )
    commands = _commands(options, tmp_path)
    assert commands.router().options.peer == ["tcp/10.0.0.2:7447"]
    _, agent = _started(commands, "agent-000", commands.agent("r01"))
    assert agent.hal == "scarab" and agent.hal_config == "/etc/robot.toml"
    _, tracker = _started(commands, "tracker", commands.tracker())
    assert tracker.ros2 == "/etc/robot.toml" and tracker.smoothing == 2.0
    assert commands.world().options.ros2 == "/etc/robot.toml"


def test_a_role_run_by_hand_gets_the_same_spec_from_its_flags(tmp_path):
    argv = ["world", "--connect", "tcp/127.0.0.1:7999", "--run", "lab", "--robots", "3"]
    by_hand, options = role_spec(_parse([*argv, "--supervised"]), rs.WorldOptions)
    assert options.supervised and by_hand.scenario == Scenario(robots=3)
    written = rs.write_spec(tmp_path / "world.json", by_hand)
    assert role_spec(_parse(["world", "--spec", str(written)]), rs.WorldOptions)[0] == by_hand


@pytest.mark.parametrize(
    ("content", "error"),
    [
        ("{", "role spec"),  # not JSON
        ('{"options": {"role": "world", "arena": "wide"}}', r"\$.options.arena"),
        ('{"options": {"role": "world", "speed": 3}}', "speed"),  # no such option
        ('{"options": {"role": "agent"}}', "the agent's, not the world's"),
        ('{"options": {"role": "world"}, "scenario": {"robots": -1}}', "robots must be >= 0"),
        (
            '{"options": {"role": "world"}, "scenario": {"controller": {"gain_orbit": -1}}}',
            "gain_orbit",
        ),
    ],
)
def test_a_bad_spec_file_is_refused_naming_the_file_and_the_fault(tmp_path, content, error):
    path = tmp_path / "spec.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=error) as caught:
        role_spec(_parse(["world", "--spec", str(path)]), rs.WorldOptions)
    assert str(path) in str(caught.value)


def test_a_spec_and_flags_together_are_refused(tmp_path):
    spec = rs.RoleSpec(options=rs.WorldOptions(), scenario=Scenario())
    path = rs.write_spec(tmp_path / "w.json", spec)
    with pytest.raises(ValueError, match="--robots"):
        role_spec(_parse(["world", "--spec", str(path), "--robots", "4"]), rs.WorldOptions)
    assert json.loads(path.read_text())["options"]["role"] == "world"


def test_options_from_the_command_line_reach_the_plan():
    args = _parse(["up", "--roles", "router, agents", "--robot-keys", "r01,r02", "--port", "7555"])
    options = UpOptions.from_args(args)
    assert options.host.roles == ["router", "agents"]
    assert options.host.robot_keys == ["r01", "r02"]
    assert options.host.run is None and options.record  # --run's "demo": a fresh name
    plan = host_plan(options, Scenario(), HostSettings(run="from-host-file", roles=["world"]))
    assert plan.run == "from-host-file" and plan.listen == ["tcp/127.0.0.1:7555"]
    assert plan.roles == ["router", "agents"]  # the command line over the host file
    assert plan.dashboard_port == 8080
    with pytest.raises(ValueError, match="both publish the truth"):
        host_plan(UpOptions(host=HostSettings(roles=["world", "tracker"])), Scenario())


@pytest.mark.parametrize(
    ("argv", "foreign"),
    [
        (["experiment", "table3"], ["--per-band", "3"]),  # table2's
        (["experiment", "table2"], ["--ablation"]),  # table3's
        (["experiment", "ablation"], ["--set", "gain_orbit=1"]),  # runs every deviation as is
        (["experiment", "report", "--out", "x"], ["--workers", "2"]),  # not a batch
        (["experiment", "sweep", "--param", "a", "--values", "1"], ["--rows", "alone"]),
    ],
)
def test_each_experiment_verb_takes_only_its_own_options(argv, foreign, capsys):
    build_parser().parse_args(argv)
    with pytest.raises(SystemExit):
        build_parser().parse_args(argv + foreign)
    assert "unrecognized arguments" in capsys.readouterr().err


def test_experiment_verbs_keep_their_defaults_and_the_old_spellings():
    t2 = _parse(["experiment", "table2", "--rows", "paper", "--out", "o", "--workers", "2"])
    assert (t2.rows, t2.out, t2.workers, t2.duration, t2.objects) == (
        "paper",
        "o",
        2,
        600.0,
        "torus,L",
    )
    t3 = _parse(["experiment", "table3"])
    assert (t3.rows, t3.trials, t3.duration) == ("alone,both,paper", 10, 400.0)
    assert _parse(["experiment", "faults", "--sizes", "1"]).extra == "1"
    assert _parse(["experiment", "ablation", "--rows", "alone"]).row == "alone"
    lone = _parse(["experiment", "sweep", "--values", "1,2"])  # no --param, no --grid
    with pytest.raises(ValueError, match="sweep needs --param"):
        lone.handler(lone)
    both = _parse(["experiment", "sweep", "--param", "a", "--values", "1", "--grid", "b=2"])
    with pytest.raises(ValueError, match="not both"):
        both.handler(both)
    twice = _parse(["experiment", "sweep", "--grid", "a=1", "--grid", "a=2"])
    with pytest.raises(ValueError, match="once per name"):
        twice.handler(twice)


def test_the_dashboard_port_of_a_host_file_is_used_and_the_command_line_wins(tmp_path):
    from swarm.run.host_plan import load_host_config

    path = tmp_path / "host.toml"
    path.write_text("dashboard_port = 9000\n")
    file = load_host_config(path)
    assert host_plan(UpOptions(), Scenario(), file).dashboard_port == 9000
    options = UpOptions.from_args(_parse(["up", "--dashboard-port", "9100"]))
    assert host_plan(options, Scenario(), file).dashboard_port == 9100


def test_a_host_files_role_tables_and_the_flags_meet_field_by_field(tmp_path):
    from swarm.run.host_plan import load_host_config

    path = tmp_path / "host.toml"
    path.write_text(
        '[agent]\nhal = "scarab"\nhal_config = "robot.toml"\n'
        "[world]\narena = 6.0\n[supervisor]\nwait_start = true\n"
    )
    file = load_host_config(path)
    argv = ["up", "--hal-config", "/etc/r.toml", "--exit-when-done", "--ros2-config", "/etc/w"]
    options = UpOptions.from_args(_parse(argv), file)
    sc = Scenario(robots=3)
    commands = RoleCommands(host_plan(options, sc, file), options, sc, REPORT, tmp_path)
    _, agent = _started(commands, "agent-000", commands.agent("r01"))
    assert (agent.hal, agent.hal_config) == ("scarab", "/etc/r.toml")
    _, world = _started(commands, "world", commands.world())
    assert (world.arena, world.ros2, world.supervised) == (6.0, "/etc/w", True)
    _, sup = _started(commands, "supervisor", commands.supervisor(exit_when_done=True))
    assert sup.wait_start and sup.report == str(REPORT)
    assert commands.world().options.ros2 == "/etc/w"
    plain = host_plan(
        UpOptions.from_args(_parse(["up", "--hal", "simulated"]), file), Scenario(), file
    )
    assert plain.agent.hal == "simulated"  # a flag given wins even at its default value
    assert load_host_config(path).agent.hal_config == str(tmp_path / "robot.toml")


def test_an_agent_table_naming_a_key_is_refused(tmp_path):
    from swarm.run.host_plan import load_host_config

    path = tmp_path / "host.toml"
    path.write_text('[agent]\nkey = "r01"\n')
    with pytest.raises(ValueError, match=r"\[agent\] key"):
        load_host_config(path)


def test_a_roles_flags_and_swarm_ups_come_from_its_options_struct():
    agent = _parse(["agent"])
    assert (agent.hal, agent.hal_config, agent.key) == ("simulated", None, None)
    up = _parse(["up"])
    assert (up.hal, up.hal_config, up.report, up.wait_start, up.world_ros2) == (
        None, None, None, False, None,
    )  # fmt: skip
    given = _parse(["up", "--hal", "scarab", "--ros2-config", "/etc/w.toml", "--wait-start"])
    assert (given.hal, given.world_ros2, given.wait_start) == ("scarab", "/etc/w.toml", True)
    with pytest.raises(SystemExit):
        _parse(["agent", "--hal", "lego"])  # the Literal's values are the choices
