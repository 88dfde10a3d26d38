"""Scenario files and object files: what `swarm up --scenario` and `--object PATH` read."""

import pytest

from swarm.scenario import Scenario, load_object, load_scenario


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


def test_scenario_defaults_are_the_papers_setup():
    sc = Scenario()
    assert (sc.object, sc.eps, sc.spawn_inner, sc.spawn_outer) == ("torus", 0.08, 1.0, 3.0)
    assert sc.tracker_sigma_xy == 0.025 and sc.tracker_sigma_theta_deg == 5.0


def test_reference_governor_switch_reaches_the_supervisor():
    from swarm.supervisor import DEFAULT_GOVERNOR, governor_for

    assert governor_for(Scenario()) == DEFAULT_GOVERNOR
    assert governor_for(Scenario(reference_governor=False)) is None
