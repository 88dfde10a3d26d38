"""The headline protocol: the seed ledger seals an evaluation block to the code that opened it,
refuses a batch from a dirty tree, and finds a reused block in a results tree."""

import itertools
import json

import pytest

from swarm.experiment import ledger
from swarm.experiment.ledger import SealedBlockError, check_batch, violations

CODE_A, CODE_B = "a" * 40, "b" * 40
CLEAN_A = {"commit": "1" * 40, "code": CODE_A, "dirty": False, "changed": []}
CLEAN_B = {"commit": "2" * 40, "code": CODE_B, "dirty": False, "changed": []}


def test_a_fresh_evaluation_block_opens_for_clean_code_and_stays_with_it():
    check_batch("evaluation-3", CLEAN_A, [])  # fresh: opens
    opened = [{"block": "evaluation-3", "code": CODE_A, "commit": "1" * 40, "date": "d"}]
    check_batch("evaluation-3", CLEAN_A, opened)  # the same code: the headline's other tables
    with pytest.raises(SealedBlockError, match="opened at commit 111111111"):
        check_batch("evaluation-3", CLEAN_B, opened)
    check_batch("tuning", CLEAN_B, opened)  # a tuning block takes any batch


def test_a_dirty_or_unknown_tree_cannot_run_on_an_evaluation_block():
    dirty = {**CLEAN_A, "dirty": True, "changed": ["swarm/control/fields.py"]}
    with pytest.raises(SealedBlockError, match=r"dirty tree \(swarm/control/fields.py\)"):
        check_batch("evaluation-3", dirty, [])
    with pytest.raises(SealedBlockError, match="needs a git checkout"):
        check_batch("evaluation-3", {"commit": "", "code": "", "dirty": None}, [])
    check_batch("tuning", dirty, [])


def _tree(tmp_path, entries, batches):
    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / ledger.LEDGER_NAME).write_text("".join(json.dumps(e) + "\n" for e in entries))
    for folder, prov, seeds in batches:
        (tmp_path / folder).mkdir(parents=True, exist_ok=True)
        with (tmp_path / folder / "batches.jsonl").open("a") as f:
            f.write(json.dumps({"seeds": "evaluation-3", "provenance": prov}) + "\n")
        with (tmp_path / folder / "results.jsonl").open("a") as f:
            for seed in seeds:
                f.write(json.dumps({"id": f"t{seed}", "seed": seed, "provenance": prov}) + "\n")
    return tmp_path


def _entry(folder, prov):
    return {"block": "evaluation-3", "folder": folder, **prov}


def test_a_headline_on_one_code_passes_and_a_reused_block_is_found(tmp_path):
    base = ledger.seed_base("evaluation-3")
    good = _tree(
        tmp_path / "good",
        [_entry("h/table2", CLEAN_A), _entry("h/table3", CLEAN_A)],
        [("h/table2", CLEAN_A, [base + 5000]), ("h/table3", CLEAN_A, [base])],
    )
    assert violations(good) == []
    reused = _tree(
        tmp_path / "reused",
        [_entry("h/table2", CLEAN_A), _entry("later/table2", CLEAN_B)],
        [("h/table2", CLEAN_A, [base + 5000]), ("later/table2", CLEAN_B, [base + 5000])],
    )
    found = violations(reused)
    assert any("reused by other code" in p for p in found), found
    assert any(p.startswith("later/table2: a batch on evaluation block") for p in found), found


def test_a_batch_or_row_the_ledger_does_not_know_is_found(tmp_path):
    base = ledger.seed_base("evaluation-3")
    unrecorded = _tree(tmp_path, [_entry("h/table2", CLEAN_A)], [("x", CLEAN_A, [base + 1])])
    assert any(
        "x: a batch on evaluation block evaluation-3 not in the ledger" in p
        for p in violations(unrecorded)
    )
    forged = tmp_path / "h" / "table2"
    forged.mkdir(parents=True)
    (forged / "batches.jsonl").write_text(
        json.dumps({"seeds": "evaluation-3", "provenance": CLEAN_A}) + "\n"
    )
    (forged / "results.jsonl").write_text(
        json.dumps({"id": "t", "seed": base + 7, "provenance": CLEAN_B}) + "\n"
    )
    assert any("trial t on evaluation-3 not its code's" in p for p in violations(tmp_path))


def test_the_ledger_is_the_nearest_one_above_a_batch(tmp_path):
    (tmp_path / ledger.LEDGER_NAME).write_text("")
    assert ledger.ledger_path(tmp_path / "a" / "b") == tmp_path / ledger.LEDGER_NAME
    other = tmp_path / "elsewhere"
    other.mkdir()
    assert ledger.ledger_path(other / "x").parent in (other, tmp_path)


def test_every_seed_block_is_a_disjoint_range():
    blocks = sorted(ledger.SEED_BLOCKS.values(), key=lambda b: b.base)
    for a, b in itertools.pairwise(blocks):
        assert a.base + ledger.BLOCK_SPAN <= b.base, (a.name, b.name)
    assert ledger.block_of_seed(ledger.seed_base("evaluation-3") + 20_012).name == "evaluation-3"


def test_a_block_the_repository_sealed_stays_sealed_for_results_written_elsewhere(tmp_path):
    """Results going to a folder with a ledger of its own: the checkout's ledger still counts."""
    repo = tmp_path / "repo"
    (repo / "docs" / "results").mkdir(parents=True)
    opened = {"block": "evaluation-3", "code": CODE_A, "commit": "1" * 40, "date": "d"}
    (repo / "docs" / "results" / ledger.LEDGER_NAME).write_text(json.dumps(opened) + "\n")
    book = tmp_path / "elsewhere" / ledger.LEDGER_NAME
    entries = ledger.known_entries(book, repository=repo)
    assert entries == [opened]
    with pytest.raises(SealedBlockError, match="opened at commit"):
        check_batch("evaluation-3", CLEAN_B, entries)
