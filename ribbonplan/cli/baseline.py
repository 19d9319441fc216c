"""``ribbonplan baseline SCENARIO --out DIR``: the single-channel baselines of Garg et al.
(``--method ribbonplan``, our planner on single channels, or ``--method garg``, Garg et al.'s
as the paper ran them)."""

from __future__ import annotations

import argparse

from ribbonplan import checks
from ribbonplan.errors import InputError, ScenarioError
from ribbonplan.evaluation.baseline import (
    BASELINE_METHODS,
    BASELINE_ORDERS,
    BASELINE_TIME_LIMIT,
    baseline_paths,
    run_baseline,
    write_baseline,
)
from ribbonplan.pipeline import mark_failed
from ribbonplan.planning.rrt import RRTSettings
from ribbonplan.status import SOLVED

from .common import (
    EXIT_NOT_SOLVED,
    EXIT_OK,
    check_output,
    integer,
    load_problem,
    number,
    planner_console,
    planner_progress,
    quiet_argument,
    scenario_arguments,
)
from .report import print_plan_summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, ``--channels``, ``--out``, ``--method``, ``--order``, ``--seed``,
    ``--time-limit``, ``-q``."""
    scenario_arguments(parser)
    defaults = RRTSettings()
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="folder for the derived scenario and plan"
    )
    parser.add_argument(
        "--method",
        choices=BASELINE_METHODS,
        default="ribbonplan",
        help="ribbonplan: our RRT on single channels of the pitch less the clearance; garg: "
        "Garg et al.'s full-width round channels, torsion free, plain Algorithm 1 "
        "(default ribbonplan)",
    )
    parser.add_argument(
        "--order",
        choices=BASELINE_ORDERS,
        default="farthest",
        help="plan the channels farthest from the entry first, or nearest first (default farthest)",
    )
    parser.add_argument(
        "--seed", type=integer, default=defaults.seed, help=f"random seed (default {defaults.seed})"
    )
    parser.add_argument(
        "--time-limit",
        type=number,
        default=BASELINE_TIME_LIMIT,
        metavar="S",
        help=f"RRT time budget per channel in seconds (default {BASELINE_TIME_LIMIT:g})",
    )
    quiet_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Derive the single-channel scenario of the chosen method, plan it with the RRT in the
    chosen order, verify the plan, then write both (``DIR/<name>-single.yaml`` and ``.json``,
    ``-garg`` for ``garg``) together; exit 4 when a channel is not solved. A derived scenario
    that does not load (a ``garg`` group that does not fit the implant) is an input error
    naming the field, and nothing is written."""
    problem = load_problem(args)
    checks.positive(args.time_limit, "--time-limit", "s")
    check_output(args, problem, args.out, folder=True, writes=baseline_names(problem, args.method))
    console, show_progress = planner_console(args)
    with planner_progress(console, enabled=show_progress) as (progress, _):
        try:
            run = run_baseline(
                problem,
                args.out,
                order=args.order,
                seed=args.seed,
                time_limit=args.time_limit,
                progress=progress,
                method=args.method,
            )
        except ScenarioError as error:
            raise InputError(
                f"--method {args.method}", f"the single channels do not fit: {error}"
            ) from error
        except ValueError as error:
            raise InputError("options", str(error)) from error
    plan = mark_failed(run.problem, run.plan)
    write_baseline(run, plan)
    print_plan_summary(plan, console)
    solved = sum(ribbon.status == SOLVED for ribbon in plan.ribbons)
    console.print(
        f"RRT {run.rrt.time:.2f} s: {solved} of {len(plan.ribbons)} channels solved; "
        f"scenario written to {run.scenario_path}, plan to {run.plan_path} ({plan.status})",
        markup=False,
        highlight=False,
    )
    return EXIT_OK if plan.status == SOLVED else EXIT_NOT_SOLVED


def baseline_names(problem, method: str) -> list[str]:
    """The names of the two files ``baseline --method method`` writes into its folder."""
    return [path.name for path in baseline_paths(problem, ".", method)]
