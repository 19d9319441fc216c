"""The protocol's figures, drawn from its raw results only: coverage and V100 against the
channels per group (every case, both scenarios) and Fig. 9 (a)-(c) redrawn from the kept
plans (the first seed). The single-channel scenarios are derived again for the drawing."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from ribbonplan.evaluation.baseline import write_single_channel_scenario
from ribbonplan.io.plan import plan_from_dict
from ribbonplan.io.scenario import load_scenario
from ribbonplan.problem import Problem

from . import protocol_view as view
from .constants import EPS_HEADLINE, PAPER_COVERAGE, PROTOCOL_FIGURE_CHANNELS
from .figures import Panel, save_figure, scenario, write_panels
from .text import percent

#: Colour and marker (with its size, points) of each method, line style of each order.
COLOURS = {"ribbons": "tab:blue", "ribbonplan": "tab:orange", "garg": "tab:purple"}
MARKERS = {"ribbons": ("o", 9), "ribbonplan": ("s", 6), "garg": ("^", 6)}
STYLES = {None: "-", "farthest": "--", "nearest": ":"}
#: Horizontal offsets (channels) of the cases' points, so that coinciding lines stay visible.
DODGE = 0.06


def counts_plot(raw: dict[str, Any], folder: Path) -> Path:
    """Dwell segments reached, coverage at the headline radius and V100 against the channels per
    group, one line per case, a column per scenario (the median over seeds; no point where the
    group does not fit). The cases' points are offset by a few hundredths of a channel, so that
    lines with equal values (the ribbons and the single channels with ribbonplan's RRT, often)
    lie side by side; the paper's single-channel coverage is a grey line."""
    scenarios = raw["scenarios"]
    figure = Figure(figsize=(6 * len(scenarios), 12.6))
    for column, name in enumerate(scenarios):
        grouped = view.by_case(raw, name)
        rows = (
            ("dwell segments reached, %", view.reached_fraction),
            (f"coverage at {EPS_HEADLINE:g} mm, %", view.coverage_at),
            ("V100 at the prescription, %", view.dose_value("V100")),
        )
        for row, (label, value) in enumerate(rows):
            axes = figure.add_subplot(len(rows), len(scenarios), row * len(scenarios) + column + 1)
            for index, (case, records) in enumerate(grouped.items()):
                counts = sorted(records)
                fitting = [[r for r in records[c] if r["fits"]] for c in counts]
                values = [100 * view.medians(entries, value) for entries in fitting]
                shift = DODGE * (index - (len(grouped) - 1) / 2)
                marker, size = MARKERS[case[0]]
                axes.plot(
                    [c + shift for c in counts],
                    values,
                    STYLES[case[1]],
                    marker=marker,
                    markersize=size,
                    color=COLOURS[case[0]],
                    label=view.case_label(case),
                )
            if value is view.coverage_at:
                paper = f"the paper's single channels at {EPS_HEADLINE:g} mm"
                axes.axhline(100 * PAPER_COVERAGE["single"], color="grey", lw=0.8, label=paper)
            axes.set_title(f"{name}: {label}", fontsize=10)
            axes.set_xlabel("channels per dwell group")
            axes.grid(True, alpha=0.3)
    named = {}  # every line once, by its label, the paper's line too
    for axes in figure.axes:
        named.update(zip(*reversed(axes.get_legend_handles_labels()), strict=True))
    figure.legend(
        list(named.values()), list(named), loc="lower center", ncol=3, fontsize=8, frameon=False
    )
    figure.tight_layout(rect=(0, 0.05, 1, 1))
    return save_figure(figure, folder / "protocol-counts.png")


def derived(record: dict[str, Any]) -> Problem:
    """The scenario a record's plan belongs to (for a baseline, derived again)."""
    problem = scenario(record["scenario"], record["channels"])
    if record["method"] == "ribbons":
        return problem
    with tempfile.TemporaryDirectory(prefix="ribbonplan-protocol-") as folder:
        return load_scenario(
            write_single_channel_scenario(problem, folder, method=record["method"])
        )


def panel(record: dict[str, Any]) -> Panel:
    """A record's plan, titled with its case, dwell segments reached and coverage."""
    case = (record["method"], record["order"])
    return Panel(
        derived(record),
        plan_from_dict(record["plan"]),
        f"{view.case_label(case)}\n{record['reached']}/{record['segments']} dwell segments, "
        f"coverage at {EPS_HEADLINE:g} mm {percent(view.coverage_at(record))}\n"
        f"{'verified' if record['verified'] else 'INVALID'}",
    )


def fig9(raw: dict[str, Any], folder: Path) -> list[Path]:
    """Fig. 9 (a)-(c) redrawn, per scenario and kept channel count: every case with a plan
    (the first seed)."""
    paths = []
    first = min(raw["settings"]["seeds"])
    for name in raw["scenarios"]:
        for channels in PROTOCOL_FIGURE_CHANNELS:
            kept = [
                r
                for r in raw["runs"]
                if r["scenario"] == name
                and r["seed"] == first
                and r["channels"] == channels
                and "plan" in r
            ]
            if not kept:
                continue
            kept.sort(key=lambda r: view.CASES.index((r["method"], r["order"])))
            title = f"Fig. 9 redrawn: {name}, {channels} channels per dwell group, seed {first}"
            path = folder / f"fig9-protocol-{name}-{channels}.png"
            paths.append(write_panels(path, [panel(r) for r in kept], title, columns=3))
    return paths
