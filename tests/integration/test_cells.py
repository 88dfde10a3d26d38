"""Neighbour discovery by spatial cells: agents hear only the states of the cells around them,
and the run is exactly the all-to-all run (every neighbour that matters is within range)."""

import json

import pytest

from swarm.protocol import bus
from swarm.run.inprocess import robot_keys, run_inprocess
from swarm.scenario.config import Scenario

pytestmark = pytest.mark.timeout(200)


def test_cell_keys():
    keys = bus.Keys("run1")
    assert bus.Keys.cell_of(-0.5, 7.9, 4.0) == (-1, 1)
    assert keys.state_in_cell("r01", (-1, 1)) == "swarm/run1/robot/r01/state/-1/1"
    assert keys.states_in_cell((2, 0)) == "swarm/run1/robot/*/state/2/0"
    assert bus.Keys.robot_of(keys.state_in_cell("r01", (-1, 1))) == "r01"
    with pytest.raises(ValueError, match="state_cells"):
        Scenario(state_cells=1.0)  # smaller than the sensing radius


def test_cells_give_the_all_to_all_trajectory(swarm, tmp_path):
    # Four robots on the sinusoid cross cell borders (4 m cells) several times; the trace, tick
    # for tick, must be the in-process runner's, where everyone hears everyone.
    scenario = dict(
        object="torus",
        robots=4,
        clock="lockstep",
        seed=3,
        duration=50.0,
        trajectory="sinusoidal",
        state_cells=4.0,
    )
    alone, alone_trace = run_inprocess(Scenario(**scenario), trace=True)
    run = swarm(**scenario)
    trace = tmp_path / "trace.json"
    run.start_world()
    run.start_supervisor("--trace", str(trace))
    for key in robot_keys(4):
        run.start_agent(key)
    data = run.wait_report(150)
    for key in ("phase", "t_first_closure", "rmse", "mode_regressions", "sim_time"):
        assert data[key] == pytest.approx(alone[key]), key
    assert json.loads(trace.read_text()) == alone_trace
    cells = {tuple(k.rsplit("/", 2)[-2:]) for k in run.state_keys}
    assert len(cells) > 1  # states went out under more than one cell


def test_cells_must_exceed_the_barrier_radius_by_the_margin():
    with pytest.raises(ValueError, match="4"):
        Scenario(state_cells=3.6)  # wide enough for sensing and the barrier, not the margin
    assert Scenario(state_cells=4.0).state_cells == 4.0
