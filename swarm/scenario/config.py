"""Scenarios: what a run puts on the floor and asks of the swarm, from a TOML file or the CLI.

Like an ARGoS experiment file: the object, the robots' start region, the trajectory, the clock and
the seed, plus optional overrides of controller parameters. An object may be one of
`swarm.scenario.shapes.NAMED` (`torus`, `L`, `box`, `tee`, `beam`, `crescent`, `rod`, `wedge`), or a
path to a TOML file with an `[object]` table: `vertices = [[x, y], ...]`, `mass`, `friction`.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Literal

import msgspec

from swarm.control.cage import Cage
from swarm.control.params import ControllerParams
from swarm.protocol.link import LinkConfig, parse_link
from swarm.protocol.messages import MOTOR_WATCHDOG_S, TrajectoryKind
from swarm.scenario.faults import Fault, parse_faults
from swarm.scenario.shapes import NAMED, ObjectShape, polygon

EXPECT_RADIUS = 3.5  # lockstep barrier: robots within this distance (m, truth) are waited for
# Neighbour cells are wider than the radius that must be heard by this much, more than a robot
# moves in one control period (0.3 m/s x dt <= 1 s), so the 3 x 3 cells around the cell a robot
# subscribed for last period still hold everyone it must hear this period (swarm/agent.py).
CELL_MARGIN = 0.5
# E1 starts: robots 2(r + l) + START_GAP m apart (axle to axle) in the start annulus.
START_GAP = 0.1
# Random sequential placement of discs jams near 55 % of the area; a start annulus asked to hold
# robots at more than this density is refused rather than left to fail after many draws.
START_DENSITY = 0.4
# The workspace disc R0 (eq 4), unless a scenario gives one: the start annulus plus a margin,
# and never less than the radius the paper's two objects were tuned with.
WORKSPACE_FLOOR = 5.0
WORKSPACE_MARGIN = 1.0


# The overhead closure's tests (swarm/supervisor/corrections.py, `overhead_closure`).
CLOSURE_RULES = ("gaps", "object")
# What the judge makes of an escape (swarm/supervisor/judge.py): the run's failure, as in the
# paper, or a count only (a diagnostic run that watches what follows it).
ESCAPE_VERDICTS = ("failure", "count")
# Which exits from the ring are escapes (swarm/supervisor/judge.py): "moved", the object outside
# the ring and more than eps from where it last was inside; "left", and that place still inside
# the ring (the object moved out of a ring that stands, not a ring that fell away from it).
ESCAPE_TESTS = ("moved", "left")


class Scenario(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True, dict=True):
    """One run: what it puts on the floor and asks of the swarm (every key of a scenario file).
    Checked whenever made (`__post_init__`); its shape, parameters and cage resolved once."""

    object: str = "torus"
    object_mass: float | None = None
    object_friction: float | None = None
    object_x: float = 0.0
    object_y: float = 0.0
    eps: float = 0.08
    robots: int = 4
    spawn_inner: float = 1.0  # start annulus, metres outside the cage (E1: 1-3 m)
    spawn_outer: float = 3.0
    seed: int = 1
    clock: Literal["realtime", "lockstep"] = "realtime"
    dt: float = 0.05
    duration: float = 600.0  # simulated seconds before the supervisor declares failure
    trajectory: TrajectoryKind = "waypoint"
    goal: tuple[float, float] | None = None  # default: 2 m from the object in a seeded direction
    speed: float = 0.05
    length: float = 3.0
    amplitude: float = 0.5
    wavelength: float = 3.0
    heading: float = 0.0
    points: list[tuple[float, float]] = msgspec.field(default_factory=list)
    tracker_sigma_xy: float = 0.025
    tracker_sigma_theta_deg: float = 5.0
    laser_beams: int = 61
    laser: bool = True  # off: no scans at all (the caging uses positions only; large teams)
    # The simulated motors' watchdog (s): they stop when no command has reached them for this
    # long. The SCARAB's is half a second; shorter stops a robot whose computer falls behind
    # (a busy machine, a late frame) before it drives on into a neighbour.
    motor_watchdog_s: float = MOTOR_WATCHDOG_S
    global_closure: bool = False
    # The overhead closure's test (swarm/supervisor/corrections.py): "gaps" (the robots' own
    # surface gaps, the default) or "object" (chords of the caging circle about the object,
    # which an object carried off the cage centre skews), and its hysteresis (m added to its
    # tolerances once closed; 0: none).
    global_closure_rule: str = "gaps"  # one of CLOSURE_RULES
    global_closure_hysteresis: float = 0.0
    # The supervisor's alternatives to the robots' own local_governor and endgame (off: the
    # robots pace and finish the transport themselves).
    reference_governor: bool = False  # hold c(t) while the tracked object lags (see supervisor)
    goal_correction: bool = False  # nudge c at the end until the tracked object is home
    # Neighbour discovery by spatial cells of this size (m): an agent hears only the states in
    # the cells around it, not all N. 0: everyone hears everyone (the default).
    state_cells: float = 0.0
    escape_verdict: str = "failure"  # one of ESCAPE_VERDICTS
    escape_test: str = "moved"  # one of ESCAPE_TESTS
    # Robots' agents killed or frozen during the run (swarm/scenario/faults.py).
    faults: tuple[Fault, ...] = ()
    # The link model (swarm/protocol/link.py): a preset's name ("off", "wifi-lab", "wifi-busy",
    # "wifi-bad") or a table with a `preset` and overrides (`state = {delay_ms = 50}`).
    link: str | dict[str, Any] = "off"
    controller: dict[str, Any] = msgspec.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.robots < 0:
            raise ValueError(f"scenario: robots must be >= 0, got {self.robots}")
        if self.clock not in ("realtime", "lockstep"):
            raise ValueError(f"scenario: clock must be realtime or lockstep, got {self.clock!r}")
        if self.trajectory not in ("waypoint", "linear", "sinusoidal", "polyline"):
            raise ValueError(f"scenario: unknown trajectory {self.trajectory!r}")
        if not 0 <= self.spawn_inner < self.spawn_outer:
            raise ValueError("scenario: need 0 <= spawn_inner < spawn_outer")
        for name in ("dt", "duration", "speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"scenario: {name} must be > 0, got {value}")
        if not (math.isfinite(self.motor_watchdog_s) and self.dt < self.motor_watchdog_s <= 10):
            raise ValueError(
                "scenario: motor_watchdog_s must be more than one control period (dt = "
                f"{self.dt} s) and at most 10 s, got {self.motor_watchdog_s}"
            )
        if self.global_closure_rule not in CLOSURE_RULES:
            raise ValueError(
                "scenario: global_closure_rule must be object or gaps, "
                f"got {self.global_closure_rule!r}"
            )
        if not (
            math.isfinite(self.global_closure_hysteresis) and self.global_closure_hysteresis >= 0
        ):
            raise ValueError(
                "scenario: global_closure_hysteresis must be >= 0 (m), "
                f"got {self.global_closure_hysteresis}"
            )
        msgspec.structs.force_setattr(self, "faults", parse_faults(self.faults, self.robots))
        parse_link(self.link)
        if self.escape_test not in ESCAPE_TESTS:
            raise ValueError(
                f"scenario: escape_test must be one of {', '.join(ESCAPE_TESTS)}, "
                f"got {self.escape_test!r}"
            )
        if self.escape_verdict not in ESCAPE_VERDICTS:
            raise ValueError(
                f"scenario: escape_verdict must be one of {', '.join(ESCAPE_VERDICTS)}, "
                f"got {self.escape_verdict!r}"
            )
        params = ControllerParams.from_dict(self.controller)  # unknown or bad names fail here
        least = max(params.sensing_radius, EXPECT_RADIUS) + CELL_MARGIN
        if self.state_cells and not self.state_cells >= least:
            raise ValueError(
                "scenario: state_cells must be 0 or at least the sensing radius and the "
                f"lockstep barrier's {EXPECT_RADIUS} m, plus {CELL_MARGIN} m "
                f"(>= {least:g}), got {self.state_cells}"
            )

    def _resolved(self, what: str, make: Callable[[], Any]) -> Any:
        """`make()` once per scenario: its shape, parameters and cage are resolved once (an
        object file read once), however many parts of a run ask for them."""
        cache = self.__dict__.setdefault("_resolved_parts", {})  # beside the frozen fields
        if what not in cache:
            cache[what] = make()
        return cache[what]

    def link_config(self) -> LinkConfig:
        """The link model this scenario asks for (`link`)."""
        return parse_link(self.link)

    def shape(self) -> ObjectShape:
        """The object (a named shape, or an object file read once)."""
        return self._resolved("shape", self._make_shape)

    def _make_shape(self) -> ObjectShape:
        make = NAMED.get(self.object)
        shape = make() if make is not None else load_object(Path(self.object))
        if self.object_mass is not None:
            shape = replace(shape, mass=self.object_mass)
        if self.object_friction is not None:
            shape = replace(shape, friction=self.object_friction)
        return shape

    def params(self) -> ControllerParams:
        """The controller's parameters: the scenario's overrides, and R0 from the scenario
        unless given (`workspace_radius`)."""
        return self._resolved("params", self._make_params)

    def _make_params(self) -> ControllerParams:
        params = ControllerParams.from_dict(self.controller)
        if "workspace_radius" in self.controller:
            return params
        reach = self._cage(params).radius + self.spawn_outer + WORKSPACE_MARGIN
        if params.beta0_rule == "origin":  # β0 about the world origin: add where c(t) goes
            reach += math.hypot(self.object_x, self.object_y) + self._path_reach()
        r0 = max(WORKSPACE_FLOOR, reach)
        return params if r0 == params.workspace_radius else params.replace(workspace_radius=r0)

    def cage(self) -> Cage:
        """The cage every robot computes from the task for these parameters (eqs 3, 15, 16)."""
        return self._resolved(
            "cage", lambda: self._cage(ControllerParams.from_dict(self.controller))
        )

    def _cage(self, params: ControllerParams) -> Cage:
        s = self.shape()
        return Cage.for_object(s.d_min, s.d_max, self.eps, params, s.enclosing_radius)

    def _path_reach(self) -> float:
        """How far the reference path can take c(t) from the object (m)."""
        if self.trajectory == "waypoint":
            goal = self.goal or (self.object_x + 2.0, self.object_y)
            return math.hypot(goal[0] - self.object_x, goal[1] - self.object_y)
        if self.trajectory == "polyline":
            return max((math.hypot(x, y) for x, y in self.points), default=0.0)
        return self.length + (self.amplitude if self.trajectory == "sinusoidal" else 0.0)

    def team_range(self) -> tuple[int, int]:
        """(fewest, most) robots this scenario can work with: the fewest that can close its cage
        (`Cage.n_close`), the most its start annulus holds at `START_DENSITY`."""
        cage = self.cage()
        params = self.params()
        inner, outer = cage.radius + self.spawn_inner, cage.radius + self.spawn_outer
        separation = 2 * (params.robot_radius + params.offset) + START_GAP
        area = math.pi * (outer * outer - inner * inner)
        return cage.n_close, math.floor(START_DENSITY * area / (math.pi * separation**2 / 4))

    def check_team(self) -> None:
        """Refuse, with the reason and the admissible range, a team that cannot work."""
        fewest, most = self.team_range()
        cage = self.cage()
        where = f"{self.robots} robots on {self.shape().name!r} (r_cage {cage.radius:.2f} m)"
        if fewest > most:
            raise ValueError(
                f"scenario: no team can work: closing the cage takes {fewest} robots but the "
                f"start annulus holds {most}; widen spawn_inner..spawn_outer"
            )
        if self.robots < fewest:
            raise ValueError(
                f"scenario: {where} cannot close the cage: evenly spaced on the circle they leave "
                f"gaps wider than D_min = {cage.d_min:.2f} m or beyond the sensing radius; "
                f"admissible: {fewest} to {most} robots"
            )
        if self.robots > most:
            raise ValueError(
                f"scenario: {where} do not fit the start annulus "
                f"{self.spawn_inner:g}-{self.spawn_outer:g} m outside the cage; "
                f"admissible: {fewest} to {most} robots (or widen the annulus)"
            )

    def as_dict(self) -> dict[str, Any]:
        """Every key, nested values as plain data (a run report's `scenario`)."""
        data = msgspec.structs.asdict(self)
        data["faults"] = tuple(asdict(f) for f in self.faults)
        return data

    def replace(self, **changes: Any) -> Scenario:
        """A copy with `changes` (checked as any new scenario is)."""
        return msgspec.structs.replace(self, **changes)


def load_object(path: Path) -> ObjectShape:
    """An object from a TOML file's `[object]` table."""
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"object file {path}: {exc}") from exc
    table = data.get("object")
    if not isinstance(table, dict) or "vertices" not in table:
        raise ValueError(f"object file {path}: needs an [object] table with vertices")
    values = {}
    for key, default in (("mass", 2.0), ("friction", 0.5)):
        raw = table.get(key, default)
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ValueError(f"object file {path}: [object] {key} must be a number, got {raw!r}")
        values[key] = float(raw)
    try:
        return polygon(table["vertices"], name=path.stem, **values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"object file {path}: [object] {exc}") from exc


def load_scenario(path: Path, **overrides: Any) -> Scenario:
    """A scenario from a TOML (or JSON) file with `Scenario`'s keys, then CLI overrides.

    Args:
        path: the file; a relative object file in it is taken from the file's folder.
        **overrides: keys that replace the file's (None: keep the file's).

    Raises:
        ValueError: naming the file and the key, for an unknown key, a wrong type or a value
            out of range.
    """
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"scenario file {path}: {exc}") from exc
    known = set(Scenario.__struct_fields__)
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"scenario file {path}: unknown keys {sorted(unknown)}")
    if "object" in data and data["object"] not in NAMED:
        data["object"] = str((path.parent / data["object"]).resolve())
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        sc = msgspec.convert(data, Scenario)  # each key's type, then Scenario's own checks
        sc.params()
    except (msgspec.ValidationError, ValueError) as exc:
        raise ValueError(f"scenario file {path}: {exc}") from exc
    return sc
