"""The supervision dashboard: a viser page showing the live swarm, with the supervisor's controls.

It only listens (ground truth, robot states, task, status) and speaks to the supervisor and the
launcher — never to robots one by one. Everything it draws comes from the bus, so a browser that
connects late sees the current state, and a missing world or supervisor is reported, not frozen.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from typing import Any, Literal, cast

import msgspec
import numpy as np
import viser
import zenoh

from dashboard.scene import FloorScene
from swarm.control.modes import Mode
from swarm.protocol import bus
from swarm.protocol.messages import (
    ControlFlag,
    LauncherCommand,
    ReplayControl,
    ReplayPosition,
    RobotState,
    SupervisorControl,
    Task,
    TaskStatus,
    Trajectory,
    TrajectoryKind,
    WorldInfo,
    WorldTruth,
    encode,
)
from swarm.scenario.shapes import NAMED

log = logging.getLogger("dashboard")

STALE_S = 2.0  # s without news before a robot, the world or the supervisor shows as gone


class Dashboard:
    """A viser server bound to one run's keys."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: bus.Keys,
        host: str = "127.0.0.1",
        port: int = 8080,
        rate_hz: float = 20.0,
    ) -> None:
        self.session, self.keys, self.rate = session, keys, rate_hz
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.url = f"http://{host}:{port}"
        self._lock = threading.Lock()
        self.truth: WorldTruth | None = None
        self.truth_at = 0.0
        self.states: dict[str, tuple[RobotState, float]] = {}
        self.task: Task | None = None
        self.status: TaskStatus | None = None
        self.status_at = 0.0
        self.info: WorldInfo | None = None
        self.path: deque[tuple[float, float]] = deque(maxlen=2000)
        self.errors: deque[tuple[float, float]] = deque(maxlen=2000)
        self._seq = int(time.time() * 1000) % 2**31  # later dashboards outrank earlier ones
        self._truth_inbox = bus.Inbox(WorldTruth, "dashboard")
        self._state_inbox = bus.Inbox(RobotState, "dashboard")
        self._task_inbox = bus.Inbox(Task, "dashboard")
        self._status_inbox = bus.Inbox(TaskStatus, "dashboard")
        self._replay_inbox = bus.Inbox(ReplayPosition, "dashboard")
        self.replay: ReplayPosition | None = None  # a replay's position, when one plays this run
        self.replay_at = 0.0
        self._synced_task = False  # the trajectory controls took the first task's values
        self._build_scene()
        self._build_gui()
        self._entities = [
            session.declare_subscriber(keys.truth, self._on_truth),
            session.declare_subscriber(keys.all_states, self._on_state),
            session.declare_subscriber(keys.task, self._on_task),
            session.declare_subscriber(keys.status, self._on_status),
            session.declare_subscriber(keys.replay_position, self._on_replay),
        ]

    # --- bus ---------------------------------------------------------------------------------

    def _on_truth(self, sample: zenoh.Sample) -> None:
        truth = self._truth_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if truth is not None:
            with self._lock:
                if self.truth is not None and truth.stamp < self.truth.stamp - 1.0:
                    self.path.clear()  # the world restarted, maybe with another object
                    self.info = None
                self.truth, self.truth_at = truth, time.monotonic()
                if (
                    not self.path
                    or math.dist(self.path[-1], (truth.object.x, truth.object.y)) > 0.01
                ):
                    self.path.append((truth.object.x, truth.object.y))

    def _on_state(self, sample: zenoh.Sample) -> None:
        state = self._state_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if state is not None:
            with self._lock:
                self.states[bus.Keys.robot_of(str(sample.key_expr))] = (state, time.monotonic())

    def _on_task(self, sample: zenoh.Sample) -> None:
        task = self._task_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if task is not None:
            with self._lock:
                if self.task is None or task.seq >= self.task.seq or task.stamp < self.task.stamp:
                    self.task = task

    def _on_status(self, sample: zenoh.Sample) -> None:
        status = self._status_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if status is not None:
            with self._lock:
                self.status, self.status_at = status, time.monotonic()
                if status.tracking_error is not None:
                    self.errors.append((status.stamp, status.tracking_error))

    def _on_replay(self, sample: zenoh.Sample) -> None:
        pos = self._replay_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if pos is not None:
            with self._lock:
                if self.replay is not None and pos.t < self.replay.t - 0.5:
                    self.path.clear()  # scrubbed back: the object's path starts again
                    self.errors.clear()
                self.replay, self.replay_at = pos, time.monotonic()

    def send_replay(
        self, action: Literal["pause", "play", "step", "seek"], t: float | None = None
    ) -> None:
        """An order to the replay of this run (pause, play, one tick, go to `t` s)."""
        self._seq += 1
        command = ReplayControl(seq=self._seq, action=action, t=t)
        self.session.put(self.keys.replay_control, encode(command), **bus.qos("replay_control"))

    def _fetch(self) -> None:
        """Ask the world for its description and the supervisor for the task (late start)."""
        try:
            for reply in self.session.get(self.keys.world_info, timeout=1.0):
                if reply.ok is not None:
                    self.info = msgspec.msgpack.decode(reply.ok.payload.to_bytes(), type=WorldInfo)
            if self.task is None:
                for reply in self.session.get(self.keys.task, timeout=1.0):
                    if reply.ok is not None:
                        self._on_task(reply.ok)
        except (zenoh.ZError, msgspec.DecodeError) as exc:
            log.info("world or supervisor not answering yet: %s", exc)

    # --- outgoing: only to the supervisor and the launcher -----------------------------------

    def send_control(
        self,
        flag: ControlFlag | None = None,
        trajectory: Trajectory | None = None,
        operator: str = "",
    ) -> None:
        self._seq += 1
        control = SupervisorControl(
            seq=self._seq, flag=flag, trajectory=trajectory, operator=operator
        )
        self.session.put(
            self.keys.supervisor_control, encode(control), **bus.qos("supervisor_control")
        )
        log.info("sent %s%s", flag or "", f" trajectory={trajectory.kind}" if trajectory else "")

    def send_fault(self, action: Literal["pause", "resume", "kill"]) -> None:
        """A fault on purpose on the picked robot, which its launcher carries out."""
        robot = self.robot_pick.value
        if robot and robot != "-":
            self._seq += 1
            command = LauncherCommand(seq=self._seq, action=action, robot=robot)
            self.session.put(
                self.keys.launcher_control, encode(command), **bus.qos("launcher_control")
            )

    def send_launcher(
        self, action: Literal["add", "remove", "object"], object_name: str | None = None
    ) -> None:
        """Ask the launcher for one more robot, one fewer, or (before the start) another object."""
        self._seq += 1
        command = LauncherCommand(seq=self._seq, action=action, object=object_name)
        self.session.put(self.keys.launcher_control, encode(command), **bus.qos("launcher_control"))

    # --- scene -------------------------------------------------------------------------------

    def _build_scene(self) -> None:
        self.scene = FloorScene(self.server)
        s = self.server

        @s.scene.on_pointer_event(event_type="click")
        def _(event: viser.ScenePointerEvent) -> None:
            if not self.click_sets_goal.value:
                return
            origin, direction = np.asarray(event.ray_origin), np.asarray(event.ray_direction)
            if abs(direction[2]) < 1e-6:
                return
            t = -origin[2] / direction[2]
            goal = origin + t * direction
            self.send_control(
                trajectory=Trajectory(
                    kind="waypoint", speed=self.speed.value, goal=(float(goal[0]), float(goal[1]))
                )
            )

    def _draw(self) -> None:
        with self._lock:
            truth, task, info = self.truth, self.task, self.info
            states = {k: s for k, (s, at) in self.states.items() if time.monotonic() - at < STALE_S}
            path = np.array(self.path) if len(self.path) >= 2 else None
        if truth is not None:
            self.scene.draw(truth, task, info, states, path, self.show_links.value)

    # --- GUI ---------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        g = self.server.gui
        with g.add_folder("Supervision"):
            self.start_button = g.add_button("Start", color="green", icon=None)
            self.hold_button = g.add_button("Hold")
            self.resume_button = g.add_button("Resume")
            self.estop_button = g.add_button(
                "E-STOP", color="red", hint="abort: every robot stops, latched until a re-arm"
            )
            self.rearm_button = g.add_button(
                "Re-arm", hint="clear the E-STOP: a new task, idle until Start", disabled=True
            )
            self.start_button.on_click(lambda _: self.send_control("start"))
            self.hold_button.on_click(lambda _: self.send_control("hold"))
            self.resume_button.on_click(lambda _: self.send_control("resume"))
            self.estop_button.on_click(
                lambda event: self.send_control("abort", operator=_operator(event))
            )
            # One key, anywhere on the page, does what the button does.
            estop_key = self.server.gui.add_command(
                "E-STOP", description="stop every robot (latches)", hotkey="escape"
            )
            estop_key.on_trigger(
                lambda event: self.send_control("abort", operator=_operator(event))
            )
            self.rearm_button.on_click(
                lambda event: self.send_control("rearm", operator=_operator(event))
            )
        with g.add_folder("Trajectory"):
            self.in_force = g.add_markdown("**In force:** –")
            self.kind = g.add_dropdown(
                "Kind", ("waypoint", "linear", "sinusoidal"), initial_value="linear"
            )
            self.speed = g.add_slider(
                "Speed (m/s)", min=0.01, max=0.2, step=0.01, initial_value=0.05
            )
            self.length = g.add_slider("Length (m)", min=0.5, max=6.0, step=0.1, initial_value=3.0)
            self.heading = g.add_slider("Heading (deg)", min=-180, max=180, step=5, initial_value=0)
            self.amplitude = g.add_slider(
                "Amplitude (m)", min=0.0, max=1.5, step=0.05, initial_value=0.5
            )
            self.click_sets_goal = g.add_checkbox("Click floor sets goal", initial_value=True)
            self.apply_button = g.add_button("Apply trajectory")
            self.apply_button.on_click(lambda _: self.send_control(trajectory=self._trajectory()))
        with g.add_folder("Robots"):
            add = g.add_button("Add robot")
            remove = g.add_button("Remove a robot")
            add.on_click(lambda _: self.send_launcher("add"))
            remove.on_click(lambda _: self.send_launcher("remove"))
            self.object_pick = g.add_dropdown("Object", tuple(NAMED), initial_value="torus")
            use_object = g.add_button("Use this object (before Start)")
            use_object.on_click(lambda _: self.send_launcher("object", self.object_pick.value))
            self.show_links = g.add_checkbox("Show i+/i- links", initial_value=True)
            self.robot_pick = g.add_dropdown("Details of", ("-",), initial_value="-")
            self.robot_details = g.add_markdown("")
            # Faults on purpose, for demonstrations: the picked robot's launcher carries them out.
            with g.add_folder("Faults on purpose", expand_by_default=False):
                g.add_button("Pause its agent").on_click(lambda _: self.send_fault("pause"))
                g.add_button("Resume it").on_click(lambda _: self.send_fault("resume"))
                g.add_button("Kill its agent").on_click(lambda _: self.send_fault("kill"))
        with g.add_folder("Replay") as self.replay_folder:
            self.replay_md = g.add_markdown("")
            self.replay_time = g.add_slider(
                "Time (s)", min=0.0, max=1.0, step=0.1, initial_value=0.0
            )
            self.replay_play = g.add_button("Pause")
            self.replay_step = g.add_button("Step one tick")

            @self.replay_time.on_update
            def _(event: viser.GuiEvent) -> None:
                if event.client is not None:  # the viewer moved it, not the position update
                    self.send_replay("seek", float(self.replay_time.value))

            @self.replay_play.on_click
            def _(_: viser.GuiEvent) -> None:
                with self._lock:
                    playing = self.replay is not None and self.replay.playing
                self.send_replay("pause" if playing else "play")

            self.replay_step.on_click(lambda _: self.send_replay("step"))
        self.replay_folder.visible = False
        with g.add_folder("Status"):
            self.status_md = g.add_markdown("waiting for the swarm…")
            self.alerts_md = g.add_markdown("**Alerts:** none")
            self.legend = g.add_markdown(
                "**Legend** — <span style='color:#f0a028'>● APPROACH</span> · "
                "<span style='color:#2878f0'>● SURROUND</span> · "
                "<span style='color:#1eb450'>● TRANSPORT</span> · "
                "<span style='color:#c82828'>▭ object</span> · "
                "<span style='color:#7878ff'>○ cage</span> · "
                "<span style='color:#fa78c8'>— reference</span>"
            )
        with g.add_folder("Plots"):
            self.error_plot = self._line_plot(
                "Tracking error", "t (s)", "tracking error (m)", "red"
            )
            self.quorum_plot = self._line_plot("Quorum per robot", "robot", "quorum", "blue")

    def _line_plot(self, title: str, x: str, y: str, stroke: str) -> viser.GuiUplotHandle:
        return self.server.gui.add_uplot(
            data=(np.zeros(1), np.zeros(1)),
            series=(viser.uplot.Series(label=x), viser.uplot.Series(label=y, stroke=stroke)),
            scales={"x": viser.uplot.Scale(time=False, auto=True)},
            title=title,
            aspect=2.0,
        )

    def _trajectory(self) -> Trajectory:
        kind = cast("TrajectoryKind", self.kind.value)
        heading = math.radians(self.heading.value)
        if kind == "waypoint":
            with self._lock:
                t = self.truth
            base = (t.object.x, t.object.y) if t is not None else (0.0, 0.0)
            goal = (
                base[0] + self.length.value * math.cos(heading),
                base[1] + self.length.value * math.sin(heading),
            )
            return Trajectory(kind="waypoint", speed=self.speed.value, goal=goal)
        return Trajectory(
            kind=kind,
            speed=self.speed.value,
            length=self.length.value,
            heading=heading,
            amplitude=self.amplitude.value,
        )

    def _update_task_panel(self, task: Task | None) -> None:
        """What the swarm is running now; the controls start from it (once)."""
        if task is None:
            return
        tr = task.trajectory
        held = " (held)" if tr.held_since is not None else ""
        text = f"**In force:** {tr.kind}{held}, {tr.speed:.2f} m/s"
        if tr.kind == "waypoint" and tr.goal is not None:
            text += f", goal ({tr.goal[0]:.2f}, {tr.goal[1]:.2f})"
        elif tr.kind in ("linear", "sinusoidal"):
            text += f", {tr.length:.1f} m at {math.degrees(tr.heading):.0f}°"
            if tr.kind == "sinusoidal":
                text += f", amplitude {tr.amplitude:.2f} m"
        text += f" · flag {task.flag}"
        self.in_force.content = text
        if not self._synced_task and tr.kind in self.kind.options:
            self._synced_task = True
            _set(self.kind, tr.kind)
            _set(self.speed, min(max(tr.speed, self.speed.min), self.speed.max))
            if tr.kind != "waypoint":
                _set(self.length, min(max(tr.length, self.length.min), self.length.max))
                _set(self.heading, round(math.degrees(tr.heading) / 5) * 5)
                _set(self.amplitude, min(max(tr.amplitude, 0.0), self.amplitude.max))

    def _update_replay_panel(self, pos: ReplayPosition | None, fresh: bool) -> None:
        self.replay_folder.visible = pos is not None and fresh
        if pos is None or not fresh:
            return
        if self.replay_time.max != max(pos.duration, 0.1):
            self.replay_time.max = max(pos.duration, 0.1)
        _set(self.replay_time, round(min(pos.t, pos.duration), 1))
        self.replay_play.label = "Pause" if pos.playing else "Play"
        state = "playing" if pos.playing else "paused"
        self.replay_md.content = (
            f"**Replay** {state} at {pos.t:.1f} of {pos.duration:.1f} s ({pos.speed:g}×)"
        )

    def _update_panels(self) -> None:
        now = time.monotonic()
        with self._lock:
            task, replay, replay_fresh = self.task, self.replay, now - self.replay_at < STALE_S
        self._update_task_panel(task)
        self._update_replay_panel(replay, replay_fresh)
        with self._lock:
            status, truth = self.status, self.truth
            world_ok = truth is not None and now - self.truth_at < STALE_S
            sup_ok = status is not None and now - self.status_at < STALE_S
            states = {k: s for k, (s, at) in self.states.items() if now - at < STALE_S}
            errors = list(self.errors)
        lines = []
        if not world_ok:
            lines.append("**WARNING — world server: not responding**")
        if not sup_ok:
            lines.append("**WARNING — supervisor: not responding**")
        if status is not None:
            modes = ", ".join(f"{k} {v}" for k, v in sorted(status.modes.items())) or "none"

            def fmt(x: float | None, unit: str = "s") -> str:
                return "–" if x is None else f"{x:.2f} {unit}"

            verdict = {"success": "SUCCESS —", "failure": "FAILURE —", "aborted": "ABORTED —"}.get(
                status.phase, status.phase
            )
            if status.estop is not None:
                latch = status.estop
                by = f" by {latch.operator}" if latch.operator else ""
                lines.append(
                    f"**E-STOP LATCHED** at t={latch.stamp:.1f} s ({latch.wall}){by} — every "
                    "robot stopped; Re-arm to go on"
                )
            lines += [
                f"**Phase:** {verdict} {status.reason}",
                f"**Time:** {status.stamp:.1f} s · **robots alive:** {status.robots_alive}",
                f"**Modes:** {modes}",
                f"**First closure:** {fmt(status.t_first_closure)} · "
                f"**all in TRANSPORT:** {fmt(status.t_all_transport)}",
                f"**Tracking error:** {fmt(status.tracking_error, 'm')} · "
                f"**RMSE:** {fmt(status.rmse, 'm')}",
            ]
        if truth is not None:
            lines.append(
                f"**Overlaps now:** {truth.overlaps} · **contacts:** {truth.object_contacts}"
            )
        self.status_md.content = "\n\n".join(lines) or "waiting for the swarm…"
        alerts = status.alerts if status is not None else []
        self.alerts_md.content = (
            "**Alerts** (newest first):\n\n"
            + "\n\n".join(f"t={a.stamp:.1f} s — {a.text}" for a in reversed(alerts))
            if alerts
            else "**Alerts:** none"
        )
        latched = status is not None and status.estop is not None
        for button in (self.start_button, self.hold_button, self.resume_button, self.apply_button):
            button.disabled = latched  # the supervisor refuses them until a re-arm
        self.rearm_button.disabled = not latched
        keys = tuple(sorted(states)) or ("-",)
        if tuple(self.robot_pick.options) != keys:
            self.robot_pick.options = keys
        pick = self.robot_pick.value
        if pick in states:
            st = states[pick]
            self.robot_details.content = (
                f"**{pick}** — mode {Mode(st.mode).name}, quorum {st.quorum}, "
                f"closure {'yes' if st.closure else 'no'}, battery {st.battery:.0%}"
            )
        if errors:
            e = np.array(errors)
            self.error_plot.data = (e[:, 0], e[:, 1])
        if states:
            q = np.array([states[k].quorum for k in sorted(states)], dtype=float)
            self.quorum_plot.data = (np.arange(len(q), dtype=float), q)

    # --- loop --------------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        period = 1.0 / self.rate
        last_panels = last_fetch = 0.0
        print(f"dashboard: {self.url}", flush=True)
        try:
            while not stop.is_set():
                t0 = time.monotonic()
                if (self.info is None or self.task is None) and t0 - last_fetch > 2.0:
                    self._fetch()
                    last_fetch = t0
                with self.server.atomic():
                    self._draw()
                if t0 - last_panels >= 0.5:
                    self._update_panels()
                    last_panels = t0
                stop.wait(max(0.0, period - (time.monotonic() - t0)))
        finally:
            bus.undeclare_all(*self._entities)
            self.server.stop()


def _operator(event: viser.GuiEvent | viser.CommandEvent) -> str:
    """Who pressed a control: the page's viser client."""
    return "dashboard" if event.client is None else f"dashboard client {event.client.client_id}"


def _set(handle: Any, value: Any) -> None:
    """Set a GUI input from the server (viser's setter, which its type hints do not show)."""
    handle.value = value
