"""``docs/results.md`` is what ``python -m benchmarks.paper --from-results docs/results`` makes
of the raw results kept beside it, so every number in it comes from them."""

from __future__ import annotations

import re

from benchmarks.paper.rawfiles import ROOT, read_results
from benchmarks.paper.report import write_report

DOCS = ROOT / "docs"


def test_docs_results_is_remade_exactly_from_its_raw_results(tmp_path):
    written = write_report(read_results(DOCS / "results"), tmp_path)
    assert written.read_text("utf-8") == (DOCS / "results.md").read_text("utf-8")
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", written.read_text("utf-8"))
    assert linked and all((DOCS / path).is_file() for path in linked)
    assert all((tmp_path / path).is_file() for path in linked)
