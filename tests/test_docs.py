"""docs/ says what the software does: pages, reports and pictures, not the studies' inputs."""

from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_docs_hold_no_generated_scenario_files():
    """A study's scenario files are drawn again on demand (`study montecarlo --draw-only`)."""
    assert sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.toml")) == []
    assert not list(DOCS.rglob("runs.json"))
