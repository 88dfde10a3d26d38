"""Run each fault, fuzzing and security test several times; print the trials, successes and the
figures each trial measured, as a Markdown table (also written to docs/results/reliability.md).

    .venv/bin/python scripts/reliability.py --trials 3
"""

from __future__ import annotations

import argparse
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = [
    (
        "SIGKILL 2 of 6 robots in TRANSPORT",
        "tests/integration/test_reliability.py::test_killed_robots_are_survived",
    ),
    (
        "hung robot, router restart, dashboard death",
        "tests/integration/test_reliability.py::test_realtime_faults_hung_robot_router_restart_and_dashboard",
    ),
    (
        "a robot added mid-task",
        "tests/integration/test_reliability.py::test_a_robot_added_mid_task_joins_the_cage",
    ),
    (
        "world server death and return",
        "tests/integration/test_reliability.py::"
        "test_world_server_death_stops_motors_and_its_return_ends_the_run_cleanly",
    ),
    (
        "fuzzing every key",
        "tests/integration/test_reliability.py::test_fuzzing_every_key_changes_nothing",
    ),
    (
        "two runs on one router",
        "tests/integration/test_reliability.py::test_two_runs_on_one_router_never_meet",
    ),
    (
        "no credential, no entry",
        "tests/integration/test_security.py::test_without_a_credential_nobody_gets_in",
    ),
    (
        "forged task and state (ACL)",
        "tests/integration/test_security.py::test_credentials_publish_only_their_own_keys",
    ),
    (
        "ROS 2 topics under the ACL",
        "tests/integration/test_security.py::test_ros2_topics_under_the_acl",
    ),
    (
        "a host's link cut (3 hosts)",
        "tests/multihost/test_multihost.py::test_three_hosts_cage_and_a_cut_host_stops_safely",
    ),
]
FIGURE = re.compile(r"^(killed 2|hung robot|r06 joined|world killed|fuzz:|host 3 cut).*$", re.M)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--out", default=str(ROOT / "docs/results/reliability.md"))
    parser.add_argument("-k", help="only the tests whose name contains this")
    args = parser.parse_args()
    rows = []
    for title, test in TESTS:
        if args.k and args.k not in test:
            continue
        passed, figures, walls = 0, [], []
        for trial in range(args.trials):
            start = time.monotonic()
            out = subprocess.run(
                [sys.executable, "-m", "pytest", test, "-q", "-s", "-p", "no:cacheprovider"],
                cwd=ROOT,
                capture_output=True,
                text=True,
            )
            walls.append(time.monotonic() - start)
            ok = out.returncode == 0
            skipped = " skipped" in out.stdout and " passed" not in out.stdout
            passed += ok and not skipped
            figures += [m.group(0) for m in FIGURE.finditer(out.stdout)]
            status = "skipped" if skipped else ("passed" if ok else "FAILED")
            print(f"{title}: trial {trial + 1} {status} ({walls[-1]:.0f} s)", flush=True)
        rows.append((title, test, passed, args.trials, figures, sum(walls) / len(walls)))
    lines = [
        f"# Reliability trials ({platform.node()}, {time.strftime('%Y-%m-%d')}, "
        f"{args.trials} trials each)",
        "",
        "`.venv/bin/python scripts/reliability.py --trials N` made this table.",
        "",
        "| promise | test | successes / trials | mean wall (s) |",
        "|---|---|---|---|",
    ]
    for title, test, passed, trials, _, wall in rows:
        lines.append(f"| {title} | `{test.split('::')[1]}` | {passed} / {trials} | {wall:.0f} |")
    lines += ["", "## What each trial measured", ""]
    for title, _, _, _, figures, _ in rows:
        for figure in figures:
            lines.append(f"- {title}: {figure}")
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    return 0 if all(p == t for _, _, p, t, _, _ in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
