"""The report's figures, drawn from the raw results only (PNG, written atomically).

Each function takes an experiment's raw results and the figures' folder and returns the path
written (``None`` when there is nothing to draw). Plans are the kept ``ribbonplan/plan-1``
dictionaries; the scenarios are loaded by name (the single-channel one derived again).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from benchmarks.paper_table import PAPER_OPT, PAPER_RRT
from ribbonplan.evaluation.baseline import write_single_channel_scenario
from ribbonplan.exporters.picture import draw_plan
from ribbonplan.io.files import write_atomically
from ribbonplan.io.plan import plan_from_dict
from ribbonplan.io.scenario import load_scenario
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem

from . import aggregate as agg
from .constants import BASELINE_CHANNELS, EPS_CURVE, EPS_HEADLINE, ORDERS, PAPER_COVERAGE
from .text import percent, seed_text

#: Dots per inch of the figures.
DPI = 100
#: Seen along y, from the front: (elevation, azimuth) in degrees.
ALONG_Y = (4.0, -90.0)


def save_figure(figure: Figure, path: Path) -> Path:
    """Write ``figure`` as a PNG to ``path`` atomically (a failed run leaves the old one)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, lambda temporary: figure.savefig(temporary, dpi=DPI, format="png"))
    return path


@cache
def scenario(name: str, channels: int | None = None) -> Problem:
    """A built-in scenario (with ``channels`` per ribbon), loaded once."""
    return load_scenario(name) if channels is None else load_scenario(name, channels=channels)


def panel_title(label: str, totals: agg.Totals, ok: bool | None) -> str:
    """A panel's title: label, objective and totals, the verifier's verdict."""
    verdict = {True: "verified", False: "INVALID (fails the verifier)", None: ""}[ok]
    return (
        f"{label}\nobjective {totals.objective:.3f} rad², curvature {totals.curvature:.2f} rad,"
        f"\ntorsion {totals.torsion:.2f} rad; {verdict}"
    )


@dataclass(frozen=True)
class Panel:
    """One 3D panel of a figure: a plan of a problem, titled, seen from (elev, azim) deg."""

    problem: Problem
    plan: Plan
    title: str
    view: tuple[float, float] | None = None


def rrt_panel(problem: Problem, run: agg.Run, label: str, view=None) -> Panel:
    """The panel of a run's RRT plan."""
    title = panel_title(label, run.rrt_totals, run.rrt_verified)
    return Panel(problem, run.plan("rrt"), title, view)


def opt_panel(problem: Problem, run: agg.Run, mode: str, label: str, view=None) -> Panel:
    """The panel of a run's optimized plan in ``mode``."""
    result = run.opt(mode)
    return Panel(problem, run.plan(mode), panel_title(label, result.totals, result.verified), view)


def write_panels(path: Path, panels: Sequence[Panel], title: str, columns: int = 0) -> Path:
    """A figure of 3D panels (:func:`~ribbonplan.exporters.picture.draw_plan`) at ``path``."""
    columns = columns or len(panels)
    rows = math.ceil(len(panels) / columns)
    figure = Figure(figsize=(4.8 * columns, 5.0 * rows + 0.4))
    for i, panel in enumerate(panels):
        axes = figure.add_subplot(rows, columns, i + 1, projection="3d")
        draw_plan(axes, panel.problem, panel.plan, title=panel.title)
        if panel.view is not None:  # a view along an axis: no perspective distortion
            axes.view_init(*panel.view)
            axes.set_proj_type("ortho")
            axes.set_yticks([])  # seen along y: its ticks would pile up
            axes.set_ylabel("")
    figure.suptitle(title, fontsize=11, y=0.995)
    top = 1 - 0.95 / (5.0 * rows + 0.4)
    figure.subplots_adjust(left=0.02, right=0.98, bottom=0.06 / rows, top=top, hspace=0.3)
    return save_figure(figure, path)


# ----------------------------------------------------------------------- Figs. 5-7


def fig5(raw: dict[str, Any], folder: Path) -> Path | None:
    """Fig. 5, no-obstacle: the RRT ribbon and the optimized one."""
    problem, shown = scenario(raw["scenario"]), agg.shown_fig5(agg.runs_of(raw["runs"]))
    if not shown.modes:
        return None
    panels = [
        rrt_panel(problem, shown, "(a) RRT"),
        opt_panel(problem, shown, "simultaneous", "(b) RRT + optimization"),
    ]
    title = f"Fig. 5, {problem.name}, seed {shown.seed}"
    return write_panels(folder / "fig5-no-obstacle.png", panels, title)


def fig6(raw: dict[str, Any], folder: Path) -> Path:
    """Fig. 6, two-walls: RRT, the optimizer from a straight line, RRT + optimization."""
    problem, shown = scenario(raw["scenario"]), agg.shown_fig5(agg.runs_of(raw["runs"]))
    straight = raw["straight"]
    panels = [
        rrt_panel(problem, shown, f"(a) RRT, seed {shown.seed}", ALONG_Y),
        Panel(
            problem,
            plan_from_dict(straight["plan"]),
            panel_title(
                "(b) optimization from a straight line",
                agg.Totals.of(straight),
                straight["verified"],
            ),
            ALONG_Y,
        ),
    ]
    if shown.modes:
        panels.append(opt_panel(problem, shown, "simultaneous", "(c) RRT + optimization", ALONG_Y))
    title = f"Fig. 6, {problem.name}, seed {shown.seed} (seen along y)"
    return write_panels(folder / "fig6-two-walls.png", panels, title)


def fig7(raw: dict[str, Any], folder: Path) -> Path | None:
    """Fig. 7, multi-ribbon: RRT, sequential and simultaneous optimization."""
    runs = agg.runs_of(raw["runs"])
    problem, shown = scenario(raw["scenario"]), agg.shown_fig7(runs)
    if not shown.modes:
        return None
    panels = [rrt_panel(problem, shown, "(a) RRT")]
    panels += [
        opt_panel(problem, shown, mode, f"({letter}) {mode} optimization")
        for letter, mode in (("b", "sequential"), ("c", "simultaneous"))
    ]
    note = "a seed where sequential ends worse" if agg.fig7_worse(runs) else "no seed differs"
    title = f"Fig. 7, {problem.name}, seed {shown.seed} ({note})"
    return write_panels(folder / "fig7-multi-ribbon.png", panels, title)


# ------------------------------------------------------------------ Fig. 8, Table I


def table1_plot(raw: dict[str, Any], folder: Path) -> Path:
    """Times per channel count, ours and the paper's, on a log scale."""
    channels, rrt, opt = agg.table1_times(raw)
    figure = Figure(figsize=(7, 4.5))
    axes = figure.add_subplot()
    axes.plot(channels, rrt, "o-", color="tab:blue", label="RRT, ours (mean)")
    axes.plot(channels, opt, "s-", color="tab:orange", label="optimizer, ours (mean)")
    for paper, marker, colour, label in (
        (PAPER_RRT, "o--", "tab:blue", "RRT, paper"),
        (PAPER_OPT, "s--", "tab:orange", "optimizer, paper"),
    ):
        axes.plot(
            channels, [paper[c] for c in channels], marker, color=colour, alpha=0.5, label=label
        )
    axes.set_yscale("log")
    axes.set_xlabel("channels per ribbon")
    axes.set_ylabel("time, s (log scale)")
    title = f"Table I on {raw['scenario']}: {seed_text(raw['settings']['seeds'])}"
    axes.set_title(title, fontsize=10)
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    return save_figure(figure, folder / "table1-times.png")


def fig8(raw: dict[str, Any], folder: Path) -> Path | None:
    """Fig. 8: the RRT and optimized ribbons with the most channels, first optimized seed."""
    largest = agg.largest_count(raw)
    shown = agg.shown_ok(agg.runs_of(largest["runs"]))
    if shown is None:
        return None
    problem = scenario(raw["scenario"], largest["channels"])
    panels = [
        rrt_panel(problem, shown, "(a) RRT"),
        opt_panel(problem, shown, "simultaneous", "(b) RRT + optimization"),
    ]
    title = (
        f"Fig. 8, {raw['scenario']}, {largest['channels']} channels per ribbon, seed {shown.seed}"
    )
    return write_panels(folder / "fig8-implant.png", panels, title)


# ---------------------------------------------------------------- coverage, Fig. 9


def curves_coincide(cov: dict[str, Any], base: dict[str, Any]) -> bool:
    """Whether the first seed's single channels have the ribbons' coverage curve, for every
    channel count and order."""
    ribbons, single = agg.ribbons_by_channels(cov), agg.single_by_case(base)
    return all(
        agg.same_coverage(single[(c, o)][0]["coverage"], ribbons[c]["coverage"])
        for c in BASELINE_CHANNELS
        for o in ORDERS
    )


def coverage_plot(cov: dict[str, Any], base: dict[str, Any], folder: Path) -> Path:
    """The coverage curves: fraction against eps for the ribbons and the first seed's single
    channels."""
    ribbons, single = agg.ribbons_by_channels(cov), agg.single_by_case(base)
    figure = Figure(figsize=(8, 5))
    axes = figure.add_subplot()
    styles = {3: "-", 6: "--"}
    for channels in BASELINE_CHANNELS:
        entry = ribbons[channels]
        axes.plot(
            EPS_CURVE,
            100 * agg.curve(entry["coverage"]),
            styles[channels],
            color="tab:blue",
            lw=3,
            alpha=0.6,
            label=agg.ribbons_label(entry),
        )
        for order, colour, width in (("farthest", "tab:red", 1.8), ("nearest", "tab:green", 1.0)):
            first = single[(channels, order)][0]
            axes.plot(
                EPS_CURVE,
                100 * agg.curve(first["coverage"]),
                styles[channels],
                color=colour,
                lw=width,
                label=agg.single_label(first),
            )
    axes.axvline(EPS_HEADLINE, color="grey", lw=0.8)
    for kind, style, label in (
        ("ribbons", "b*", "paper: ribbons at 21 mm"),
        ("single", "r*", "paper: single channels (18) at 21 mm"),
    ):
        axes.plot([EPS_HEADLINE], [100 * PAPER_COVERAGE[kind]], style, ms=12, label=label)
    axes.set_xlabel("coverage radius eps, mm")
    axes.set_ylabel("tumour points covered, %")
    title = f"Coverage of the three tumours of {cov['scenario']} (Sec. VII-B)"
    if curves_coincide(cov, base):
        title += (
            "\nsingle channels reach every dwell segment: their curves coincide with the ribbons'"
        )
    axes.set_title(title, fontsize=10)
    axes.grid(True, alpha=0.3)
    axes.legend(fontsize=7, loc="lower right")
    figure.tight_layout()
    return save_figure(figure, folder / "coverage.png")


def measured_panel(problem: Problem, entry: dict[str, Any], label: str) -> Panel:
    """A panel of a coverage or baseline plan: solved, coverage at the headline radius and the
    verifier's verdict."""
    return Panel(
        problem,
        plan_from_dict(entry["plan"]),
        f"{label}\n{entry['solved']}/{entry['ribbons']} solved, coverage at {EPS_HEADLINE:g} mm "
        f"{percent(agg.fraction(entry['coverage'], EPS_HEADLINE))}\n"
        f"{'verified' if entry['verified'] else 'INVALID'}",
    )


def fig9(cov: dict[str, Any], base: dict[str, Any], folder: Path) -> Path:
    """Fig. 9 analogue: the ribbons and the single channels (three per group), both orders,
    first seed; the single-channel scenario is derived again from the scenario."""
    channels = BASELINE_CHANNELS[0]
    problem = scenario(cov["scenario"], channels)
    entry, single = agg.ribbons_by_channels(cov)[channels], agg.single_by_case(base)
    panels = [measured_panel(problem, entry, agg.ribbons_label(entry))]
    with tempfile.TemporaryDirectory(prefix="ribbonplan-baseline-") as temporary:
        margin = base["settings"]["margin"]
        derived = load_scenario(write_single_channel_scenario(problem, temporary, margin))
        for order in ORDERS:
            first = single[(channels, order)][0]
            panels.append(measured_panel(derived, first, agg.single_label(first)))
        title = f"Fig. 9: {channels} channels per dwell group, ribbons and single channels"
        return write_panels(folder / "fig9-single-channels.png", panels, title)


# --------------------------------------------------------------------- Figs. 10, 11


def fig10(raw: dict[str, Any], folder: Path) -> Path | None:
    """Fig. 10: the first successful seed through the narrow passage."""
    shown = agg.shown_ok(agg.runs_of(raw["runs"]))
    if shown is None:
        return None
    problem = scenario(raw["scenario"])
    panels = [
        rrt_panel(problem, shown, "(a) RRT", ALONG_Y),
        opt_panel(problem, shown, "simultaneous", "(b) RRT + optimization", ALONG_Y),
    ]
    title = f"Fig. 10, {problem.name}, seed {shown.seed} (first successful seed, seen along y)"
    return write_panels(folder / "fig10-narrow-passage.png", panels, title)


def fig11(raw: dict[str, Any], folder: Path) -> Path | None:
    """Fig. 11: the first seed ending on opposite sides and the first on the same side."""
    problem, view = scenario(raw["scenario"]), (0.0, -90.0)
    panels = []
    for kind, run in agg.shown_fig11(agg.runs_of(raw["runs"])).items():
        letter = {"opposite": "a", "same": "b"}[kind]
        panels += [
            rrt_panel(problem, run, f"({letter}) {kind} sides, seed {run.seed}: RRT", view),
            opt_panel(
                problem,
                run,
                "simultaneous",
                f"({letter}) {kind} sides, seed {run.seed}: optimized",
                view,
            ),
        ]
    if not panels:
        return None
    title = f"Fig. 11, {problem.name}: first seed of each outcome (seen along y)"
    return write_panels(folder / "fig11-homotopy.png", panels, title, columns=2)
