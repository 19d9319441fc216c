"""``docs/results.md`` is what ``python -m benchmarks.paper --from-results docs/results`` makes
of the raw results kept beside it, so every number in it comes from them; its words come from
``benchmarks/paper/templates``."""

from __future__ import annotations

import re

import pytest

from benchmarks.paper import text as TEXT
from benchmarks.paper.constants import SECTIONS
from benchmarks.paper.rawfiles import ROOT, read_results
from benchmarks.paper.report import write_report

DOCS = ROOT / "docs"


def test_docs_results_is_remade_exactly_from_its_raw_results(tmp_path):
    written = write_report(read_results(DOCS / "results"), tmp_path)
    assert written.read_text("utf-8") == (DOCS / "results.md").read_text("utf-8")
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", written.read_text("utf-8"))
    assert linked and all((DOCS / path).is_file() for path in linked)
    assert all((tmp_path / path).is_file() for path in linked)


def test_every_template_is_filled_by_the_sections_code():
    """Each template of ``benchmarks/paper/templates`` is named, with its file's name, in the
    code of the report (no words left behind that nothing prints)."""
    code = {path: path.read_text("utf-8") for path in TEXT.TEMPLATES.parent.glob("*.py")}
    files = sorted(TEXT.TEMPLATES.glob("*.md"))
    assert {path.stem for path in files} >= {"report", *SECTIONS}
    for path in files:
        for name in TEXT.templates(path.stem):
            users = [f for f, text in code.items() if f'"{name}"' in text]
            assert any(f'"{path.stem}"' in code[f] for f in users), (path.name, name)


def test_fill_wants_every_placeholder_and_only_those():
    assert TEXT.fill("report", "ran-in", minutes="1.5") == "*This section ran in 1.5 min.*"
    with pytest.raises(ValueError, match=r"report/ran-in: no value for \['minutes'\]"):
        TEXT.fill("report", "ran-in")
    with pytest.raises(ValueError, match=r"no placeholder for \['seconds'\]"):
        TEXT.fill("report", "ran-in", minutes="1.5", seconds="90")
    with pytest.raises(TypeError, match=r"unformatted numbers \['minutes'\]"):
        TEXT.fill("report", "ran-in", minutes=1.5)
    with pytest.raises(KeyError):
        TEXT.fill("report", "no-such-template")


def test_a_template_file_names_each_template_once(tmp_path, monkeypatch):
    monkeypatch.setattr(TEXT, "TEMPLATES", tmp_path)
    TEXT.templates.cache_clear()
    try:
        (tmp_path / "twice.md").write_text(
            "A note.\n\n<!-- template a -->\nOne $x.\n\n<!-- template a -->\nTwo.\n", "utf-8"
        )
        with pytest.raises(ValueError, match="template a is given twice"):
            TEXT.templates("twice")
        (tmp_path / "dollar.md").write_text("<!-- template a -->\nCosts $ 5.\n", "utf-8")
        with pytest.raises(ValueError, match="template a has a \\$ that is no placeholder"):
            TEXT.templates("dollar")
        (tmp_path / "good.md").write_text(
            "A note.\n<!-- template a -->\n\n  - one $x\n\n<!-- template b -->\n$$1\n", "utf-8"
        )
        assert TEXT.fill("good", "a", x=2) == "  - one 2"
        assert TEXT.fill("good", "b") == "$1"
    finally:
        TEXT.templates.cache_clear()
