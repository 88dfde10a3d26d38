"""The experiments (docs/EXPERIMENTS.md E1–E3, E5) as lists of trials: Table II, Table III, the
ablation of every deviation, the parameter sweeps and the faults study, each on a named block of
seeds (`swarm/experiment/ledger.py`).

A `Trial` is a full `Scenario` with labels; swarm/experiment/batch.py runs a list of them, and
tables and figures are made from what it leaves (`swarm/experiment/results.py`, `tables.py`,
`figures.py`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

from swarm.control.params import ControllerParams
from swarm.experiment.ledger import DEFAULT_BLOCK, seed_base
from swarm.protocol.link import LinkSpec, parse_link
from swarm.scenario.config import Scenario
from swarm.scenario.faults import Fault
from swarm.scenario.shapes import PAPER_OBJECTS
from swarm.scenario.streams import Streams

N_TOP = 20  # the paper's largest team
N_CAP = 100  # the largest team of the other objects

# Table II's bands and the paper's trial counts per band (docs/EXPERIMENTS.md, E1).
PAPER_TRIALS = {
    ("torus", "small"): 63,
    ("torus", "large"): 40,
    ("L", "small"): 70,
    ("L", "large"): 80,
}


@dataclass(frozen=True)
class Trial:
    """One run of a batch: a scenario plus the labels it is tabulated by."""

    experiment: str
    scenario: dict[str, Any]
    labels: dict[str, Any] = field(default_factory=dict)
    trace: bool = False  # keep the per-tick trace (for figures)

    @property
    def id(self) -> str:
        """Stable over re-runs of the same batch, different for any change of the scenario."""
        digest = hashlib.sha1(json.dumps(self.scenario, sort_keys=True).encode()).hexdigest()[:8]
        tag = "-".join(f"{k}{v}" for k, v in self.labels.items() if k != "band")
        return f"{self.experiment}-{tag}-s{self.scenario['seed']}-{digest}"


def team_sizes(obj: str, controller: dict[str, Any] | None = None) -> tuple[int, int]:
    """(n_min, n_max) of an object's cage (eqs 15–16 with the configured rules)."""
    cage = Scenario(object=obj, controller=dict(controller or {})).cage()
    return cage.n_min, cage.n_max


def team_top(obj: str, controller: dict[str, Any] | None = None) -> int:
    """Table II's largest team: the paper's 20 for its objects, n_max + 4 (at most 100) for
    others."""
    if obj in PAPER_OBJECTS:
        return N_TOP
    return min(team_sizes(obj, controller)[1] + 4, N_CAP)


def _scenario(extra: dict[str, Any] | None, **fields: Any) -> Scenario:
    """A trial's scenario: the experiment's fields, then the batch's overrides."""
    return Scenario(**{**fields, **(extra or {})})


def e1_scenario(
    obj: str,
    n: int,
    seed: int,
    duration: float,
    controller: dict[str, Any] | None = None,
    scenario: dict[str, Any] | None = None,
) -> Scenario:
    """One E1 trial: n robots, E1 starts, a 2 m waypoint in a seeded direction, lockstep."""
    return _scenario(
        scenario,
        object=obj,
        robots=n,
        seed=seed,
        clock="lockstep",
        trajectory="waypoint",
        duration=duration,
        controller=dict(controller or {}),
    )


# What the supervisor adds to the decentralized method, as the tables' rows (scenario keys).
SUPERVISOR_ROWS: dict[str, dict[str, bool]] = {
    "alone": {"reference_governor": False, "goal_correction": False},
    "governor": {"reference_governor": True, "goal_correction": False},
    "both": {"reference_governor": True, "goal_correction": True},
    "paper": {"reference_governor": False, "goal_correction": False},
}
# The paper's literal controller: every deviation of the robots' own switched off (eq 14 with
# K_T = 0.05 in TRANSPORT, no end-game, no recapture, no ċ; docs/CONTROLLER.md). The `paper` row
# runs it with the method alone's supervisor.
PAPER_ROBOTS: dict[str, Any] = {
    "endgame": "off",
    "local_governor": False,
    "spacing_gain": 0.0,
    "gain_orbit_hold": None,
    "gain_orbit_transport": 0.05,
    "endgame_recapture": None,
    "transport_recapture": None,
    "feedforward": False,
}
ROW_CONTROLLER: dict[str, dict[str, Any]] = {"paper": PAPER_ROBOTS}


def row_controller(row: str, controller: dict[str, Any] | None) -> dict[str, Any]:
    """A row's controller overrides, then the batch's."""
    return {**ROW_CONTROLLER.get(row, {}), **(controller or {})}


# Every deviation from the paper, ablated one at a time against the defaults: (controller
# overrides, scenario overrides).
DEVIATIONS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "defaults": ({}, {}),
    "gain_orbit=1": ({"gain_orbit": 1.0}, {}),  # the paper's K_T outside TRANSPORT
    "gain_orbit_transport=0.35": ({"gain_orbit_transport": 0.35}, {}),  # = gain_orbit
    "debounce_regress_ticks=3": ({"debounce_regress_ticks": 3}, {}),  # = debounce_ticks
    "contact_guard=off": ({"contact_guard": False}, {}),
    "reference_governor=off": ({}, {"reference_governor": False}),
    "goal_correction=off": ({}, {"goal_correction": False}),
    "gain_orbit_transport=0.05": ({"gain_orbit_transport": 0.05}, {}),
    "endgame=off": ({"endgame": "off"}, {}),  # the paper's robots stop where the path ends
    "local_governor=off": ({"local_governor": False}, {}),  # c(t) as broadcast
    "spacing_gain=0": ({"spacing_gain": 0.0}, {}),  # eqs 12-13 alone space the ring
    "gain_orbit_hold=off": ({"gain_orbit_hold": None}, {}),  # K_T of TRANSPORT at the goal too
    # Recapture, after the path and under way (the paper's robots never look again).
    "recapture=off": ({"endgame_recapture": None, "transport_recapture": None}, {}),
    "endgame_recapture=off": ({"endgame_recapture": None}, {}),
    "transport_recapture=off": ({"transport_recapture": None}, {}),
    "governor_hold_orbit=on": ({"governor_hold_orbit": True}, {}),  # a switch beside them
    "feedforward=off": ({"feedforward": False}, {}),  # the paper's robots add no ċ
    "quorum_gap_rule=widest": ({"quorum_gap_rule": "widest"}, {}),  # a switch beside them
    "spacing_neighbours=ring": ({"spacing_neighbours": "ring"}, {}),  # a switch beside them
    "spacing_neighbours=ends": ({"spacing_neighbours": "ends"}, {}),  # a switch beside them
    # For late information (a slow, lossy link): switches beside them.
    "neighbour_extrapolate=on": ({"neighbour_extrapolate": True}, {}),
    "neighbour_max_age=0.5": ({"neighbour_max_age": 0.5}, {}),
    "departed_obstacle_s=30": ({"departed_obstacle_s": 30.0}, {}),  # a switch beside them
    # The end-game's bound on the centre's distance from the object, not on the offset.
    "endgame_cap=object": ({"endgame_cap": "object", "endgame_limit": 0.9}, {}),
    "ring+endgame_cap=object": (
        {"spacing_neighbours": "ring", "endgame_cap": "object", "endgame_limit": 0.9},
        {},
    ),
    # The supervisor's measures, off by default since the robots pace and finish the transport
    # themselves: each switched on alone (on the paper's robots' defaults they were switched off).
    "reference_governor=on": ({}, {"reference_governor": True}),
    "goal_correction=on": ({}, {"goal_correction": True}),
}


def _rows(rows: Iterable[str]) -> list[str]:
    rows = list(rows)
    unknown = [r for r in rows if r not in SUPERVISOR_ROWS]
    if unknown:
        raise ValueError(f"unknown supervisor rows {unknown}; known: {', '.join(SUPERVISOR_ROWS)}")
    return rows


def table2_trials(
    objects: Iterable[str] = ("torus", "L"),
    sizes: Iterable[int] | None = None,
    per_band: dict[tuple[str, str], int] | None = None,
    seed: int = seed_base(DEFAULT_BLOCK["table2"]),
    duration: float = 600.0,
    controller: dict[str, Any] | None = None,
    scenario: dict[str, Any] | None = None,
    rows: Iterable[str] = tuple(SUPERVISOR_ROWS),
    experiment: str = "table2",
) -> list[Trial]:
    """E1: n from n_min to 20 (other objects: `team_top`), equal trials per n within a band, at
    least the paper's count per band (other objects: `per_band`, or 1); starts, a 2 m waypoint
    and a 600 s timeout as in docs/EXPERIMENTS.md. Each supervisor row runs the same seeds, so
    the rows differ by the supervisor alone."""
    per_band = per_band or PAPER_TRIALS
    trials = []
    for row in _rows(rows):
        extra = {**SUPERVISOR_ROWS[row], **(scenario or {})}
        robots = row_controller(row, controller)
        for obj in objects:
            n_min, n_max = team_sizes(obj, robots)
            ns = sorted(sizes) if sizes is not None else list(range(n_min, team_top(obj) + 1))
            for band in ("small", "large"):
                band_ns = [n for n in ns if (n <= n_max) == (band == "small")]
                if not band_ns:
                    continue
                per_n = math.ceil(per_band.get((obj, band), 1) / len(band_ns))
                for n in band_ns:
                    for i in range(per_n):
                        sc = e1_scenario(obj, n, seed + 1000 * n + i, duration, robots, extra)
                        labels = {"supervisor": row, "object": obj, "n": n, "band": band}
                        trials.append(Trial(experiment, sc.as_dict(), labels))
    return trials


def ablation_trials(
    objects: Iterable[str] = ("torus", "L"),
    per_band: int = 36,
    seed: int = seed_base("tuning"),
    duration: float = 600.0,
    deviations: Iterable[str] = tuple(DEVIATIONS),
    row: str = "both",
) -> list[Trial]:
    """Every deviation from the paper alone against the defaults, in Table II's setup with the
    supervisor `row`: each deviation runs the same seeds, `per_band` trials in each band of each
    object."""
    trials = []
    for name in deviations:
        if name not in DEVIATIONS:
            raise ValueError(f"unknown deviation {name!r}; known: {', '.join(DEVIATIONS)}")
        controller, scenario = DEVIATIONS[name]
        for t in table2_trials(
            objects,
            per_band={(o, b): per_band for o in objects for b in ("small", "large")},
            seed=seed,
            duration=duration,
            controller=controller,
            scenario=scenario,
            rows=(row,),
            experiment="ablation",
        ):
            labels = {"deviation": name, **{k: v for k, v in t.labels.items() if k != "supervisor"}}
            trials.append(Trial("ablation", t.scenario, labels))
    return trials


def table3_trials(
    trials: int = 10,
    seed: int = seed_base(DEFAULT_BLOCK["table3"]),
    feedforward: Iterable[bool] | None = None,
    duration: float = 400.0,
    controller: dict[str, Any] | None = None,
    scenario: dict[str, Any] | None = None,
    rows: Iterable[str] = ("alone", "both"),
    closures: Iterable[str] = ("global", "local"),
) -> list[Trial]:
    """E2: four robots carry the torus along a 3 m line and a 3 m sinusoid at 0.05 m/s, with
    closure decided overhead (the paper's hardware runs: `global`) or by the robots (`local`);
    the first trial of each kind keeps its trace for Figs. 11 and 12. `feedforward`: the values
    of the ċ switch to run (default: the controller's, after `controller`'s overrides)."""
    out = []
    for row in _rows(rows):
        robots = row_controller(row, controller)
        ffs = feedforward
        if ffs is None:
            ffs = (bool(robots.get("feedforward", ControllerParams().feedforward)),)
        for closure in closures:
            if closure not in ("global", "local"):
                raise ValueError(f"closure is global or local, got {closure!r}")
            for ff in ffs:
                for kind in ("linear", "sinusoidal"):
                    for i in range(trials):
                        sc = _scenario(
                            {
                                **SUPERVISOR_ROWS[row],
                                "global_closure": closure == "global",
                                **(scenario or {}),
                            },
                            object="torus",
                            robots=4,
                            seed=seed + i,
                            clock="lockstep",
                            trajectory=kind,
                            speed=0.05,
                            length=3.0,
                            amplitude=0.5,
                            wavelength=3.0,
                            duration=duration,
                            controller={**robots, "feedforward": ff},
                        )
                        labels = {
                            "supervisor": row,
                            "closure": closure,
                            "trajectory": kind,
                            "feedforward": ff,
                        }
                        out.append(Trial("table3", sc.as_dict(), labels, trace=i == 0))
    return out


def sweep_trials(
    parameter: str,
    values: Iterable[Any],
    objects: Iterable[str] = ("torus", "L"),
    sizes: Iterable[str | int] = ("n_min", "n_max", N_TOP),
    trials: int = 5,
    seed: int = seed_base("tuning"),
    duration: float = 600.0,
    controller: dict[str, Any] | None = None,
    scenario: dict[str, Any] | None = None,
) -> list[Trial]:
    """E3: Table II's setup at a few team sizes for each value of one controller parameter, or
    of one scenario key (E4: `link`, the link model's presets): a grid of one axis."""
    return grid_trials(
        {parameter: list(values)}, objects, sizes, trials, seed, duration, controller, scenario
    )


def grid_trials(
    axes: dict[str, list[Any]],
    objects: Iterable[str] = ("torus", "L"),
    sizes: Iterable[str | int] = ("n_min", "n_max", N_TOP),
    trials: int = 5,
    seed: int = seed_base("tuning"),
    duration: float = 600.0,
    controller: dict[str, Any] | None = None,
    scenario: dict[str, Any] | None = None,
) -> list[Trial]:
    """Table II's setup at a few team sizes for every combination of the axes' values (their
    Cartesian product, in the axes' order): each axis a controller parameter, a scenario key,
    or a path into a scenario table (`set_axis`). The experiment is `sweep-A+B+...`."""
    if not axes or any(not values for values in axes.values()):
        raise ValueError(f"a grid needs at least one axis, each with values, got {axes}")
    experiment = "sweep-" + "+".join(axes)
    out = []
    for combination in itertools.product(*axes.values()):
        params, extra = {**(controller or {})}, {**(scenario or {})}
        for axis, value in zip(axes, combination, strict=True):
            set_axis(axis, value, params, extra)
        for obj in objects:
            n_min, n_max = team_sizes(obj, params)
            named = {"n_min": n_min, "n_max": n_max}
            ns = sorted({named[s] if isinstance(s, str) else int(s) for s in sizes})
            for n in ns:
                for i in range(trials):
                    sc = e1_scenario(obj, n, seed + 1000 * n + i, duration, params, extra)
                    labels = {**dict(zip(axes, combination, strict=True)), "object": obj, "n": n}
                    out.append(Trial(experiment, sc.as_dict(), labels))
    return out


# The link model's fields that `link.FIELD` sets on every kind a robot's Wi-Fi carries.
_WIRELESS = ("state", "sensors", "task")


def set_axis(axis: str, value: Any, controller: dict[str, Any], scenario: dict[str, Any]) -> None:
    """Set one grid axis: a scenario key (`link`), a controller parameter (`gain_orbit`), or a
    path into a scenario table: `link.state.delay_ms`, `link.outage_s`, and `link.delay_ms`
    for that field of every wireless kind (state, sensors, task)."""
    keys = set(Scenario.__struct_fields__) - {"controller"}
    head, _, rest = axis.partition(".")
    if not rest:
        (scenario if axis in keys else controller)[axis] = value
        return
    if head != "link":
        raise ValueError(f"grid axis {axis!r}: only the link table takes a path (link.FIELD)")
    table = scenario.get("link", "off")
    table = {"preset": table} if isinstance(table, str) else {**table}
    parts = rest.split(".")
    if len(parts) == 1 and parts[0] in LinkSpec.__struct_fields__:
        for kind in _WIRELESS:
            table[kind] = {**table.get(kind, {}), parts[0]: value}
    elif len(parts) == 1:
        table[parts[0]] = value
    elif len(parts) == 2:
        table[parts[0]] = {**table.get(parts[0], {}), parts[1]: value}
    else:
        raise ValueError(f"grid axis {axis!r}: link.FIELD or link.KIND.FIELD")
    parse_link(table, f"grid axis {axis}")  # a bad field or value fails here, named
    scenario["link"] = table


# The ways a fault study fails a robot (kind, body), drawn uniformly per failed robot.
FAULT_WAYS: tuple[tuple[str, str], ...] = (
    ("kill", "removed"),
    ("kill", "stays"),
    ("freeze", "stays"),
)


def fault_draw(seed: int, n: int, k: int, after: float = 1.0) -> list[dict[str, Any]]:
    """k of n robots failed `after` seconds into TRANSPORT: which, and how (`FAULT_WAYS`), from
    the seed's `fault_choice` stream."""
    rng = Streams(seed).rng("fault_choice", n, k)
    robots = sorted(int(i) for i in rng.choice(n, size=k, replace=False))
    ways = rng.integers(len(FAULT_WAYS), size=k)
    return [
        asdict(Fault(kind, robot, after, "transport", body))
        for robot, (kind, body) in zip(robots, (FAULT_WAYS[int(w)] for w in ways), strict=True)
    ]


def faults_trials(
    objects: Iterable[str] = ("torus", "L"),
    extra: Iterable[int] = (1, 2, 3),
    trials: int = 10,
    seed: int = seed_base("tuning"),
    duration: float = 600.0,
    deviations: Iterable[str] = ("defaults",),
    controller: dict[str, Any] | None = None,
    scenario: dict[str, Any] | None = None,
) -> list[Trial]:
    """E5: Table II's setup (method alone) with n = n_min + `extra` robots, k = 1 … n − n_min of
    them failed a second into TRANSPORT (`fault_draw`), `trials` seeds per (n, k); each deviation
    in `deviations` runs the same seeds and faults."""
    out = []
    for name in deviations:
        if name not in DEVIATIONS:
            raise ValueError(f"unknown deviation {name!r}; known: {', '.join(DEVIATIONS)}")
        dev_controller, dev_scenario = DEVIATIONS[name]
        robots = {**dev_controller, **(controller or {})}
        for obj in objects:
            n_min, _ = team_sizes(obj, robots)
            for n in (n_min + e for e in sorted(set(extra))):
                for k in range(1, n - n_min + 1):
                    for i in range(trials):
                        s = seed + 1000 * n + 100 * k + i
                        extra_keys = {
                            **SUPERVISOR_ROWS["alone"],
                            **dev_scenario,
                            **(scenario or {}),
                            "faults": fault_draw(s, n, k),
                        }
                        sc = e1_scenario(obj, n, s, duration, robots, extra_keys)
                        labels = {"deviation": name, "object": obj, "n": n, "k": k}
                        out.append(Trial("faults", sc.as_dict(), labels))
    return out
