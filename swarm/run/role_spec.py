"""The contract between `swarm up` and the processes it starts: one typed spec per process.

The launcher writes each process's `RoleSpec` once, as JSON in the run's folder, and starts it
as `swarm <role> --spec FILE`; the role reads it back typed, the scenario among it. A person who
runs one role alone types the same options as flags instead (`swarm world --robots 6 ...`): the
flags' destinations are the fields' names here, so `from_flags` needs no list of its own.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Annotated, Literal, TypeVar, cast

import msgspec
from msgspec import Meta

from swarm.protocol import zenoh_config
from swarm.scenario.config import Scenario

HalKind = Literal["simulated", "scarab"]  # what drives a robot: the world server or a SCARAB


class OptionsBase(
    msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True, tag_field="role"
):
    """One role's own options (a tagged union on `role`)."""


class RouterOptions(OptionsBase, frozen=True, tag="router"):
    listen: list[str] = []  # this host's endpoints (default: the loopback one)
    peer: list[str] = []  # other hosts' routers to connect to
    config: str | None = None  # a Zenoh router config file (json5) to start from


class WorldOptions(OptionsBase, frozen=True, tag="world"):
    arena: float | None = None  # side of a walled square arena (m)
    lockstep_timeout: float = 5.0  # a robot silent this long (s) is dropped from the barrier
    supervised: bool = False  # lockstep: also wait for the supervisor's ack each tick
    ros2: Annotated[
        str | None, Meta(description="the world's ROS 2 face: its config (TOML; '': defaults)")
    ] = None
    no_truth: bool = False  # with ros2: no ground truth (a tracker makes it)
    departed: Literal["remove", "keep"] | None = None  # a departed robot's body
    latency_report: str | None = None  # at exit, control latency and delivery (JSON) here
    latency_min_robots: int = 0  # count latencies only with at least this many robots


class TrackerOptions(OptionsBase, frozen=True, tag="tracker"):
    ros2: Annotated[str | None, Meta(description="ROS 2 config (TOML): layout and topics")] = None
    rate: Annotated[float, Meta(description="truth messages per second")] = 20.0
    smoothing: Annotated[
        float,
        Meta(description="the object's position averaged over this many seconds (noisy trackers)"),
    ] = 0.0


# The options below carry their flags' help (`swarm.cli.options.option_flags` makes the flags of
# the role's own command and of `swarm up` from them).


class AgentOptions(OptionsBase, frozen=True, tag="agent"):
    key: Annotated[str | None, Meta(description="bus key (default: a random one)")] = None
    hal: Annotated[HalKind, Meta(description="what drives the robot (scarab: ROS 2)")] = "simulated"
    hal_config: Annotated[
        str | None,
        Meta(description="scarab: the robot's ROS 2 config (TOML: [ros2], [topics], [limits])"),
    ] = None


class SupervisorOptions(OptionsBase, frozen=True, tag="supervisor"):
    report: Annotated[str | None, Meta(description="write the run report (JSON) here")] = None
    trace: Annotated[str | None, Meta(description="write the per-tick trace (JSON) here")] = None
    wait_start: Annotated[bool, Meta(description="start idle; wait for a start flag")] = False
    exit_when_done: Annotated[
        bool, Meta(description="stop when the task ends (with a dashboard too)")
    ] = False


class DashboardOptions(OptionsBase, frozen=True, tag="dashboard"):
    host: Annotated[str, Meta(description="the address the page is served on")] = "127.0.0.1"
    port: Annotated[int, Meta(description="the page's port")] = 8080


class RecordOptions(OptionsBase, frozen=True, tag="record"):
    out: Annotated[str, Meta(description="the bag's folder (must not exist)")]
    # Control comes first: a recorder behind only grows its queue, drained when the run stops.
    nice: Annotated[int, Meta(ge=0, le=19, description="niceness 0-19 (control comes first)")] = 10


RoleOptions = (
    RouterOptions
    | WorldOptions
    | TrackerOptions
    | AgentOptions
    | SupervisorOptions
    | DashboardOptions
    | RecordOptions
)
Opts = TypeVar("Opts", bound=OptionsBase)


class RoleSpec(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """Everything one role process starts from: where it connects, which run, the scenario
    (None for the roles that need none), and the role's own options."""

    options: RoleOptions
    connect: str = zenoh_config.DEFAULT_ENDPOINT
    run: str = "demo"
    log_level: str = "INFO"
    scenario: Scenario | None = None

    @property
    def role(self) -> str:
        return type(self.options).__struct_config__.tag  # type: ignore[return-value]


def write_spec(path: Path, spec: RoleSpec) -> Path:
    """The spec as JSON at `path` (its folder made); returns `path`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(msgspec.json.format(msgspec.json.encode(spec), indent=2))
    return path


def load_spec(path: Path, kind: type[Opts]) -> tuple[RoleSpec, Opts]:
    """A spec file for a role of options `kind`; an error names the file and what is wrong."""
    try:
        spec = msgspec.json.decode(path.read_bytes(), type=RoleSpec)
    except (OSError, msgspec.DecodeError, ValueError) as exc:
        raise ValueError(f"role spec {path}: {exc}") from exc
    if not isinstance(spec.options, kind):
        wanted = kind.__struct_config__.tag
        raise ValueError(f"role spec {path}: it is the {spec.role}'s, not the {wanted}'s")
    if spec.scenario is not None:
        try:
            spec.scenario.params()  # its controller overrides, checked as a file's are
        except ValueError as exc:
            raise ValueError(f"role spec {path}: scenario: {exc}") from exc
    return spec, spec.options


def from_flags(
    args: argparse.Namespace, kind: type[Opts], scenario: Scenario | None
) -> tuple[RoleSpec, Opts]:
    """A spec from a role's own flags (a person running it alone): each of `kind`'s fields
    from the flag of the same name."""
    given = {name: getattr(args, name) for name in kind.__struct_fields__ if hasattr(args, name)}
    try:
        options = msgspec.convert({k: v for k, v in given.items() if v is not None}, kind)
    except msgspec.ValidationError as exc:
        raise ValueError(f"{kind.__struct_config__.tag} options: {exc}") from exc
    spec = RoleSpec(
        options=cast(RoleOptions, options),  # Opts is one of RoleOptions' members
        connect=getattr(args, "connect", None) or zenoh_config.DEFAULT_ENDPOINT,
        run=getattr(args, "run", None) or "demo",
        log_level=args.log_level,
        scenario=scenario,
    )
    return spec, options
