"""The operator's alerts, from what the supervisor hears (the robots' states and the tracker's
view, never the truth): battery low, a robot silent (and back) or gone, a cage regressed, the
tracker lost (and back), a robot's link bad by the link model's counts. Pure: fed once a tick
with the run time; the bus node publishes the latest in its status and logs each once."""

from __future__ import annotations

import collections

from swarm.protocol.messages import Alert, AlertKind, RobotState

BATTERY_LOW = 0.2  # of a full charge; cleared above BATTERY_OK
BATTERY_OK = 0.25
SILENT_S = 1.0  # no state this long (run time) while the robot is on the bus
TRACKER_LOST_S = 1.0
LINK_WINDOW_S = 5.0  # the link's counts are judged over windows this long
LINK_BAD = 0.2  # of a window's messages to a robot lost or late
KEPT = 20  # alerts a status carries


class AlertBook:
    """The alerts raised so far (the latest `KEPT`) and those not yet taken by `take_new`."""

    def __init__(self) -> None:
        self.recent: collections.deque[Alert] = collections.deque(maxlen=KEPT)
        self.latest: tuple[Alert, ...] = ()
        self._new: list[Alert] = []
        self.counts: collections.Counter[str] = collections.Counter()
        self._low: set[str] = set()
        self._silent: set[str] = set()
        self._seen: set[str] = set()
        self._gone: set[str] = set()
        self._regressions: dict[str, int] = {}
        self._no_view_since: float | None = None
        self._lost = False
        self._link: dict[str, tuple[float, int, int]] = {}  # robot: window start, sent, bad
        self._link_bad: set[str] = set()

    def _raise(self, now: float, kind: AlertKind, robot: str | None, text: str) -> None:
        alert = Alert(stamp=now, kind=kind, robot=robot, text=text[:200])
        self.recent.append(alert)
        self.latest = tuple(self.recent)  # one assignment: another thread may be reading it
        self._new.append(alert)
        self.counts[kind] += 1

    def take_new(self) -> list[Alert]:
        """The alerts raised since the last call (for the log)."""
        new, self._new = self._new, []
        return new

    def observe(self, now: float, states: dict[str, RobotState], tracker_view: bool) -> None:
        """One tick: `states`, the latest state of each robot on the bus; whether the truth
        carried the tracker's view."""
        for robot in sorted(self._seen - set(states)):
            self._raise(now, "robot_gone", robot, f"{robot} left the bus")
            self._seen.discard(robot)
            self._silent.discard(robot)
            self._gone.add(robot)
        for robot, s in sorted(states.items()):
            if robot in self._gone and now - s.stamp < SILENT_S:
                self._gone.discard(robot)
                self._raise(now, "robot_back", robot, f"{robot} is back on the bus")
            self._seen.add(robot)
            self._robot(now, robot, s)
        if tracker_view:
            if self._lost:
                self._raise(now, "tracker_back", None, "the tracker's view is back")
            self._no_view_since, self._lost = None, False
        else:
            since = self._no_view_since = (
                now if self._no_view_since is None else self._no_view_since
            )
            if not self._lost and now - since >= TRACKER_LOST_S:
                self._lost = True
                self._raise(now, "tracker_lost", None, f"no tracker view for {now - since:.1f} s")

    def _robot(self, now: float, robot: str, s: RobotState) -> None:
        if s.battery < BATTERY_LOW and robot not in self._low:
            self._low.add(robot)
            self._raise(now, "battery_low", robot, f"{robot} battery at {s.battery:.0%}")
        elif s.battery > BATTERY_OK:
            self._low.discard(robot)
        age = now - s.stamp
        if age >= SILENT_S and robot not in self._silent:
            self._silent.add(robot)
            self._raise(now, "robot_silent", robot, f"{robot} silent for {age:.1f} s")
        elif age < SILENT_S and robot in self._silent:
            self._silent.discard(robot)
            self._raise(now, "robot_back", robot, f"{robot} heard again")
        total = sum(s.regressions.values())
        before = self._regressions.get(robot, total)
        if total > before:
            causes = ", ".join(f"{k} {v}" for k, v in sorted(s.regressions.items()) if v)
            self._raise(now, "regressed", robot, f"{robot} left TRANSPORT ({causes})")
        self._regressions[robot] = total
        if s.link:
            self._link_window(now, robot, s.link)

    def _link_window(self, now: float, robot: str, link: dict[str, int]) -> None:
        """Over each window, the share of the messages to this robot that were lost or late."""
        sent = sum(v for k, v in link.items() if k.endswith(" sent"))
        bad = sum(v for k, v in link.items() if k.endswith((" lost", " outage", " late")))
        start, sent0, bad0 = self._link.setdefault(robot, (now, sent, bad))
        if now - start < LINK_WINDOW_S:
            return
        self._link[robot] = (now, sent, bad)
        share = (bad - bad0) / (sent - sent0) if sent > sent0 else 0.0
        if share >= LINK_BAD and robot not in self._link_bad:
            self._link_bad.add(robot)
            self._raise(
                now, "link_bad", robot, f"{robot}: {share:.0%} of its messages lost or late"
            )
        elif share < LINK_BAD:
            self._link_bad.discard(robot)
