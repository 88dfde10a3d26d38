"""A recorded run replayed into the dashboard and scrubbed in the browser.

`swarm run --record` makes the bag; `swarm replay --stay` plays it onto a test router; the
dashboard shows it with its replay panel. The test clicks the time slider at two points and
checks that the floor the dashboard is sent jumps there and that the robots are elsewhere, then
pauses and steps one tick.
"""

import subprocess
import sys
import threading
import time

import msgspec
import pytest
import zenoh

from swarm.protocol import bus, zenoh_config
from swarm.protocol.messages import WorldTruth
from swarm.run.processes import free_port
from tests.browser.conftest import ARTIFACTS, open_page

pytestmark = pytest.mark.timeout(240)


def test_a_scrubbed_replay_moves_the_robots(procs, router, run_id, tmp_path, browser):
    bag = tmp_path / "bag"
    subprocess.run(
        [
            *(sys.executable, "-m", "swarm", "run", "--robots", "4", "--seed", "2"),
            *("--duration", "40", "--no-laser", "--record", str(bag)),
        ],
        capture_output=True,
        timeout=120,
    )
    assert (bag / "metadata.yaml").exists()
    truths: list[WorldTruth] = []
    lock = threading.Lock()
    decoder = msgspec.msgpack.Decoder(WorldTruth)

    def on_truth(sample: zenoh.Sample) -> None:
        with lock:
            truths.append(decoder.decode(bus.payload_of(sample)))

    session = zenoh.open(zenoh_config.client_config(router))
    sub = session.declare_subscriber(bus.Keys(run_id).truth, on_truth)
    port = free_port() + 1
    procs.start("dashboard", "dashboard", "--connect", router, "--run", run_id, "--port", str(port))
    procs.start("replay", "replay", str(bag), "--connect", router, "--run", run_id, "--stay")

    def latest() -> WorldTruth:
        with lock:
            return truths[-1]

    def settle_near(t: float) -> WorldTruth:
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            with lock:
                if truths and abs(truths[-1].stamp - t) < 3.0:
                    return truths[-1]
            time.sleep(0.1)
        raise AssertionError(f"the replay did not go to {t:.1f} s (at {latest().stamp:.1f} s)")

    try:
        page = open_page(browser, port, height=900)
        page.get_by_text("playing at").wait_for(timeout=30_000)
        label = page.locator("label", has_text="Time (s)")
        slider = page.locator(f"[id='{label.get_attribute('for')}']")
        slider.scroll_into_view_if_needed()  # the panel scrolls: its box where it is shown
        box = slider.bounding_box()
        assert box is not None
        shots = {}
        for fraction in (0.1, 0.8):
            slider.click(position={"x": box["width"] * fraction, "y": box["height"] / 2})
            first = settle_near(40.0 * fraction)
            page.wait_for_timeout(800)
            shots[fraction] = (first, page.screenshot())
        (ARTIFACTS / "replay-scrubbed.png").write_bytes(shots[0.8][1])
        early, late = shots[0.1][0], shots[0.8][0]
        moved = {
            a.key: ((a.x - b.x) ** 2 + (a.y - b.y) ** 2) ** 0.5
            for a in early.robots
            for b in late.robots
            if a.key == b.key
        }
        assert len(moved) == 4 and max(moved.values()) > 0.2, moved
        assert shots[0.1][1] != shots[0.8][1], "the dashboard drew the same floor at both times"

        page.get_by_role("button", name="Pause").click()
        page.get_by_text("paused at").wait_for(timeout=10_000)
        time.sleep(0.5)
        held = latest().tick
        time.sleep(1.0)
        assert latest().tick == held, "a paused replay still sends the floor"
        page.get_by_role("button", name="Step one tick").click()
        deadline = time.monotonic() + 10
        while latest().tick == held and time.monotonic() < deadline:
            time.sleep(0.05)
        assert latest().tick == held + 1, "one step is one tick of the floor"
    finally:
        bus.close_quietly(session, sub)
