"""Every results table in the docs is what its results file says, and the numbers the text cites
come from one."""

import ast
import json
import re
import shutil
from pathlib import Path

import pytest

from swarm.experiment.tables import doc_table_blocks, refresh_doc_tables

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_results_table_matches_its_results_file(doc):
    text = doc.read_text()
    assert refresh_doc_tables(text, ROOT) == text, (
        f"{doc.name}: a results table differs from its file; "
        "run `swarm experiment report --doc` on it and read what changed"
    )


def test_results_md_carries_the_headline_on_a_sealed_block_and_the_rest_on_tuning():
    from swarm.experiment.ledger import SEED_BLOCKS

    blocks = doc_table_blocks((ROOT / "docs" / "RESULTS.md").read_text())
    kinds = {kind for kind, _ in blocks}
    assert {"summary", "table2", "table3", "ablation"} <= kinds
    for kind, path in blocks:
        folder = ROOT / path if kind == "summary" else (ROOT / path).parent
        for batches in sorted(folder.rglob("batches.jsonl")):
            used = {json.loads(b).get("seeds") for b in batches.read_text().splitlines()}
            purposes = {SEED_BLOCKS[u].purpose for u in used}
            rows = [json.loads(line) for line in batches.with_name("results.jsonl").open()]
            if "headline-" in path:  # the headline: every table from a sealed evaluation block
                assert purposes == {"evaluation"}, (path, used)
                assert all(r["provenance"]["dirty"] is False for r in rows), path
            else:  # the ablation and every first look: tuning seeds only
                assert purposes == {"tuning"}, (path, used)
            assert all(r.get("supervisor_pose_source") == "tracker" for r in rows), path


def test_a_changed_number_is_caught(tmp_path):
    """The check is not vacuous: one digit changed in a table is a mismatch."""
    doc = ROOT / "docs" / "RESULTS.md"
    blocks = doc_table_blocks(doc.read_text())
    kind, path = next(b for b in blocks if b[0] not in ("summary", "sweeps"))
    (tmp_path / Path(path).parent).mkdir(parents=True)
    shutil.copy(ROOT / path, tmp_path / path)
    text = refresh_doc_tables(f"<!-- results: {kind} {path} -->\n<!-- /results -->\n", tmp_path)
    assert refresh_doc_tables(text, tmp_path) == text
    i = next(i for i, ch in enumerate(text) if ch.isdigit() and text[i - 1] == " ")
    forged = text[:i] + str((int(text[i]) + 1) % 10) + text[i + 1 :]
    assert refresh_doc_tables(forged, tmp_path) != forged


def test_unknown_tables_and_missing_files_are_named(tmp_path):
    with pytest.raises(ValueError, match="unknown results table 'table9'"):
        refresh_doc_tables("<!-- results: table9 x.jsonl -->\n<!-- /results -->", tmp_path)
    with pytest.raises(ValueError, match=r"table2 none\.jsonl: no results file"):
        refresh_doc_tables("<!-- results: table2 none.jsonl -->\n<!-- /results -->", tmp_path)


def test_every_table_in_results_md_is_made_from_a_results_file():
    """No hand-copied table: every Markdown table row lies inside a results block."""
    inside = False
    for number, line in enumerate((ROOT / "docs" / "RESULTS.md").read_text().splitlines(), 1):
        if line.startswith("<!-- results: "):
            inside = True
        elif line.startswith("<!-- /results -->"):
            inside = False
        elif line.startswith("|"):
            assert inside, f"docs/RESULTS.md:{number}: a table outside a results block"


def _prose(text: str) -> str:
    """RESULTS.md without its results blocks, fenced code, code spans and the section of
    definitions ("How a trial is run and judged", whose numbers are the code's constants)."""
    text = re.sub(r"<!-- results: .*?<!-- /results -->", "", text, flags=re.DOTALL)
    text = re.sub(r"```.*?```", "", text, flags=re.DOTALL)
    text = re.sub(r"`[^`]*`", "", text)
    return re.sub(r"\n## How a trial is run and judged\n.*?(?=\n## )", "\n", text, flags=re.DOTALL)


MEASURED = re.compile(r"(?<![\w.])(\d+/\d+|\d+\.\d+|\d+ ?%)(?![\w/])")


def test_every_number_the_text_cites_is_in_a_table():
    """The prose of RESULTS.md cites measured numbers (a count k/n, a decimal, a percentage)
    only as the page's tables, each made from its results file, give them."""
    text = (ROOT / "docs" / "RESULTS.md").read_text()
    tables = "\n".join(line for line in text.splitlines() if line.startswith("|"))
    for number in MEASURED.findall(_prose(text)):
        assert number in tables or number.replace(" ", "") in tables.replace(" ", ""), (
            f"docs/RESULTS.md cites {number}, which no table holds"
        )


def test_a_cited_number_no_table_holds_is_caught():
    text = (ROOT / "docs" / "RESULTS.md").read_text()
    forged = text.replace("## Decision log\n", "## Decision log\n\nThe error was 0.14321 m.\n")
    assert "0.14321" in MEASURED.findall(_prose(forged))
    tables = "\n".join(line for line in text.splitlines() if line.startswith("|"))
    assert "0.14321" not in tables


def _layout_table() -> str:
    text = (ROOT / "README.md").read_text()
    return text[text.index("## Layout") : text.index("\n## ", text.index("## Layout") + 3)]


def test_the_readmes_layout_table_matches_the_tree():
    """Every module the table names exists, and every module of swarm/ is named in it (by path
    or by its package's row, as `name.py`)."""
    table = _layout_table()
    named = r"`((?:swarm|dashboard|tests|benchmarks|deploy|examples)/[^`]*)`"
    for path in re.findall(named, table):
        assert (ROOT / path).exists(), f"README's layout names {path}, which does not exist"
    for module in sorted((ROOT / "swarm").rglob("*.py")):
        rel = module.relative_to(ROOT)
        if module.name in ("__init__.py", "__main__.py"):
            continue
        row = next((r for r in table.splitlines() if f"`{rel.parent}/`" in r), "")
        assert f"`{rel}`" in table or f"`{module.name}`" in row, f"{rel} is not in README's layout"


def test_nothing_refers_to_a_file_outside_the_repository():
    shared = "shared"  # spelled apart, so this test does not find itself
    outside = re.compile("|".join((rf"\.\./{shared}", f"{shared}/reference", f"{shared}/hooks")))
    for path in [*ROOT.glob("*.md"), *(ROOT / "docs").glob("*.md")]:
        assert not outside.search(path.read_text()), path
    for folder in ("swarm", "dashboard", "tests", "benchmarks", "scripts", "deploy", "examples"):
        for path in (ROOT / folder).rglob("*"):
            if path.is_file() and path.suffix in (".py", ".toml", ".sh", ".json5", ".md", ".yaml"):
                assert not outside.search(path.read_text()), path.relative_to(ROOT)


def test_the_start_up_table_is_its_benchmark_file():
    medians = json.loads((ROOT / "docs/results/startup-2026-12-15.json").read_text())["medians"]
    text = (ROOT / "docs" / "PERFORMANCE.md").read_text()
    for label, name in (("the layout by concern", "this checkout"), ("0c86420", "0c86420")):
        m = medians[name]
        scipy = "yes" if m["scipy"] else "no"
        row = f"| {label} | {m['imports_ms']:.0f} | {m['peak_rss_mb']:.1f} | {scipy} |"
        assert row in text, row
    saved = medians["0c86420"]["peak_rss_mb"] - medians["this checkout"]["peak_rss_mb"]
    assert f"with {saved:.0f} MB less" in text


def test_the_lease_table_is_its_measurement_file():
    measured = json.loads((ROOT / "docs/results/lease-2026-12-15.json").read_text())
    text = (ROOT / "docs" / "DEPLOYMENT.md").read_text()
    assert f"| {measured['10000']['median_s']:.2f} s |" in text
    assert f"| {measured['1500']['median_s']:.2f} s |" in text


def test_every_package_says_what_its_modules_are():
    """Each package's `__init__` docstring names every module it holds (as `name` or
    `name.py`), so a package's map cannot fall behind its files."""
    for init in sorted([*(ROOT / "swarm").rglob("__init__.py"), ROOT / "dashboard/__init__.py"]):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        for module in sorted(init.parent.glob("*.py")):
            if module.name in ("__init__.py", "__main__.py"):
                continue
            stem = module.stem
            named = f"`{stem}`" in doc or f"`{stem}.py`" in doc or f".{stem}." in doc
            assert named, f"{init.relative_to(ROOT)} does not say what {module.name} is"


@pytest.mark.parametrize(
    "package",
    ["swarm.control", "swarm.scenario", "swarm.run", "swarm.experiment"],
)
def test_each_public_face_gives_every_name_it_lists(package):
    """What a user imports from a package's face is there (the lazy faces import on demand)."""
    import importlib

    face = importlib.import_module(package)
    for name in face.__all__:
        assert getattr(face, name) is not None, f"{package}.{name}"
    with pytest.raises(AttributeError):
        face.no_such_name  # noqa: B018
