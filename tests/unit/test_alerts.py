"""The operator's alerts (swarm/supervisor/alerts.py): each raised once when it happens, from
what the supervisor hears, and cleared when it ends."""

from swarm.protocol.messages import RobotState
from swarm.supervisor.alerts import AlertBook


def _state(stamp: float, battery: float = 0.9, regressions=None, link=None) -> RobotState:
    return RobotState(
        seq=int(stamp * 20) + 1, tick=int(stamp * 20), stamp=stamp, x=0.0, y=0.0, theta=0.0,
        vx=0.0, vy=0.0, mode=2, quorum=3, closure=True, battery=battery,
        regressions=regressions or {}, link=link or {},
    )  # fmt: skip


def _kinds(book: AlertBook) -> list[tuple[str, str | None]]:
    return [(a.kind, a.robot) for a in book.take_new()]


def test_a_robot_silent_then_back_then_gone_and_a_low_battery_are_told_once_each():
    book = AlertBook()
    book.observe(1.0, {"r0": _state(1.0), "r1": _state(1.0)}, True)
    assert _kinds(book) == []
    book.observe(1.5, {"r0": _state(1.5, battery=0.15), "r1": _state(1.0)}, True)
    book.observe(2.1, {"r0": _state(2.1, battery=0.15), "r1": _state(1.0)}, True)
    assert _kinds(book) == [("battery_low", "r0"), ("robot_silent", "r1")]
    book.observe(2.2, {"r0": _state(2.2, battery=0.15), "r1": _state(2.2)}, True)
    assert _kinds(book) == [("robot_back", "r1")]
    book.observe(2.3, {"r0": _state(2.3, battery=0.15)}, True)
    assert _kinds(book) == [("robot_gone", "r1")]
    assert book.counts == {"battery_low": 1, "robot_silent": 1, "robot_back": 1, "robot_gone": 1}
    assert [a.kind for a in book.latest][-1] == "robot_gone"


def test_a_regression_the_tracker_and_a_bad_link_are_told():
    book = AlertBook()
    book.observe(0.0, {"r0": _state(0.0, link={"state sent": 0, "state lost": 0})}, True)
    book.observe(0.5, {"r0": _state(0.5, regressions={"quorum": 1})}, False)
    assert _kinds(book) == [("regressed", "r0")]
    book.observe(1.6, {"r0": _state(1.6, regressions={"quorum": 1})}, False)
    assert _kinds(book) == [("tracker_lost", None)]
    link = {"state sent": 100, "state lost": 30, "state late": 5}
    book.observe(6.0, {"r0": _state(6.0, regressions={"quorum": 1}, link=link)}, True)
    assert _kinds(book) == [("link_bad", "r0"), ("tracker_back", None)]


def test_a_robot_whose_token_went_and_came_back_is_told_back():
    book = AlertBook()
    book.observe(1.0, {"r0": _state(1.0)}, True)
    book.observe(1.5, {}, True)
    book.observe(3.0, {"r0": _state(3.0)}, True)
    assert _kinds(book) == [("robot_gone", "r0"), ("robot_back", "r0")]
