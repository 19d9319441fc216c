"""The tables and JSON the commands print: scenario summaries, plan summaries, verification
and export reports. Lengths in mm, angles in rad."""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

from rich.console import Console
from rich.table import Table

if TYPE_CHECKING:
    from ribbonplan.exporters import ExportReport
    from ribbonplan.plans import Plan
    from ribbonplan.problem import Problem
    from ribbonplan.verifier import VerificationReport

log = logging.getLogger("ribbonplan")

MAX_LISTED_VIOLATIONS = 50
MAX_LISTED_WALLS = 40


def describe_problem(problem: Problem) -> list[Table]:
    """Rich tables summarising a problem: geometry, limits and ribbons."""
    implant = problem.implant.mesh
    overview = Table(title=f"Scenario {problem.name}", show_header=False)
    overview.add_row("source", str(problem.source))
    overview.add_row("implant size", _vector(implant.extents) + " mm")
    overview.add_row("implant volume", f"{implant.volume / 1000:.2f} cm^3")
    entry = problem.entry
    extent = (
        f"radius {entry.radius:g}"
        if entry.kind == "disk"
        else (f"size {2 * entry.half_size[0]:g} x {2 * entry.half_size[1]:g}")
    )
    overview.add_row(
        "entry",
        f"{entry.kind} at {_vector(entry.center)}, normal "
        f"{_vector(entry.normal)}, {extent} mm, exit angle <= "
        f"{entry.max_exit_angle:.4f} rad",
    )
    for label, shapes in (("obstacles", problem.obstacles), ("tumours", problem.tumors)):
        overview.add_row(
            label,
            "; ".join(
                f"{shape.label}: {shape.mesh.volume / 1000:.2f} cm^3 "
                f"at {_vector(shape.mesh.centroid)}"
                for shape in shapes
            )
            or "none",
        )
    overview.add_row("clearance", f"{problem.clearance:g} mm")
    limits = problem.limits
    overview.add_row(
        "limits",
        f"step <= {limits.max_step:g} mm, |kappa| <= "
        f"{limits.max_curvature:g} 1/mm, |tau| <= {limits.max_torsion:g} 1/mm, "
        f"total curvature <= {limits.max_total_curvature:.4f} rad, total torsion "
        f"<= {limits.max_total_torsion:.4f} rad",
    )
    overview.add_row(
        "weights", f"curvature {problem.weights.curvature:g}, torsion {problem.weights.torsion:g}"
    )
    printing = problem.scenario.printing
    overview.add_row(
        "printing",
        f"catheter {printing.catheter:g} mm, lumen {printing.lumen:g} mm, "
        f"min wall {printing.min_wall:g} mm",
    )
    block = problem.scenario.design
    if block is not None:
        least, most = block.dwell_lengths
        length = f"{least:g}" if least == most else f"{least:g} to {most:g}"
        overview.add_row(
            "design",
            f"up to {block.max_ribbons} ribbons of {block.channels[0]} to {block.channels[1]} "
            f"channels, dwell length {length} mm, {block.prescription:g} Gy, {block.source} at "
            f"{block.air_kerma:g} U (ribbonplan design places the ribbons)",
        )
        return [overview]
    return [overview, _ribbon_table(problem)]


def _ribbon_table(problem: Problem) -> Table:
    """One row per ribbon: name, channels, width, thickness, dwell length, start, tangent."""
    ribbons = Table(title="Ribbons")
    for column in (
        "name",
        "channels",
        "width mm",
        "thickness mm",
        "dwell mm",
        "start mm",
        "tangent",
    ):
        ribbons.add_column(column)
    for ribbon in problem.ribbons:
        ribbons.add_row(
            ribbon.name,
            str(ribbon.channels),
            f"{ribbon.width:g}",
            f"{ribbon.thickness:g}",
            f"{ribbon.dwell_length:g}",
            _vector(ribbon.start[:3, 3]),
            _vector(ribbon.start[:3, 0]),
        )
    return ribbons


def print_plan_summary(plan: Plan, console: Console) -> None:
    """Per ribbon: status, steps, length, total curvature and torsion, reason."""
    table = Table(title=f"Plan {plan.scenario}: {plan.status}")
    for column in (
        "ribbon",
        "status",
        "steps",
        "length mm",
        "total curvature",
        "total torsion",
        "reason",
    ):
        table.add_column(column)
    for ribbon in plan.ribbons:
        totals = ribbon.totals()
        table.add_row(
            ribbon.name,
            ribbon.status,
            str(totals.steps),
            f"{totals.length:.2f}",
            f"{totals.total_curvature:.4f}",
            f"{totals.total_torsion:.4f}",
            ribbon.reason or "",
        )
    console.print(table)


def print_export_report(report: ExportReport, console: Console) -> None:
    """The outputs, volumes and thinnest walls of an export, and its time."""
    from ribbonplan.exporters import (
        CHANNELS_CSV,
        CHANNELS_STL,
        ENTRY_MAP_PNG,
        ENTRY_MAP_SVG,
        IMPLANT_STL,
        RIBBONS_STL,
        SLICER_DIR,
        VIEW_HTML,
        VIEW_PNG,
    )

    walls = report.walls
    for what, name in (
        ("implant to print", IMPLANT_STL),
        ("lumens", CHANNELS_STL),
        ("ribbon solids", RIBBONS_STL),
        ("3D Slicer markups", SLICER_DIR),
        ("channel table", CHANNELS_CSV),
        ("viewer", VIEW_HTML),
        ("picture", VIEW_PNG),
        ("entry-face map", ENTRY_MAP_SVG),
        ("entry-face picture", ENTRY_MAP_PNG),
    ):
        console.print(
            f"{what + ':':19} {report.path(name)}", markup=False, highlight=False, soft_wrap=True
        )
    console.print(_export_table(report))
    console.print(_walls_table(report))
    for value, what in ((walls.between_lumens, "lumens"), (walls.to_outside, "the outside")):
        if value <= 0:
            log.warning("lumens break through the wall to %s (%.3f mm)", what, value)


def _export_table(report: ExportReport) -> Table:
    """Channels, profile, volumes, thinnest walls and time of an export."""
    walls, printing = report.walls, report.printing
    table = Table(title=f"Export to {report.out_dir}", show_header=False)
    table.add_row(
        "channels",
        f"{report.channels}, lumen {printing.lumen:g} mm for a {printing.catheter:g} mm "
        f"catheter, min wall {printing.min_wall:g} mm",
    )
    if report.transfer_tube:
        table.add_row("transfer tube", f"{report.transfer_tube:g} mm (in channels.csv)")
    table.add_row("implant volume", f"{report.implant_volume / 1000:.3f} cm^3")
    table.add_row(
        "lumen volume",
        f"{report.lumen_volume / 1000:.3f} cm^3 ({report.removed_volume / 1000:.3f} cm^3 "
        "inside the implant)",
    )
    table.add_row(
        "printed volume",
        f"{report.printed_volume / 1000:.3f} cm^3 (numbers engraved: "
        f"{report.engraved_volume:.1f} mm^3)",
    )
    table.add_row("watertight", "yes (every STL file read back)")
    table.add_row(
        "thinnest wall between lumens",
        _wall(walls.between_lumens, walls.between_where),
    )
    table.add_row("thinnest wall to the outside", _wall(walls.to_outside, walls.outside_where))
    table.add_row("export time", f"{report.seconds:.2f} s")
    return table


def _walls_table(report: ExportReport) -> Table:
    """Every wall thinner than the report window, thinnest first (at most
    :data:`MAX_LISTED_WALLS`)."""
    walls, least = report.walls, report.printing.min_wall
    table = Table(title=f"Walls thinner than {walls.window:g} mm (min wall {least:g} mm)")
    for column in ("wall", "thickness mm", "printable"):
        table.add_column(column)
    for wall in walls.thin[:MAX_LISTED_WALLS]:
        ok = "yes" if wall.thickness >= least else "NO"
        table.add_row(wall.describe(), f"{wall.thickness:.3f}", ok)
    if len(walls.thin) > MAX_LISTED_WALLS:
        table.add_row(f"... and {len(walls.thin) - MAX_LISTED_WALLS} more", "", "")
    return table


def _wall(value: float, where: str) -> str:
    return "none" if math.isinf(value) else f"{value:.3f} mm ({where})"


def print_report(report: VerificationReport, console: Console) -> None:
    """Print the per-ribbon table and the violations of a verification report."""
    table = Table(title="Verification")
    for column in (
        "ribbon",
        "status",
        "verdict",
        "steps",
        "length mm",
        "total curvature",
        "total torsion",
        "to implant mm",
        "to obstacles mm",
        "to ribbons mm",
    ):
        table.add_column(column)
    for r in report.ribbons:
        verdict = "-" if r.status != "solved" else ("valid" if r.valid else "INVALID")
        table.add_row(
            r.name,
            r.status,
            verdict,
            str(r.steps),
            f"{r.length:.2f}",
            f"{r.total_curvature:.4f}",
            f"{r.total_torsion:.4f}",
            _clearance(r.clearance_implant),
            _clearance(r.clearance_obstacles),
            _clearance(r.clearance_ribbons),
        )
    console.print(table)
    violations = report.violations
    for v in violations[:MAX_LISTED_VIOLATIONS]:
        where = "" if v.step is None else (" dwell segment" if v.step < 0 else f" step {v.step}")
        console.print(
            f"rule {v.rule} ({v.rule_name}) {v.ribbon}{where}: {v.message}",
            markup=False,
            highlight=False,
        )
    if len(violations) > MAX_LISTED_VIOLATIONS:
        console.print(f"... and {len(violations) - MAX_LISTED_VIOLATIONS} more (see --json)")
    console.print(
        "plan is VALID" if report.valid else f"plan is INVALID: {len(violations)} violation(s)",
        markup=False,
        highlight=False,
    )


def _clearance(value: float) -> str:
    if math.isnan(value):
        return "-"
    return "none" if math.isinf(value) else f"{value:.3f}"


def _vector(values) -> str:
    return "(" + ", ".join(f"{round(float(x), 6) + 0.0:.4g}" for x in values) + ")"
