"""One forged message never takes a key over: `bus.Freshness`, and the launcher's status line."""

import pytest

from swarm.protocol.bus import Freshness
from swarm.protocol.messages import TaskStatus, encode
from swarm.run.launcher import StatusBoard

REAL, FORGER = "zid-real/3", "zid-forger/1"


def test_in_window_news_is_believed_old_news_is_stale():
    f = Freshness(window=100)
    assert f.check(1, REAL) is None and f.check(2, REAL) is None
    assert f.check(2, REAL).startswith("stale")
    assert f.check(1, REAL).startswith("stale")
    assert f.check(90, REAL) is None  # a gap within the window: lost messages, still news
    assert f.last == 90


def test_one_forged_jump_is_held_and_the_real_publisher_carries_on():
    f = Freshness(window=100)
    for seq in range(1, 10):
        assert f.check(seq, REAL) is None
    assert "held" in f.check(2**62, FORGER)
    assert "held" in f.check(2**62, REAL)  # even with the real publisher's name
    for seq in range(10, 20):
        assert f.check(seq, REAL) is None, seq
    assert f.last == 19 and f.source == REAL


def test_a_restarted_publisher_is_believed_once_it_confirms():
    f = Freshness(window=100)
    for seq in range(1, 500):
        f.check(seq, REAL)
    restarted = "zid-new/3"
    assert "another publisher" in f.check(1, restarted)  # one message: not yet
    assert f.check(2, restarted) is None  # its second: a publisher that goes on
    assert f.source == restarted and f.last == 2
    assert f.check(500, REAL) is not None  # the old one no longer speaks for the key


def test_a_jump_by_the_same_publisher_is_believed_when_confirmed():
    f = Freshness(window=10)
    f.check(1, REAL)
    assert "held" in f.check(1000, REAL)  # e.g. back from a long partition
    assert f.check(1001, REAL) is None and f.last == 1001


def test_repeats_are_news_where_re_broadcasts_are():
    f = Freshness(window=10, repeats=True)
    assert f.check(5, REAL) is None and f.check(5, REAL) is None
    restarted = "zid-new/1"
    assert f.check(6, restarted) is not None
    assert f.check(6, restarted) is None  # the re-broadcast confirms it
    f.forget()
    assert f.check(0, FORGER) is None  # after the publisher left, the first one is believed


def _status(stamp: float, seq: int, phase: str = "transport") -> TaskStatus:
    return TaskStatus(seq=seq, stamp=stamp, phase=phase, robots_alive=4, modes={})


class _Sample:
    """What the status subscriber reads of a sample."""

    def __init__(self, payload: bytes) -> None:
        self.key_expr = "swarm/run/status"
        self.payload = self
        self._bytes = payload
        self.source_info = None

    def to_bytes(self) -> bytes:
        return self._bytes


def test_the_status_line_survives_garbage_and_ignores_replays_and_forged_jumps(caplog):
    board = StatusBoard()
    for payload in (b"", b"\xff\x00garbage", encode(_status(1.0, 1))[:-3]):
        board.on_sample(_Sample(payload))  # must not raise
    assert board.latest is None and sum(board.inbox.rejected.values()) == 3
    for k in range(1, 40):
        board.on_sample(_Sample(encode(_status(5.0 * k, k))))
    assert board.latest is not None and board.latest.stamp == pytest.approx(195.0)
    board.on_sample(_Sample(encode(_status(8.7, 2))))  # an old status replayed
    board.on_sample(_Sample(encode(_status(1e11, 10**9, "failure"))))  # a forged jump
    assert board.latest.stamp == pytest.approx(195.0) and board.latest.phase == "transport"
    board.on_sample(_Sample(encode(_status(200.0, 40, "success"))))
    assert board.latest.phase == "success"
    assert board.inbox.rejected["TaskStatus stale"] == 1  # the replay
    assert board.inbox.rejected["TaskStatus held"] == 1  # the jump


def test_anonymous_first_then_named_publishers_hold_the_key():
    """A task first read from a query reply (no source info), then broadcast by the supervisor's
    publisher: the broadcast is believed at once; anonymous messages after it are held."""
    f = Freshness(window=100, repeats=True)
    assert f.check(7, None) is None
    assert f.check(8, REAL) is None and f.source == REAL
    assert f.check(9, None) is not None
    assert f.check(9, REAL) is None


def test_anonymous_replays_never_confirm_one_another():
    """The fuzzer's replays of old real messages, sent without source info, one after another:
    none is believed while the real publisher, which names itself, holds the key."""
    f = Freshness(window=100)
    for seq in range(1, 50):
        assert f.check(seq, REAL) is None
    for old in range(10, 40):
        assert f.check(old, None) is not None, old
    assert f.check(50, REAL) is None and f.source == REAL
