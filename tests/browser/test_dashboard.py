"""The dashboard in a real browser (Debian's Chromium driven by Playwright) against a live swarm."""

import io
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from swarm.control.modes import Mode
from swarm.protocol.messages import SupervisorControl, encode
from swarm.run.processes import free_port
from tests.browser.conftest import ARTIFACTS, CHROMIUM, open_page
from tests.support.swarm_run import SwarmRun

pytestmark = pytest.mark.timeout(240)


def amber_pixels(png: bytes) -> int:
    """Pixels of the APPROACH colour in the scene (left of the control panel)."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    scene = img[:, : int(img.shape[1] * 0.7)]
    r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
    return int(np.sum((r > 150) & (r - b > 80) & (g > 70) & (g < r - 30)))


def test_dashboard_supervises_a_live_swarm(procs, router, run_id, tmp_path, browser):
    run = SwarmRun(
        procs,
        router,
        run_id,
        tmp_path,
        object="torus",
        robots=4,
        clock="realtime",
        seed=3,
        trajectory="linear",
        duration=600.0,
    )
    try:
        run.start_world()
        run.start_supervisor("--wait-start", exit_when_done=False)  # as under a dashboard
        for i in range(4):
            run.start_agent(f"r{i}")
        port = free_port() + 1
        procs.start(
            "dashboard", "dashboard", "--connect", router, "--run", run_id, "--port", str(port)
        )
        page = open_page(browser, port)
        page.get_by_text("robots alive: 4").wait_for(timeout=30_000)
        page.wait_for_timeout(1500)
        shot = page.screenshot()
        ARTIFACTS.mkdir(exist_ok=True)
        (ARTIFACTS / "dashboard.png").write_bytes(shot)
        assert not page.get_by_text("WebGL unavailable").is_visible()
        assert amber_pixels(shot) > 100, "the robots (APPROACH, amber) are not in the picture"
        assert run.latest_status().phase == "idle"

        # Start: the supervisor's broadcast, checked on the bus, and the swarm leaves idle.
        page.get_by_role("button", name="Start", exact=True).click()
        run.wait_for(lambda: run.tasks and run.tasks[-1].flag == "start", 10, "start broadcast")
        run.wait_phase({"approach", "surround"}, 15)
        run.wait_for(
            lambda: any(abs(s.vx) + abs(s.vy) > 0.05 for _, s in run.states[-20:]),
            10,
            "robots moving",
        )

        # A trajectory change reaches the supervisor.
        page.get_by_role("combobox", name="Kind").click()
        page.get_by_role("option", name="sinusoidal").click()
        page.get_by_role("button", name="Apply trajectory").click()
        run.wait_for(
            lambda: run.tasks and run.tasks[-1].trajectory.kind == "sinusoidal",
            10,
            "the new trajectory",
        )

        # E-STOP: every robot commands zero within a period of the abort reaching it.
        page.get_by_role("button", name="E-STOP").click()
        run.wait_for(lambda: run.tasks and run.tasks[-1].flag == "abort", 10, "abort broadcast")
        seen = time.monotonic()

        def every_robot_stopped() -> bool:
            last = {key: s for key, s in run.states}  # each robot's newest state
            return bool(last) and all(
                s.vx == 0.0 and s.vy == 0.0 and s.mode == Mode.APPROACH for s in last.values()
            )

        run.wait_for(every_robot_stopped, 5, "every robot stopped")
        assert time.monotonic() - seen < 5
        time.sleep(0.5)  # and they stay stopped
        later = [s for _, s in run.states[-20:]]
        assert all(s.vx == 0.0 and s.vy == 0.0 for s in later)
        # The E-STOP latches: the page says when and who, greys what the supervisor would refuse
        # and offers only a re-arm; the supervisor refuses a start from elsewhere meanwhile.
        page.get_by_text("E-STOP LATCHED").wait_for(timeout=10_000)
        assert page.get_by_text("by dashboard client").first.is_visible()
        for name in ("Start", "Resume", "Apply trajectory"):
            assert page.get_by_role("button", name=name, exact=True).is_disabled(), name
        assert page.get_by_role("button", name="Re-arm").is_enabled()
        (ARTIFACTS / "dashboard-after-estop.png").write_bytes(page.screenshot())
        run.session.put(
            run.keys.supervisor_control,
            encode(SupervisorControl(seq=10**6, flag="start", operator="a script")),
        )
        time.sleep(1.0)
        assert run.tasks[-1].flag == "abort", "a start got through the latch"

        # The world server dies: the page says so instead of freezing; it comes back: all clear.
        run.world.send_signal(signal.SIGKILL)
        run.world.wait()
        page.get_by_text("world server: not responding").wait_for(timeout=10_000)
        run.start_world()
        page.get_by_text("world server: not responding").wait_for(state="detached", timeout=20_000)

        # A second browser that connects late sees the current state.
        late = browser.new_page(viewport={"width": 1280, "height": 800})
        late.goto(f"http://127.0.0.1:{port}")
        late.get_by_text("robots alive: 4").wait_for(timeout=20_000)
        late.get_by_text("aborted").first.wait_for(timeout=10_000)
        late.get_by_text("E-STOP LATCHED").wait_for(timeout=10_000)  # the supervisor kept it

        # Re-arm (from the late page): a new task, idle; Start works again and the robots move.
        late.get_by_role("button", name="Re-arm").click()
        run.wait_for(lambda: run.tasks[-1].flag == "idle", 10, "the re-armed idle task")
        page.get_by_text("E-STOP LATCHED").wait_for(state="detached", timeout=10_000)
        page.get_by_role("button", name="Start", exact=True).click()
        run.wait_for(lambda: run.tasks[-1].flag == "start", 10, "start after the re-arm")
        run.wait_for(
            lambda: any(abs(s.vx) + abs(s.vy) > 0.05 for _, s in run.states[-20:]),
            15,
            "robots moving again",
        )
        (ARTIFACTS / "dashboard-after-rearm.png").write_bytes(page.screenshot())

        # The E-STOP's key: Escape, anywhere on the page, latches it as the button does.
        page.keyboard.press("Escape")
        run.wait_for(lambda: run.tasks[-1].flag == "abort", 10, "abort broadcast by the key")
        page.get_by_text("E-STOP LATCHED").wait_for(timeout=10_000)

        # A robot's process dies: the page lists the alert, with its time.
        run.kill_agent("r3")
        page.get_by_text("r3 left the bus").wait_for(timeout=10_000)
        page.get_by_text("r3 left the bus").scroll_into_view_if_needed()
        (ARTIFACTS / "dashboard-alerts.png").write_bytes(page.screenshot())
    finally:
        run.close()


def test_browser_is_available_in_ci():
    # CI installs chromium (.ci/run); a skip of the test above there would hide a broken install.
    import os

    if os.environ.get("CI") == "true":
        assert shutil.which("chromium") or Path(CHROMIUM).exists()
