"""The experiment pipeline end to end: trials, parallel batch, resume after an interruption,
tables and figures. (The batches themselves are long; here each runs a couple of short trials.)"""

import itertools
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarm.experiment import batch
from swarm.experiment import trials as ex
from swarm.experiment.ledger import SEED_BLOCKS, block_of_seed, read_ledger
from swarm.experiment.stats import wilson
from swarm.experiment.tables import sweeps_summary, table2_markdown
from swarm.scenario.config import Scenario


def test_wilson_interval_matches_known_values():
    lo, hi = wilson(10, 10)
    assert lo == pytest.approx(0.7225, abs=1e-3) and hi == pytest.approx(1.0)
    lo, hi = wilson(9, 10)
    assert lo == pytest.approx(0.5958, abs=1e-3) and hi == pytest.approx(0.9821, abs=1e-3)


def test_table2_batch_has_at_least_the_papers_trials_per_band():
    trials = ex.table2_trials()
    counts: dict[tuple[str, str, str], int] = {}
    for t in trials:
        key = (t.labels["supervisor"], t.labels["object"], t.labels["band"])
        counts[key] = counts.get(key, 0) + 1
    for row in ex.SUPERVISOR_ROWS:
        for (obj, band), paper in ex.PAPER_TRIALS.items():
            assert counts[(row, obj, band)] >= paper, (row, obj, band)
    assert len(trials) >= 3 * 253
    assert {t.labels["n"] for t in trials if t.labels["object"] == "torus"} == set(range(5, 21))
    assert {t.labels["n"] for t in trials if t.labels["object"] == "L"} == set(range(7, 21))
    ids = [t.id for t in trials]
    assert len(set(ids)) == len(ids)
    assert ids == [t.id for t in ex.table2_trials()]  # stable: resume finds them again
    by_row = {
        row: [t.scenario["seed"] for t in trials if t.labels["supervisor"] == row]
        for row in ex.SUPERVISOR_ROWS
    }
    torus = [
        t for t in trials if t.labels["object"] == "torus" and t.labels["supervisor"] == "alone"
    ]
    assert len({t.scenario["seed"] for t in torus}) == len(torus)  # one seed per trial
    assert by_row["alone"] == by_row["governor"] == by_row["both"]  # the rows are paired
    for t in trials:
        row = ex.SUPERVISOR_ROWS[t.labels["supervisor"]]
        assert {k: t.scenario[k] for k in row} == row


def test_table3_runs_the_controllers_feedforward_unless_asked_for_both():
    def ran(trials: list[ex.Trial]) -> set[bool]:
        assert all(
            t.labels["feedforward"] == t.scenario["controller"]["feedforward"] for t in trials
        )
        return {t.labels["feedforward"] for t in trials}

    assert ran(ex.table3_trials(trials=1)) == {True}  # today's default
    assert ran(ex.table3_trials(trials=1, controller={"feedforward": False})) == {False}
    assert ran(ex.table3_trials(trials=1, feedforward=(False, True))) == {False, True}


def _seeds(trials: list[ex.Trial]) -> set[int]:
    return {t.scenario["seed"] for t in trials}


def test_the_seed_blocks_are_disjoint_in_every_experiment():
    sets = {}
    for name in SEED_BLOCKS:
        base = ex.seed_base(name)
        sets[name] = (
            _seeds(ex.table2_trials(seed=base))
            | _seeds(ex.table3_trials(seed=base))
            | _seeds(ex.ablation_trials(seed=base, deviations=["defaults"]))
            | _seeds(ex.sweep_trials("length_unit", [0.4], seed=base))
            | _seeds(ex.faults_trials(seed=base, extra=(1, 2, 3, 13)))
            # the largest team and trial index a batch can ask for
            | _seeds(ex.table2_trials(["torus"], [100], {("torus", "large"): 999}, seed=base))
        )
        assert all(block_of_seed(seed).name == name for seed in sets[name])
    for a, b in itertools.combinations(sets, 2):
        assert not sets[a] & sets[b], (a, b)
    # The default of each experiment: tables on the sealed evaluation block, tuning on the other.
    assert ex.DEFAULT_BLOCK == {
        "table2": "evaluation-3",
        "table3": "evaluation-3",
        "sweep": "tuning",
    }
    assert SEED_BLOCKS["evaluation-3"].purpose == "evaluation"
    # seen, or opened and abandoned unread: tuning blocks now
    assert SEED_BLOCKS["evaluation"].purpose == SEED_BLOCKS["evaluation-2"].purpose == "tuning"
    with pytest.raises(ValueError, match="unknown seed block"):
        ex.seed_base("favourite")


def test_a_batch_on_a_block_opened_by_other_code_is_refused_and_runs_nothing(tmp_path):
    """The ledger beside the results says evaluation-3 was opened by other code: the CLI
    refuses the batch (or, in a dirty tree, refuses it for that) and writes no result."""
    (tmp_path / "seed-ledger.jsonl").write_text(
        json.dumps({"block": "evaluation-3", "code": "0" * 40, "commit": "1" * 40, "date": "then"})
        + "\n"
    )
    out = tmp_path / "t2"
    done = subprocess.run(
        _experiment(out, "--seeds", "evaluation-3"), capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2, done.stdout + done.stderr
    assert "refused" in done.stderr and "evaluation block" in done.stderr
    assert not (out / "results.jsonl").exists()


def test_ablation_runs_each_deviation_on_the_same_seeds_and_changes_only_it():
    trials = ex.ablation_trials()
    by_dev: dict[str, list[ex.Trial]] = {}
    for t in trials:
        by_dev.setdefault(t.labels["deviation"], []).append(t)
    assert set(by_dev) == set(ex.DEVIATIONS)
    base = by_dev["defaults"]
    for dev, group in by_dev.items():
        assert len([t for t in group if t.labels["object"] == "torus"]) >= 72
        assert len([t for t in group if t.labels["object"] == "L"]) >= 72
        assert [t.scenario["seed"] for t in group] == [t.scenario["seed"] for t in base]
        controller, scenario = ex.DEVIATIONS[dev]
        for t, b in zip(group, base, strict=True):
            assert t.scenario["controller"] == controller
            changed = {k for k in t.scenario if t.scenario[k] != b.scenario[k]}
            assert changed <= {"controller", *scenario}, (dev, changed)


def test_the_faults_study_fails_k_of_n_robots_the_same_way_for_every_deviation():
    """E5: n = n_min + 1 … n_min + 3, k = 1 … n − n_min distinct robots failed a second into
    TRANSPORT, drawn from the seed's own stream: the same seed the same draw, each deviation the
    same seeds and faults."""
    devs = ("defaults", "spacing_neighbours=ring")
    trials = ex.faults_trials(trials=3, deviations=devs)
    cells = {(t.labels["object"], t.labels["n"], t.labels["k"]) for t in trials}
    assert cells == {
        (obj, n_min + e, k)
        for obj, n_min in (("torus", 5), ("L", 7))
        for e in (1, 2, 3)
        for k in range(1, e + 1)
    }
    assert len(trials) == 2 * len(cells) * 3
    ways = set()
    for t in trials:
        faults = t.scenario["faults"]
        robots = [f["robot"] for f in faults]
        assert len(faults) == t.labels["k"] and len(set(robots)) == len(robots)
        assert all(0 <= r < t.labels["n"] for r in robots)
        assert all(f["phase"] == "transport" for f in faults)
        ways |= {(f["kind"], f["body"]) for f in faults}
    assert ways == set(ex.FAULT_WAYS)
    by_dev = [[t for t in trials if t.labels["deviation"] == d] for d in devs]
    for a, b in zip(*by_dev, strict=True):
        assert (a.scenario["seed"], a.scenario["faults"]) == (
            b.scenario["seed"],
            b.scenario["faults"],
        )
        assert b.scenario["controller"] == {"spacing_neighbours": "ring"}
    assert ex.fault_draw(6101, 6, 1) == ex.fault_draw(6101, 6, 1) != ex.fault_draw(6102, 6, 1)
    with pytest.raises(ValueError, match="unknown deviation"):
        ex.faults_trials(deviations=["nonsense"])


def test_a_changed_parameter_is_a_different_trial():
    a = ex.table2_trials(["torus"], [5], {("torus", "small"): 1}, rows=["both"])
    b = ex.table2_trials(
        ["torus"], [5], {("torus", "small"): 1}, controller={"d_near": 0.5}, rows=["both"]
    )
    assert a[0].id != b[0].id
    c = ex.table2_trials(
        ["torus"], [5], {("torus", "small"): 1}, scenario={"goal_correction": False}, rows=["both"]
    )
    assert c[0].scenario["goal_correction"] is False and c[0].id not in (a[0].id, b[0].id)
    assert b[0].scenario["controller"] == {"d_near": 0.5}


def _experiment(out, *extra: str) -> list[str]:
    return [
        *(sys.executable, "-m", "swarm", "experiment", "table2", "--objects", "torus"),
        *("--sizes", "5,13", "--per-band", "2", "--duration", "12", "--workers", "2"),
        *("--rows", "alone"),
        *("--out", str(out), "--no-progress", "--seeds", "tuning", *extra),
    ]


@pytest.mark.timeout(240)
def test_table2_smoke_run_resumes_after_interruption(tmp_path):
    out = tmp_path / "t2"
    results = out / "results.jsonl"
    # The nearest ledger above the results is the batch's: this one, whatever /tmp holds.
    (tmp_path / "seed-ledger.jsonl").touch()
    proc = subprocess.Popen(_experiment(out), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (
            results.exists() and results.read_text().count("\n") >= 1
        ):
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    first = batch.load_results(results)
    assert 1 <= len(first) < 4, "interrupted after the first trial, before the last"

    done = subprocess.run(_experiment(out), capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = batch.load_results(results)
    assert len(rows) == 4 and len({r["id"] for r in rows}) == 4
    assert {r["id"] for r in first} <= {r["id"] for r in rows}  # nothing lost, nothing redone
    for r in rows:
        assert r["runner"] == "inprocess" and r["scenario"]["duration"] == 12
        assert r["controller"]["length_unit"] > 0 and "seed" in r
    table = (out / "table.md").read_text()
    assert (
        "| torus | n ≤ n_max | 5–5 | method alone | 2 |" in table
        and "| torus | n > n_max | 13–13 | method alone | 2 |" in table
    )
    assert table == table2_markdown(rows)
    assert (out / "success_vs_n.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    batches = [json.loads(line) for line in (out / "batches.jsonl").read_text().splitlines()]
    assert batches[-1]["ran"] == 4 - len(first) and batches[-1]["machine"]["cpus"] >= 1
    # The interrupted batch is on record too, with what it ran.
    assert batches[-2]["interrupted"] and batches[-2]["ran"] == len(first)
    assert not batches[-1]["interrupted"]
    assert batches[-1]["seeds"] == "tuning"
    prov = batches[-1]["provenance"]
    assert prov["commit"] and prov["code"] and set(prov["versions"]) >= {"python", "numpy"}
    assert all(r["provenance"] == prov for r in rows[len(first) :])  # every row carries it
    book = read_ledger(tmp_path / "seed-ledger.jsonl")  # the ledger beside the results folder
    assert [e["block"] for e in book] == ["tuning", "tuning"] and book[0]["folder"] == "t2"


@pytest.mark.timeout(180)
def test_table3_smoke_writes_table_and_figures(tmp_path):
    out = tmp_path / "t3"
    done = subprocess.run(
        [
            *(sys.executable, "-m", "swarm", "experiment", "table3", "--trials", "1"),
            *("--duration", "45", "--out", str(out), "--no-progress", "--rows", "both"),
            *("--seeds", "tuning"),
        ],
        capture_output=True,
        text=True,
        timeout=170,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    rows = batch.load_results(out / "results.jsonl")
    assert sorted((r["labels"]["trajectory"], r["labels"]["closure"]) for r in rows) == [
        ("linear", "global"),
        ("linear", "local"),
        ("sinusoidal", "global"),
        ("sinusoidal", "local"),
    ]
    assert all(
        r["scenario"]["global_closure"] == (r["labels"]["closure"] == "global") for r in rows
    )
    assert all(r["mse"] is not None for r in rows), "45 s reach TRANSPORT: errors are measured"
    assert all(r["rmse_nominal"] is not None for r in rows)
    table = (out / "table.md").read_text()
    assert "| linear | + governor + goal correction | local | on | 1 |" in table
    for fig in ("fig11_object_paths.png", "fig12_robot_paths.png"):
        assert (out / fig).read_bytes()[:4] == b"\x89PNG"


def test_sweeps_summary_pools_each_value_over_its_cells(tmp_path):
    def row(value, n, success, regressions, t, overlaps=0):
        return {
            "labels": {"length_unit": value, "object": "torus", "n": n},
            "success": success,
            "mode_regressions": regressions,
            "t_success": t if success else None,
            "overlaps": overlaps,
        }

    rows = [row(0.4, 5, True, 10, 60.0), row(0.4, 12, True, 20, 70.0), row(0.8, 5, False, 4, 0.0)]
    rows.append(row(0.8, 12, True, 6, 200.0, overlaps=3))
    (tmp_path / "sweep-length_unit").mkdir()
    (tmp_path / "sweep-length_unit" / "results.jsonl").write_text(
        "".join(json.dumps(r) + "\n" for r in rows)
    )
    lines = sweeps_summary(tmp_path, {"length_unit": 0.4}).splitlines()
    assert lines[2] == "| `length_unit` | 0.4 | 2/2 | 15.0 | 65.0 | 0 | yes |"
    assert lines[3] == "| `length_unit` | 0.8 | 1/2 | 5.0 | 200.0 | 3 |  |"


def test_report_writes_one_csv_row_per_trial_of_the_table2_batch(tmp_path):
    """`swarm experiment report --format csv`: the Table II batch as 256 rows that a CSV reader
    (pandas, polars) takes, with the labels, the scenario keys that vary, and every metric."""
    import csv
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    batch = Path(__file__).resolve().parents[2] / "docs" / "results" / "table2-evaluation"
    shutil.copy(batch / "results.jsonl", tmp_path / "results.jsonl")
    command = [sys.executable, "-m", "swarm", "experiment", "report"]
    done = subprocess.run(
        [*command, "--format", "csv", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    table = list(csv.DictReader((tmp_path / "trials.csv").open()))
    source = [json.loads(line) for line in (tmp_path / "results.jsonl").open()]
    assert len(table) == len(source) == 256
    first, row = source[0], table[0]
    assert row["id"] == first["id"] and int(row["seed"]) == first["seed"]
    assert row["label.object"] == first["labels"]["object"]
    assert int(row["scenario.robots"]) == first["scenario"]["robots"]  # varies in the batch
    assert "scenario.eps" not in row  # the same in every trial
    assert float(row["t_first_closure"]) == pytest.approx(first["t_first_closure"])
    assert int(row["regressions_by_cause.quorum"]) == first["regressions_by_cause"]["quorum"]
    assert row["success"] == str(first["success"])


@pytest.mark.timeout(240)
def test_experiment_trials_can_be_recorded_one_bag_each(tmp_path):
    out = tmp_path / "rec"
    command = [
        *(sys.executable, "-m", "swarm", "experiment", "table2", "--objects", "torus"),
        *("--sizes", "5", "--per-band", "1", "--duration", "6", "--workers", "1"),
        *("--rows", "alone", "--out", str(out), "--no-progress", "--record", "--seeds", "tuning"),
    ]
    subprocess.run(command, capture_output=True, timeout=200, check=True)
    rows = batch.load_results(out / "results.jsonl")
    bags = sorted((out / "bags").iterdir())
    assert [b.name for b in bags] == sorted(r["id"] for r in rows)
    assert all((b / "metadata.yaml").exists() for b in bags)


@pytest.mark.timeout(240)
def test_a_realtime_trial_runs_as_swarm_up_and_lands_in_the_results(tmp_path):
    """`--set clock=realtime`: the batch runs its one trial by `swarm up` (separate processes, in
    real time), one worker, and appends the run report like any other row."""
    out = tmp_path / "rt"
    argv = [sys.executable, "-m", "swarm", "experiment", "table2", "--objects", "torus"]
    argv += ["--sizes", "5", "--per-band", "1", "--duration", "15", "--rows", "alone"]
    argv += ["--set", "clock=realtime", "--out", str(out), "--no-progress", "--seeds", "tuning"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=220)
    assert done.returncode == 0, done.stdout + done.stderr
    (row,) = batch.load_results(out / "results.jsonl")
    assert row["runner"] == "realtime" and row["scenario"]["clock"] == "realtime"
    assert row["labels"] == {"supervisor": "alone", "object": "torus", "n": 5, "band": "small"}
    assert 14.0 <= row["sim_time"] <= 16.0 and row["seed"] == 5001
    (line,) = [json.loads(x) for x in (out / "batches.jsonl").read_text().splitlines()]
    assert line["workers"] == 1 and line["ran"] == 1
    assert list((out / "realtime").glob("*/trial*/report.json"))


@pytest.mark.timeout(300)
def test_a_batch_on_a_dask_scheduler_gives_the_local_rows_and_survives_a_dead_worker(tmp_path):
    """`--cluster tcp://...`: a real scheduler and two worker processes on loopback. The rows
    are the local cluster's, seed for seed; a worker killed mid-batch loses nothing (its trial
    runs again on the other)."""
    import os
    import socket

    from dask.distributed import Client

    from swarm.run.processes import free_port

    def wait_port(port: int) -> None:
        deadline = time.monotonic() + 60
        while socket.socket().connect_ex(("127.0.0.1", port)) != 0:
            assert time.monotonic() < deadline, "the scheduler never listened"
            time.sleep(0.2)

    port = free_port()
    dask_cli = str(Path(sys.executable).parent / "dask")
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [dask_cli, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        wait_port(port)
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        dask_cli,
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--no-nanny",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        with Client(address) as client:
            client.wait_for_workers(2, timeout=60)
            pids = client.run(os.getpid)
        trials = ex.table2_trials(
            ["torus"],
            [5, 13],
            {("torus", "small"): 2, ("torus", "large"): 2},
            ex.seed_base("tuning"),
            12.0,
            rows=["alone"],
        )
        (tmp_path / "seed-ledger.jsonl").touch()
        killed = []

        def kill_one_worker_after_the_first_row(rows_file: Path) -> None:
            while not rows_file.exists() or rows_file.read_text().count("\n") < 1:
                time.sleep(0.05)
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

        import threading

        remote = tmp_path / "remote"
        remote.mkdir()
        killer = threading.Thread(
            target=kill_one_worker_after_the_first_row, args=(remote / "results.jsonl",)
        )
        killer.start()
        far = batch.run_batch(trials, remote, progress=False, cluster=address)
        killer.join(10)
        near = batch.run_batch(trials, tmp_path / "local", workers=2, progress=False)
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    assert killed, "no worker was killed"
    assert len(far) == len(near) == len(trials) == 4
    ignore = {"wall_time", "provenance"}
    by_id = {r["id"]: r for r in near}
    for row in far:
        assert {k: v for k, v in row.items() if k not in ignore} == {
            k: v for k, v in by_id[row["id"]].items() if k not in ignore
        }
    batches = [json.loads(line) for line in (remote / "batches.jsonl").read_text().splitlines()]
    assert batches[-1]["cluster"] == address and batches[-1]["crashed"] == 0


def test_a_grid_runs_every_combination_of_its_axes_with_the_link_set_per_kind():
    grid = ex.grid_trials(
        {"link.delay_ms": [0, 50, 100], "link.loss": [0, 0.1], "gain_orbit": [0.35]},
        ["torus"],
        ["n_min"],
        trials=2,
    )
    assert (
        len(grid) == 3 * 2 * 1 * 2
        and grid[0].experiment == "sweep-link.delay_ms+link.loss+gain_orbit"
    )
    cells = {(t.labels["link.delay_ms"], t.labels["link.loss"]) for t in grid}
    assert cells == set(itertools.product([0, 50, 100], [0, 0.1]))
    t = next(t for t in grid if t.labels["link.delay_ms"] == 50 and t.labels["link.loss"] == 0.1)
    link = Scenario(**t.scenario).link_config()
    for kind in ("state", "sensors", "task"):  # a robot's Wi-Fi carries these
        assert (link.spec(kind).delay_ms, link.spec(kind).loss) == (50, 0.1)
    assert link.command.clean and t.scenario["controller"]["gain_orbit"] == 0.35
    one = ex.sweep_trials("link", ["off", "wifi-lab"], ["torus"], ["n_min"], trials=1)
    assert [t.id for t in one] == [
        t.id for t in ex.grid_trials({"link": ["off", "wifi-lab"]}, ["torus"], ["n_min"], 1)
    ]
    with pytest.raises(ValueError, match=r"link\.state\.lag"):
        ex.grid_trials({"link.state.lag": [1]}, ["torus"], ["n_min"], 1)
    with pytest.raises(ValueError, match="only the link table"):
        ex.grid_trials({"controller.gain_orbit": [1]}, ["torus"], ["n_min"], 1)
