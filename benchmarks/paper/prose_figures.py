"""The report's section on Figs. 5, 6, 7: RRT versus optimized ribbons, from the raw results
(its words in ``templates/figures.md``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ribbonplan.status import OPTIMIZED

from . import figures
from .aggregate import (
    Run,
    Totals,
    both_ok,
    fig7_worse,
    maximum,
    median,
    runs_of,
    sequential_gap,
)
from .constants import ZERO
from .text import figure_link, fill, range_text, run_note, seconds, seed_text, table, yes

PIPELINE_HEADER = (
    "seed",
    "RRT solved + verified",
    "RRT s",
    "RRT objective / curvature / torsion",
    "optimizer status",
    "optimized + verified",
    "optimizer s",
    "optimized objective / curvature / torsion",
)


def section_figures(results: dict[str, dict[str, Any]], out: Path) -> str | None:
    """Figs. 5-7: RRT versus optimized ribbons, straight initialisation, the two modes."""
    raws = [results[name] for name in ("fig5", "fig6", "fig7") if name in results]
    if not raws:
        return None
    parts = [fill("figures", "section", limit=f"{raws[0]['settings']['time_limit']:g}")]
    for name, write in (("fig5", fig5), ("fig6", fig6), ("fig7", fig7)):
        if name in results:
            parts += write(results[name], out)
    return "\n\n".join(parts)


def pipeline_rows(runs: Sequence[Run], mode: str) -> list[list[str]]:
    """Table rows, one per seed: RRT and optimized objective and totals, times, verdicts."""
    rows = []
    for run in runs:
        result = run.opt(mode)
        rows.append(
            [
                str(run.seed),
                yes(run.rrt_ok),
                seconds(run.rrt_time),
                run.rrt_totals.text(),
                result.status if result else "-",
                yes(run.opt_ok(mode)),
                seconds(result.time) if result else "-",
                result.totals.text() if result else "-",
            ]
        )
    return rows


def pipeline_table(raw: dict[str, Any]) -> list[str]:
    """The per-seed table of an experiment and the line under it."""
    return [
        table(PIPELINE_HEADER, pipeline_rows(runs_of(raw["runs"]), "simultaneous")),
        run_note(raw, seed_text(raw["settings"]["seeds"])),
    ]


def fig5(raw: dict[str, Any], out: Path) -> list[str]:
    """Fig. 5, no-obstacle: the optimized ribbon should be straight."""
    runs = runs_of(raw["runs"])
    parts = [fill("figures", "fig5-heading", scenario=raw["scenario"]), *pipeline_table(raw)]
    path = figures.fig5(raw, out / "figures")
    if path is not None:
        parts.append(figure_link(out, path, "figures", "fig5-figure"))
    straight = [r for r in runs if r.opt_ok() and r.opt().totals.is_zero()]
    objectives = [r.rrt_totals.objective for r in runs if r.rrt_ok]
    paper = fill(
        "figures",
        "fig5-paper",
        zero=f"{ZERO:g}",
        straight=len(straight),
        seeds=len(runs),
        optimized=sum(r.opt_ok() for r in runs),
        objectives=range_text(objectives),
        scenario=raw["scenario"],
    )
    return [*parts, paper]


def straight_table(raw: dict[str, Any]) -> list[str]:
    """Fig. 6b: the optimizer from straight lines, one row, and the line under it."""
    straight = raw["straight"]
    header = (
        "Fig. 6b: optimizer from straight lines (no RRT, no seed)",
        "status",
        "verified",
        "objective / curvature / torsion",
        "optimizer s",
        "rules broken",
    )
    row = [
        raw["scenario"],
        straight["status"],
        yes(straight["verified"]),
        Totals.of(straight).text(),
        seconds(straight["time"]),
        ", ".join(straight["rules"]) or "none",
    ]
    return [table(header, [row]), run_note(raw, fill("figures", "straight-seeds"))]


def fig6(raw: dict[str, Any], out: Path) -> list[str]:
    """Fig. 6, two-walls: RRT, straight initialisation alone, RRT + optimization."""
    runs, straight = runs_of(raw["runs"]), raw["straight"]
    parts = [fill("figures", "fig6-heading", scenario=raw["scenario"]), *pipeline_table(raw)]
    parts += straight_table(raw)
    path = figures.fig6(raw, out / "figures")
    parts.append(figure_link(out, path, "figures", "fig6-figure"))
    parts.append(fig6_discussion(runs, straight))
    return parts


def fig6_discussion(runs: Sequence[Run], straight: dict[str, Any]) -> str:
    """The Fig. 6 comparison with the paper, from the numbers."""
    ok = [r for r in runs if r.opt_ok()]
    untwisted = [r for r in ok if r.opt().totals.torsion < ZERO]
    valid, rules = straight["verified"], straight["rules"]
    found = valid and straight["status"] == OPTIMIZED
    return fill(
        "figures",
        "fig6-paper",
        found=fill("figures", "fig6-found" if found else "fig6-not-found"),
        status=straight["status"],
        passes="passes" if valid else "fails",
        rules=f" ({', '.join(rules)})" if rules else "",
        verified=len(ok),
        seeds=len(runs),
        zero=f"{ZERO:g}",
        untwisted=len(untwisted),
        torsion=f"{maximum([r.opt().totals.torsion for r in ok]):.4f}",
        optimized=range_text([r.opt().objective for r in ok], 4),
        rrt=range_text([r.rrt_totals.objective for r in ok]),
    )


FIG7_HEADER = (
    "seed",
    "RRT solved + verified",
    "RRT objective / curvature / torsion",
    "sequential: status, verified, s",
    "sequential objective / curvature / torsion",
    "simultaneous: status, verified, s",
    "simultaneous objective / curvature / torsion",
)


def fig7(raw: dict[str, Any], out: Path) -> list[str]:
    """Fig. 7, multi-ribbon: sequential versus simultaneous optimization."""
    runs = runs_of(raw["runs"])
    parts = [
        fill("figures", "fig7-heading", scenario=raw["scenario"]),
        table(FIG7_HEADER, [fig7_row(run) for run in runs]),
        run_note(raw, seed_text(raw["settings"]["seeds"])),
    ]
    path = figures.fig7(raw, out / "figures")
    if path is not None:
        parts.append(figure_link(out, path, "figures", "fig7-figure"))
    parts.append(fig7_discussion(raw, runs, fig7_worse(runs)))
    return parts


def fig7_row(run: Run) -> list[str]:
    """One seed's row of the Fig. 7 table."""
    cells = [str(run.seed), yes(run.rrt_ok), run.rrt_totals.text()]
    for mode in ("sequential", "simultaneous"):
        result = run.opt(mode)
        if result is None:
            cells += ["-", "-"]
            continue
        verdict = "verified" if result.verified else "INVALID"
        cells += [f"{result.status}, {verdict}, {seconds(result.time)}", result.totals.text()]
    return cells


def fig7_discussion(raw: dict[str, Any], runs: Sequence[Run], worse: Sequence[Run]) -> str:
    """The Fig. 7 comparison with the paper, from the numbers."""
    ok = [r for r in runs if both_ok(r)]
    modes = ("simultaneous", "sequential")
    zero = {m: sum(r.opt(m).totals.is_zero() for r in ok) for m in modes}
    gaps = [
        fill("figures", "fig7-gap", seed=r.seed, gap=f"{sequential_gap(r):+.4f}") for r in worse
    ]
    times = {m: median([r.opt(m).time for r in ok]) for m in modes}
    return fill(
        "figures",
        "fig7-paper",
        ok=len(ok),
        seeds=len(runs),
        simultaneous_zero=zero["simultaneous"],
        sequential_zero=zero["sequential"],
        worse=len(worse),
        gaps=", ".join(gaps) or "none",
        better=sum(sequential_gap(r) < -ZERO for r in ok),
        verdict=fill("figures", fig7_verdict(len(worse), len(ok))),
        scenario=raw["scenario"],
        simultaneous_time=seconds(times["simultaneous"]),
        sequential_time=seconds(times["sequential"]),
    )


def fig7_verdict(worse: int, ok: int) -> str:
    """The template saying whether the paper's Fig. 7 effect shows."""
    if worse == 0:
        return "fig7-effect-none"
    if worse == ok:
        return "fig7-effect-all"
    return "fig7-effect-some"
