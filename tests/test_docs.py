"""docs/ says what the software does: pages, reports and pictures, not the studies' inputs."""

import json
import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_docs_hold_no_generated_scenario_files():
    """A study's scenario files are drawn again on demand (`study montecarlo --draw-only`)."""
    assert sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.toml")) == []
    assert not list(DOCS.rglob("runs.json"))


DATE = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")
COMMIT = re.compile(r"\b(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b")


def test_docs_say_what_the_software_does_now():
    """Dated runs and commit hashes belong to the issue notes, not to the pages that say what
    the software does."""
    pages = [DOCS.parent / "README.md", *DOCS.rglob("*.md")]
    dated = [f"{p.relative_to(DOCS.parent)}:{n}: {line.strip()[:80]}" for p in pages
             for n, line in enumerate(p.read_text().splitlines(), 1) if DATE.search(line) or COMMIT.search(line)]
    assert not dated, dated


@pytest.mark.parametrize("page, figures", [("speed.md", "bench.json"), ("studies.md", "bench-cluster.json")])
def test_a_page_shows_the_benchmark_run_it_names(page, figures):
    """A page's tables are those `sonarnav bench --table docs/FIGURES` writes."""
    from sonarnav.tools.evaluation import benchtable

    report = json.loads((DOCS / figures).read_text())
    assert benchtable.written(DOCS / page) == benchtable.table(report)
