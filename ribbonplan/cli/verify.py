"""``ribbonplan verify SCENARIO PLAN``: check a plan against every rule, print the report."""

from __future__ import annotations

import argparse
import json

from ribbonplan.verifier import verify_plan

from .common import (
    EXIT_INVALID_PLAN,
    EXIT_OK,
    load_plan,
    load_problem,
    naming_plan,
    scenario_arguments,
    stdout_console,
)
from .report import print_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, PLAN, ``--channels`` and ``--json``."""
    scenario_arguments(parser, plan_file=True)
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    """Verify; exit 3 when a rule is broken."""
    problem = load_problem(args)
    plan = load_plan(args, problem, ribbons=False)
    with naming_plan(args):
        report = verify_plan(problem, plan)
    if args.json:
        print(json.dumps(report.to_dict(), indent=1))
    else:
        print_report(report, stdout_console())
    return EXIT_OK if report.valid else EXIT_INVALID_PLAN
