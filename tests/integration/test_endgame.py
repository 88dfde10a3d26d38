"""The method alone finishes the job: on fixed tuning seeds, with the supervisor's reference
governor and goal correction off, the robots' own end-game (swarm/control/reference.py) carries
the L to within eps + l of the goal (with the end-game off the same trial stops short of it),
and recapture brings to the goal a torus that slipped out of its ring (an escape: no success)."""

from swarm.experiment import trials as ex
from swarm.run.inprocess import run_inprocess

SEED = 7002  # the tuning block's second L trial at n = 7 (docs/results/ablation-alone)


def _trial(controller: dict, duration: float) -> dict:
    sc = ex.e1_scenario("L", 7, SEED, duration, controller, ex.SUPERVISOR_ROWS["alone"])
    assert not sc.reference_governor and not sc.goal_correction
    results, _ = run_inprocess(sc, scans=False)
    return results


def test_the_end_game_brings_the_l_home_without_the_supervisors_corrections():
    home = _trial({}, 150.0)
    assert home["success"], home["reason"]
    assert home["goal_corrections"] == 0 and home["supervisor_pose_source"] == "tracker"
    short = _trial({"endgame": "off"}, 150.0)
    assert not short["success"]
    assert short["min_goal_distance"] > 0.13  # eps + l: the L rests where the ring leaves room


def test_recapture_carries_home_a_torus_that_slipped_out_of_its_ring():
    """Tuning seed 6001, six robots, without the ċ feed-forward (with it this ring does not let
    the torus go): the torus slips out between two robots of the ring, an escape and so no
    success; with the judge only counting it, recapture (the default) brings the torus to the
    goal, and without recapture the ring stays closed beside the object until the timeout."""

    def trial(controller: dict, verdict: str = "count") -> dict:
        controller = {"feedforward": False, **controller}
        scenario = {**ex.SUPERVISOR_ROWS["alone"], "escape_verdict": verdict}
        sc = ex.e1_scenario("torus", 6, 6001, 180.0, controller, scenario)
        return run_inprocess(sc, scans=False)[0]

    home = trial({})
    assert not home["success"] and home["escapes"] >= 1
    assert home["reason"].startswith("object held at the goal after"), home["reason"]
    lost = trial({"endgame_recapture": None, "transport_recapture": None})
    assert not lost["success"] and lost["escapes"] >= 1 and "timeout" in lost["reason"]
    failed = trial({}, "failure")  # the paper's rule: the escape ends the run
    assert not failed["success"] and "escaped the cage" in failed["reason"]
    assert failed["t_first_escape"] == home["t_first_escape"]
