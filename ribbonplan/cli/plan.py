"""``ribbonplan plan SCENARIO --out PLAN``: plan, verify, write atomically, summarise; with
``--starts K``, K independent pipelines (:mod:`ribbonplan.starts`) on ``--workers`` processes
or a Dask ``--scheduler``, the best verified plan kept."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ribbonplan import checks
from ribbonplan.errors import InputError
from ribbonplan.pipeline import INITS, STAGES
from ribbonplan.pipeline import run as run_pipeline
from ribbonplan.planning.rrt import CLOCKS, ORDERS, RRTSettings
from ribbonplan.planning.sqp import MODES, QP_SOLVERS, SQPSettings
from ribbonplan.status import SOLVED

if TYPE_CHECKING:
    from rich.console import Console

    from ribbonplan.plans import Plan
    from ribbonplan.problem import Problem
    from ribbonplan.starts import StartOutcome

from .common import (
    EXIT_NOT_SOLVED,
    EXIT_OK,
    check_output,
    flags_of,
    integer,
    load_problem,
    number,
    planner_console,
    planner_progress,
    quiet_argument,
    scenario_arguments,
    warn_if_not_printable,
    write_and_summarise,
)

#: The options of the library parameters its errors may name.
FLAGS = flags_of("starts", "workers", "scheduler")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, ``--out`` and the planner's options."""
    scenario_arguments(parser)
    parser.add_argument("--out", required=True, metavar="PLAN", help="plan file to write (JSON)")
    parser.add_argument(
        "--stage",
        choices=STAGES,
        default="full",
        help="full = RRT then SQP optimization; rrt = stage 1 only (default full)",
    )
    parser.add_argument(
        "--optimizer",
        choices=MODES,
        default=SQPSettings().mode,
        help="optimize all ribbons in one problem, "
        "or one at a time with the others fixed (default simultaneous)",
    )
    parser.add_argument(
        "--qp-solver",
        choices=QP_SOLVERS,
        default=SQPSettings().qp_solver,
        help="the SQP's QP solver: clarabel (interior point) or osqp (ADMM; the solver of "
        f"earlier versions; default {SQPSettings().qp_solver})",
    )
    parser.add_argument(
        "--init",
        choices=INITS,
        default="rrt",
        help="start the optimizer from the RRT ribbons or from straight lines "
        "along the start tangents (the paper's Fig. 6b; default rrt)",
    )
    add_rrt_arguments(parser)
    parser.add_argument(
        "--starts",
        type=integer,
        default=1,
        metavar="K",
        help="independent RRT + SQP pipelines (start k: seed SEED+k, the planning order "
        "cycled); the best verified plan is kept and every start's objective recorded "
        "(default 1)",
    )
    parser.add_argument(
        "--workers",
        type=integer,
        default=None,
        metavar="N",
        help="processes running the starts on this machine (default: every core; 1: in this "
        "process); the plan does not depend on it",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the starts on the Dask cluster of this scheduler (e.g. tcp://host:8786; "
        "needs ribbonplan[dask]) instead of local processes",
    )
    quiet_argument(parser)


def add_rrt_arguments(parser: argparse.ArgumentParser) -> None:
    """The RRT's options: seed, time limit and its clock, iterations, order, attempts."""
    defaults = RRTSettings()
    parser.add_argument(
        "--seed",
        type=integer,
        default=defaults.seed,
        help=f"random seed; the same seed gives the same plan (default {defaults.seed})",
    )
    parser.add_argument(
        "--time-limit",
        type=number,
        default=defaults.time_limit,
        metavar="S",
        help=f"RRT time budget per ribbon in seconds (default {defaults.time_limit:g})",
    )
    parser.add_argument(
        "--clock",
        choices=tuple(CLOCKS),
        default=defaults.clock,
        help="what --time-limit is measured on: wall (elapsed) or cpu (this process's CPU "
        f"time, which a loaded machine does not use up; default {defaults.clock})",
    )
    parser.add_argument(
        "--max-iterations",
        type=integer,
        default=defaults.max_iterations,
        metavar="N",
        help=f"RRT iterations per ribbon (default {defaults.max_iterations})",
    )
    parser.add_argument(
        "--order",
        choices=ORDERS,
        default=defaults.order,
        help="order the ribbons are planned in: as given, or farthest/nearest from the entry "
        f"first (default {defaults.order})",
    )
    parser.add_argument(
        "--attempts",
        type=integer,
        default=defaults.attempts,
        metavar="N",
        help="times the RRT may plan the sequence again, ribbons that failed after others "
        f"were solved first (prioritised re-planning; default {defaults.attempts})",
    )


def run(args: argparse.Namespace) -> int:
    """Plan, verify, write atomically, summarise; exit 4 when a ribbon is not solved."""
    problem = load_problem(args)
    check_output(args, problem, args.out)
    checks.positive(args.time_limit, "--time-limit", "s")
    try:
        settings = RRTSettings(
            seed=args.seed,
            time_limit=args.time_limit,
            clock=args.clock,
            max_iterations=args.max_iterations,
            order=args.order,
            attempts=args.attempts,
        )
    except ValueError as error:
        raise InputError("options", str(error)) from error
    optimizer = SQPSettings(mode=args.optimizer, qp_solver=args.qp_solver)
    from ribbonplan.starts import check_starts

    check_starts(args.starts, args.workers, args.scheduler)
    console, show_progress = planner_console(args)
    warn_if_not_printable(problem, console)
    if args.starts > 1 or args.scheduler is not None:
        plan, lines = _plan_starts(args, problem, settings, optimizer, console)
    else:
        with planner_progress(console, enabled=show_progress) as (progress, on_stage):
            result = run_pipeline(
                problem,
                stage=args.stage,
                init=args.init,
                rrt=settings,
                sqp=optimizer,
                progress=progress,
                on_stage=on_stage,
            )
        plan, lines = result.plan, result.stage_lines()  # verified by the pipeline
    write_and_summarise(plan, args.out, console)
    console.print("; ".join(lines), markup=False, highlight=False)
    console.print(f"plan written to {args.out} ({plan.status})", markup=False, highlight=False)
    return EXIT_OK if plan.status == SOLVED else EXIT_NOT_SOLVED


def _plan_starts(
    args: argparse.Namespace,
    problem: Problem,
    settings: RRTSettings,
    optimizer: SQPSettings,
    console: Console,
) -> tuple[Plan, list[str]]:
    """The best of ``--starts`` plans, and one line per start (printed as each finishes)."""
    from ribbonplan.starts import plan_starts

    def report(outcome: StartOutcome) -> None:
        console.print(_start_line(outcome), markup=False, highlight=False)

    plan, outcomes = plan_starts(
        problem,
        args.starts,
        stage=args.stage,
        init=args.init,
        rrt=settings,
        sqp=optimizer,
        workers=args.workers,
        scheduler=args.scheduler,
        on_start=report,
    )
    chosen = outcomes[plan.extra["chosen_start"]]
    return plan, [f"kept start {chosen.index} of {len(outcomes)}: {_start_line(chosen)}"]


def _start_line(outcome: StartOutcome) -> str:
    return (
        f"start {outcome.index} (seed {outcome.seed}, {outcome.order} order): "
        f"{outcome.solved} ribbons solved, objective {outcome.objective:.4g} rad^2"
    )
