"""Scenarios: what a run puts on the floor and asks of the swarm, from a TOML file or the CLI.

Like an ARGoS experiment file: the object, the robots' start region, the trajectory, the clock and
the seed, plus optional overrides of controller parameters. An object may be `torus`, `L`, or a
path to a TOML file with an `[object]` table: `vertices = [[x, y], ...]`, `mass`, `friction`.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from swarm.behaviors import Cage, ControllerParams
from swarm.shapes import ObjectShape, l_shape, polygon, torus

EXPECT_RADIUS = 3.5  # lockstep barrier: robots within this distance (m, truth) are waited for
# Neighbour cells are wider than the radius that must be heard by this much, more than a robot
# moves in one control period (0.3 m/s x dt <= 1 s), so the 3 x 3 cells around the cell a robot
# subscribed for last period still hold everyone it must hear this period (agent.py).
CELL_MARGIN = 0.5


@dataclass(frozen=True)
class Scenario:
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
    clock: str = "realtime"
    dt: float = 0.05
    duration: float = 600.0  # simulated seconds before the supervisor declares failure
    trajectory: str = "waypoint"
    goal: tuple[float, float] | None = None  # default: 2 m from the object in a seeded direction
    speed: float = 0.05
    length: float = 3.0
    amplitude: float = 0.5
    wavelength: float = 3.0
    heading: float = 0.0
    points: list[tuple[float, float]] = field(default_factory=list)
    tracker_sigma_xy: float = 0.025
    tracker_sigma_theta_deg: float = 5.0
    laser_beams: int = 61
    laser: bool = True  # off: no scans at all (the caging uses positions only; large teams)
    global_closure: bool = False
    reference_governor: bool = True  # supervisor holds c(t) while the object lags (see supervisor)
    goal_correction: bool = True  # supervisor nudges c at the end until the object is home
    # Neighbour discovery by spatial cells of this size (m): an agent hears only the states in
    # the cells around it, not all N. 0: everyone hears everyone (the default).
    state_cells: float = 0.0
    controller: dict[str, Any] = field(default_factory=dict)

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
        params = ControllerParams.from_dict(self.controller)  # unknown or bad names fail here
        least = max(params.sensing_radius, EXPECT_RADIUS) + CELL_MARGIN
        if self.state_cells and not self.state_cells >= least:
            raise ValueError(
                "scenario: state_cells must be 0 or at least the sensing radius and the "
                f"lockstep barrier's {EXPECT_RADIUS} m, plus {CELL_MARGIN} m "
                f"(>= {least:g}), got {self.state_cells}"
            )

    def shape(self) -> ObjectShape:
        if self.object == "torus":
            shape = torus()
        elif self.object == "L":
            shape = l_shape()
        else:
            shape = load_object(Path(self.object))
        overrides = {}
        if self.object_mass is not None:
            overrides["mass"] = self.object_mass
        if self.object_friction is not None:
            overrides["friction"] = self.object_friction
        return replace(shape, **overrides) if overrides else shape

    def params(self) -> ControllerParams:
        return ControllerParams.from_dict(self.controller)

    def cage(self) -> Cage:
        s = self.shape()
        return Cage.for_object(s.d_min, s.d_max, self.eps, self.params(), s.enclosing_radius)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def load_object(path: Path) -> ObjectShape:
    """An object from a TOML file's `[object]` table."""
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"object file {path}: {exc}") from exc
    table = data.get("object")
    if not isinstance(table, dict) or "vertices" not in table:
        raise ValueError(f"object file {path}: needs an [object] table with vertices")
    return polygon(
        table["vertices"],
        mass=float(table.get("mass", 2.0)),
        friction=float(table.get("friction", 0.5)),
        name=path.stem,
    )


def load_scenario(path: Path, **overrides: Any) -> Scenario:
    """A scenario from a TOML (or JSON) file with `Scenario`'s keys, then CLI overrides."""
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"scenario file {path}: {exc}") from exc
    known = {f.name for f in fields(Scenario)}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"scenario file {path}: unknown keys {sorted(unknown)}")
    if "object" in data and data["object"] not in ("torus", "L"):
        data["object"] = str((path.parent / data["object"]).resolve())
    if data.get("goal") is not None:
        data["goal"] = tuple(data["goal"])
    data.update({k: v for k, v in overrides.items() if v is not None})
    return Scenario(**data)
