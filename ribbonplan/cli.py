"""The ``ribbonplan`` command line: a thin layer over the Python API.

Exit codes (every command):
    0  success (``verify``: every solved ribbon is valid)
    1  bad input: the scenario or plan is missing or invalid (one line on stderr names the
       field and the problem)
    2  bad usage (unknown option, missing argument)
    3  ``verify`` only: the plan breaks at least one rule
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Sequence

from rich.console import Console
from rich.table import Table

from ribbonplan import __version__
from ribbonplan.errors import RibbonplanError
from ribbonplan.io.plan import read_plan
from ribbonplan.io.scenario import builtin_scenarios, load_scenario
from ribbonplan.problem import Problem
from ribbonplan.verify import VerificationReport, verify_plan

EXIT_OK, EXIT_BAD_INPUT, EXIT_USAGE, EXIT_INVALID_PLAN = 0, 1, 2, 3
MAX_LISTED_VIOLATIONS = 50

log = logging.getLogger("ribbonplan")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every command."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="store_true", help="debug logging on stderr")
    parser = argparse.ArgumentParser(
        prog="ribbonplan",
        description="Plan curvature- and torsion-constrained ribbons of channels inside 3D "
        "printed brachytherapy implants. Millimetres and radians throughout.",
        epilog=f"Built-in scenarios: {', '.join(builtin_scenarios())}.",
        parents=[common],
    )
    parser.add_argument("--version", action="version", version=f"ribbonplan {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    inspect = commands.add_parser(
        "inspect", parents=[common], help="summarise a scenario or report why it is invalid"
    )
    _scenario_arguments(inspect)
    inspect.set_defaults(run=run_inspect)

    verify = commands.add_parser(
        "verify", parents=[common], help="check a plan against every rule of the contract"
    )
    _scenario_arguments(verify)
    verify.add_argument("plan", metavar="PLAN", help="plan file (ribbonplan/plan-1 JSON)")
    verify.add_argument("--json", action="store_true", help="print the report as JSON")
    verify.set_defaults(run=run_verify)
    return parser


def _scenario_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", metavar="SCENARIO", help="scenario file (YAML/JSON) or built-in name"
    )
    parser.add_argument(
        "--channels", type=int, metavar="N", help="replace every ribbon's channel count by N"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ribbonplan`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return args.run(args)
    except RibbonplanError as error:
        print(f"ribbonplan {args.command}: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT


def run_inspect(args: argparse.Namespace) -> int:
    """``ribbonplan inspect SCENARIO``: print a summary of a valid scenario."""
    problem = load_scenario(args.scenario, channels=args.channels)
    console = Console()
    for table in describe_problem(problem):
        console.print(table)
    return EXIT_OK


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
    return [overview, ribbons]


def run_verify(args: argparse.Namespace) -> int:
    """``ribbonplan verify SCENARIO PLAN``: check a plan, print the report."""
    problem = load_scenario(args.scenario, channels=args.channels)
    report = verify_plan(problem, read_plan(args.plan))
    if args.json:
        print(json.dumps(report_to_dict(report), indent=1))
    else:
        print_report(report, Console())
    return EXIT_OK if report.valid else EXIT_INVALID_PLAN


def report_to_dict(report: VerificationReport) -> dict:
    """The JSON form of a verification report (infinite clearances become ``null``)."""

    def finite(value: float) -> float | None:
        return value if math.isfinite(value) else None

    return {
        "valid": report.valid,
        "ribbons": [
            {
                "name": r.name,
                "status": r.status,
                "valid": r.valid,
                "steps": r.steps,
                "length": r.length,
                "total_curvature": r.total_curvature,
                "total_torsion": r.total_torsion,
                "clearance_implant": finite(r.clearance_implant),
                "clearance_obstacles": finite(r.clearance_obstacles),
                "clearance_ribbons": finite(r.clearance_ribbons),
            }
            for r in report.ribbons
        ],
        "violations": [
            {
                "rule": v.rule,
                "rule_name": v.rule_name,
                "ribbon": v.ribbon,
                "step": v.step,
                "message": v.message,
            }
            for v in report.violations
        ],
    }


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


if __name__ == "__main__":
    sys.exit(main())
