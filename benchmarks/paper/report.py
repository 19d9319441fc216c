"""``results.md`` and its figures, made from the raw results only.

:func:`write_report` reads every experiment's raw results found in a folder, draws the
figures into ``OUT/figures`` and writes ``OUT/results.md``: a header, then one section per
group of experiments (:data:`.constants.SECTIONS`) whose results are there. The header's
words are in ``templates/report.md``, each section's in ``templates/<section>.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from ribbonplan.io.files import write_atomically

from .constants import SECTIONS
from .prose_clinic import section_clinic
from .prose_design import section_design
from .prose_figures import section_figures
from .prose_implant import section_coverage, section_table1
from .prose_passages import section_homotopy, section_narrow
from .prose_protocol import section_protocol
from .text import fill, minutes, ran_in, run_key, seed_text, stamp

#: Each section's writer: ``(results by experiment, OUT) -> markdown``, ``None`` if its
#: results are missing.
WRITERS: dict[str, Callable[[dict[str, dict[str, Any]], Path], str | None]] = {
    "figures": section_figures,
    "table1": section_table1,
    "coverage": section_coverage,
    "narrow": section_narrow,
    "homotopy": section_homotopy,
    "protocol": section_protocol,
    "clinic": section_clinic,
    "design": section_design,
}
#: Where the raw results are by default, as the report names them.
DEFAULT_RESULTS = "docs/results"


def run_lines(results: dict[str, dict[str, Any]], keys: list[str]) -> list[str]:
    """The header's lines on the runs the results came from."""
    runs: dict[tuple, list[str]] = {}
    for name, raw in results.items():
        runs.setdefault(run_key(raw), []).append(name)
    if len(runs) == 1:
        missing = "" if len(keys) == len(SECTIONS) else " " + fill("report", "others-not-run")
        first = next(iter(results.values()))
        return [
            fill(
                "report",
                "one-run",
                sections=", ".join(keys),
                minutes=f"{minutes(list(results.values())):.1f}",
                missing=missing,
                stamp=stamp(first["run"]),
            )
        ]
    lines = [fill("report", "several-runs")]
    for names in runs.values():
        raws = [results[name] for name in names]
        lines.append(
            fill(
                "report",
                "run",
                experiments=", ".join(names),
                minutes=f"{minutes(raws):.1f}",
                stamp=stamp(raws[0]["run"]),
            )
        )
    return lines


def seeds_line(results: dict[str, dict[str, Any]]) -> str:
    """The header's line on the seeds and the RRT's time limit (every distinct value, when
    the results come from several runs)."""

    def distinct(names: tuple[str, ...], key) -> list[str]:
        values = [key(results[n]) for n in names if n in results]
        return list(dict.fromkeys(values))

    def seeds(raw: dict[str, Any]) -> str:
        return seed_text(raw["settings"]["seeds"])

    main = distinct(("fig5", "fig6", "fig7", "table1", "baseline"), seeds)
    limit = distinct(("narrow", "homotopy"), seeds)
    parts = [fill("report", "seeds-main", seeds=" / ".join(main))] if main else []
    parts += [fill("report", "seeds-limit", seeds=" / ".join(limit))] if limit else []
    timed = tuple(name for name in results if results[name]["settings"]["time_limit"] is not None)
    limits = distinct(timed, lambda raw: f"{raw['settings']['time_limit']:g}")
    return fill("report", "seeds", seeds="; ".join(parts), limits=" / ".join(limits))


def header(results: dict[str, dict[str, Any]], keys: list[str]) -> str:
    """The report's title and run header."""
    return fill(
        "report",
        "header",
        results=DEFAULT_RESULTS,
        runs="\n".join(run_lines(results, keys)),
        seeds=seeds_line(results),
    )


def marked(key: str, text: str) -> str:
    """A section between markers."""
    return f"<!-- section {key} -->\n{text}\n<!-- end {key} -->"


def report_text(results: dict[str, dict[str, Any]], out: Path) -> str:
    """The whole report (drawing the figures into ``out/figures``)."""
    blocks, keys = [], []
    for key, writer in WRITERS.items():
        text = writer(results, out)
        if text is None:
            continue
        raws = [results[name] for name in SECTIONS[key] if name in results]
        blocks.append(marked(key, f"{text}\n\n{ran_in(raws)}"))
        keys.append(key)
    return "\n\n".join([header(results, keys), *blocks]) + "\n"


def write_report(results: dict[str, dict[str, Any]], out: Path) -> Path:
    """Draw the figures and write ``out/results.md`` from the raw results; returns its path.

    Raises:
        ValueError: there are no results.
    """
    if not results:
        raise ValueError("no raw results to write a report from")
    text = report_text(results, out)
    path = out / "results.md"
    out.mkdir(parents=True, exist_ok=True)
    return write_atomically(path, lambda temporary: temporary.write_text(text, encoding="utf-8"))
