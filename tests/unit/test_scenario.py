"""Scenario files and object files: what `swarm up --scenario` and `--object PATH` read."""

import math
from pathlib import Path

import pytest

from swarm.scenario.config import Scenario, load_object, load_scenario


def test_scenario_file_with_a_polygon_object(tmp_path):
    (tmp_path / "square.toml").write_text(
        "[object]\nvertices = [[0, 0], [0.8, 0], [0.8, 0.8], [0, 0.8]]\nmass = 4.0\n"
        "friction = 0.3\n"
    )
    (tmp_path / "run.toml").write_text(
        'object = "square.toml"\nrobots = 7\nseed = 9\nclock = "lockstep"\n'
        'trajectory = "polyline"\npoints = [[1.0, 0.0], [1.0, 1.0]]\n'
        'controller = { gain_surround = 12.0, adjacent_rule = "tangent" }\n'
    )
    sc = load_scenario(tmp_path / "run.toml", seed=10)
    assert sc.robots == 7 and sc.seed == 10  # the CLI wins over the file
    shape = sc.shape()
    assert shape.mass == 4.0 and shape.friction == 0.3
    assert shape.d_min == pytest.approx(0.8) and shape.d_max == pytest.approx(0.8 * 2**0.5)
    assert sc.params().gain_surround == 12.0 and sc.params().adjacent_rule == "tangent"
    cage = sc.cage()
    assert cage.radius == pytest.approx(0.4 * 2**0.5 + 0.2 + 0.08)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("robots = 3\nrobts = 4\n", "unknown keys"),
        ('clock = "sometimes"\n', "clock"),
        ("controller = { gain_aproach = 1.0 }\n", "unknown parameter"),
        ("controller = { length_unit = -1.0 }\n", "length_unit"),
        ("robots = [\n", "scenario file"),
        ('robots = "four"\n', r"bad.toml: Expected `int`, got `str` - at `\$.robots`"),
        ("goal = [1.0]\n", r"bad.toml: .*at `\$.goal`"),
        ('controller = { gain_orbit = "fast" }\n', r"bad.toml: .*`float`.*`\$.gain_orbit`"),
        ("controller = { debounce_ticks = 2.5 }\n", r"bad.toml: .*`int`.*`\$.debounce_ticks`"),
    ],
)
def test_bad_scenarios_say_what_is_wrong(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_scenario(path)


def test_bad_object_files_say_what_is_wrong(tmp_path):
    path = tmp_path / "obj.toml"
    path.write_text("[thing]\nvertices = []\n")
    with pytest.raises(ValueError, match=r"\[object\] table"):
        load_object(path)
    with pytest.raises(ValueError, match="object file"):
        load_object(tmp_path / "missing.toml")
    path.write_text('[object]\nvertices = [[0, 0], [1, 0], [0, 1]]\nmass = "heavy"\n')
    with pytest.raises(
        ValueError, match=r"obj.toml: \[object\] mass must be a number, got 'heavy'"
    ):
        load_object(path)
    path.write_text("[object]\nvertices = [[0, 0], [1, 0], [1]]\n")
    with pytest.raises(ValueError, match=r"obj.toml: \[object\]"):
        load_object(path)


def test_scenario_defaults_are_the_papers_setup():
    sc = Scenario()
    assert (sc.object, sc.eps, sc.spawn_inner, sc.spawn_outer) == ("torus", 0.08, 1.0, 3.0)
    assert sc.tracker_sigma_xy == 0.025 and sc.tracker_sigma_theta_deg == 5.0


def test_reference_governor_switch_reaches_the_supervisor():
    from swarm.supervisor.corrections import DEFAULT_GOVERNOR
    from swarm.supervisor.setup import governor_for

    assert governor_for(Scenario(reference_governor=True)) == DEFAULT_GOVERNOR
    assert governor_for(Scenario()) is None  # the robots pace themselves (local_governor)


def _big_polygon(tmp_path, side: float = 6.0):
    path = tmp_path / "slab.toml"
    path.write_text(f"[object]\nvertices = [[0, 0], [{side}, 0], [{side}, {side}], [0, {side}]]\n")
    return str(path)


def test_team_sizes_follow_the_ring_gap_and_the_sensing_radius(tmp_path):
    """The torus closes with 4 (Table III's team: the exact ring gap, below eq 15's n_min = 5) and
    not 3; on a 6 m square robots 2.5 m apart on the ring hear each other only from n = 12 on,
    although eq 15 asks for 4: n_min and the admissible range say so."""
    torus = Scenario(object="torus")
    assert torus.cage().n_min == 5 and torus.cage().n_close == 4
    assert torus.team_range()[0] == 4
    big = Scenario(object=_big_polygon(tmp_path), spawn_inner=0.5, spawn_outer=1.5)
    cage = big.cage()
    assert cage.radius == pytest.approx(3 * 2**0.5 + 0.28)
    assert cage.n_min == cage.n_close == 12
    chord = [2 * cage.radius * math.sin(math.pi / n) for n in (11, 12)]
    assert chord[1] <= 2.5 < chord[0]
    assert big.team_range() == (12, 70)


@pytest.mark.parametrize(
    ("robots", "match"),
    [(3, r"cannot close the cage.*admissible: 4 to 66 robots"), (80, r"do not fit.*4 to 66")],
)
def test_an_inadmissible_team_is_refused_with_the_range(robots, match):
    with pytest.raises(ValueError, match=match):
        Scenario(object="torus", robots=robots).check_team()
    Scenario(object="torus", robots=4).check_team()


def test_swarm_run_refuses_a_team_that_cannot_close_before_it_runs():
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "swarm", "run", "--robots", "3", "--no-laser"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "3 robots on 'torus'" in done.stderr and "admissible: 4 to 66 robots" in done.stderr


def test_the_workspace_radius_follows_the_scenario_unless_given(tmp_path):
    assert Scenario(object="L").params().workspace_radius == 5.0  # the paper's objects: 5 m
    big = Scenario(object=_big_polygon(tmp_path))
    assert big.params().workspace_radius == pytest.approx(big.cage().radius + 3.0 + 1.0)
    given = Scenario(object=_big_polygon(tmp_path), controller={"workspace_radius": 7.5})
    assert given.params().workspace_radius == 7.5


EXAMPLES = sorted(Path(__file__).resolve().parents[2].glob("examples/*.toml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_every_example_loads_and_its_team_can_cage_its_object(path):
    sc = load_scenario(path)
    lo, hi = sc.team_range()
    assert lo <= sc.robots <= hi, (path.name, sc.robots, (lo, hi))
    assert sc.check_team() is None
    assert path.read_text().startswith("#"), "an example says what it shows and how to run it"


def test_the_examples_cover_what_the_readme_promises():
    names = {p.stem for p in EXAMPLES}
    assert {"torus", "l_shape", "polyline", "beam", "lab_rehearsal"} <= names


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('user = "robot-r01"\nusr = "x"\n', r"sec.toml: Object contains unknown field `usr`"),
        ("password = 12\n", r"sec.toml: Expected `str \| null`, got `int` - at `\$.password`"),
        ('[router]\ncertificate = "c"\n', r"sec.toml: Object missing required field `private_key`"),
        ('[router]\ncertificate = "c"\nprivate_key = "k"\n[router.roles]\nr = 1\n', r"roles"),
    ],
)
def test_bad_security_files_name_the_file_and_the_key(tmp_path, text, match):
    from swarm.protocol import security

    path = tmp_path / "sec.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        security.load(path)


def test_bad_host_files_name_the_file_and_the_key(tmp_path):
    from swarm.run.host_plan import load_host_config

    path = tmp_path / "host.toml"
    path.write_text("dashboard_port = 80.5\n")
    with pytest.raises(ValueError, match=r"host.toml: Expected `int \| null`, got `float`"):
        load_host_config(path)
    path.write_text('[agent]\nhal = "lego"\n')
    with pytest.raises(
        ValueError, match=r"host.toml: Invalid enum value 'lego' - at `\$.agent.hal`"
    ):
        load_host_config(path)
    path.write_text('hal = "scarab"\n')  # the agents' option, in their table
    with pytest.raises(ValueError, match=r"host.toml: Object contains unknown field `hal`"):
        load_host_config(path)


def test_the_overhead_closure_switches_are_checked_by_the_scenario():
    with pytest.raises(ValueError, match="global_closure_rule must be object or gaps"):
        Scenario(global_closure_rule="chords")
    with pytest.raises(ValueError, match="global_closure_hysteresis must be >= 0"):
        Scenario(global_closure_hysteresis=float("nan"))
