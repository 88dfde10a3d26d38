"""`swarm up`'s child command lines (swarm/run/launcher.py) are made in one place and parsed by
the real parser: an option renamed in swarm/cli/ fails here, not in a lab."""

from pathlib import Path

import pytest

from swarm.cli import build_parser
from swarm.run.host_plan import UpOptions, host_plan
from swarm.run.launcher import RoleCommands
from swarm.scenario.config import Scenario

SC = Path("/runs/lab/scenario.json")
REPORT = Path("/runs/lab/report.json")


def _commands(options: UpOptions) -> RoleCommands:
    plan = host_plan(options, Scenario(robots=3), {})
    return RoleCommands(plan, options, SC, REPORT)


def _parse(argv: list[str]):
    return build_parser().parse_args(argv)


def test_every_role_of_a_simulated_host_parses_with_what_it_was_given():
    options = UpOptions(run="lab", listen=["tcp/127.0.0.1:7999"], trace="t.json", wait_start=True)
    commands = _commands(options)
    router = _parse(commands.router())
    assert router.listen == ["tcp/127.0.0.1:7999"] and not router.peer
    for argv in (commands.world(), commands.supervisor(True), commands.agent("r002")):
        args = _parse(argv)
        assert (args.connect, args.run, args.scenario) == ("tcp/127.0.0.1:7999", "lab", str(SC))
    assert _parse(commands.world()).supervised
    sup = _parse(commands.supervisor(exit_when_done=True))
    assert sup.report == str(REPORT) and sup.exit_when_done and sup.wait_start
    assert sup.trace == str(Path("t.json").resolve())
    assert not _parse(commands.supervisor(exit_when_done=False)).exit_when_done
    agent = _parse(commands.agent("r002"))
    assert agent.key == "r002" and agent.hal == "simulated"
    dash = _parse(commands.dashboard())
    assert (dash.run, dash.port) == ("lab", 8080)
    record = _parse(commands.record(Path("/runs/lab/bag")))
    assert record.out == "/runs/lab/bag" and record.run == "lab"


def test_a_scarab_host_gives_its_ros2_configs_to_world_tracker_and_agents():
    options = UpOptions(
        run="lab",
        roles=["router", "tracker", "supervisor", "agents"],
        peers=["tcp/10.0.0.2:7447"],
        hal="scarab",
        hal_config="/etc/robot.toml",
        tracker_smoothing=2.0,
    )
    commands = _commands(options)
    assert _parse(commands.router()).peer == ["tcp/10.0.0.2:7447"]
    agent = _parse(commands.agent("r01"))
    assert agent.hal == "scarab" and agent.hal_config == "/etc/robot.toml"
    tracker = _parse(commands.tracker())
    assert tracker.ros2 == "/etc/robot.toml" and tracker.smoothing == 2.0
    assert _parse(commands.world()).ros2 == "/etc/robot.toml"


def test_options_from_the_command_line_reach_the_plan():
    args = _parse(["up", "--roles", "router, agents", "--robot-keys", "r01,r02", "--port", "7555"])
    options = UpOptions.from_args(args)
    assert options.roles == ["router", "agents"] and options.robot_keys == ["r01", "r02"]
    assert options.run is None and options.record  # --run's "demo": a fresh name
    plan = host_plan(options, Scenario(), {"run": "from-host-file"})
    assert plan.run == "from-host-file" and plan.listen == ["tcp/127.0.0.1:7555"]
    with pytest.raises(ValueError, match="both publish the truth"):
        host_plan(UpOptions(roles=["world", "tracker"]), Scenario(), {})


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
    with pytest.raises(SystemExit):
        _parse(["experiment", "sweep", "--values", "1,2"])  # --param is required
