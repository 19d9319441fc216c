"""Multi-start planning: K independent RRT + SQP pipelines, the best verified plan kept.

Start ``k`` (0-based) plans with the RRT seed ``seed + k`` and, when ``vary_order`` is set, the
planning order ``k`` places after the given one in :data:`ribbonplan.planning.rrt.ORDERS`
(as given, farthest first, nearest first, cycling), so that the starts explore different
sequences as well as different trees. The starts run through
:func:`ribbonplan.parallel.map_ordered`: in this process, in worker processes or on a Dask
cluster; each worker builds the problem once from the validated scenario. The best start has
the most solved ribbons of a verified plan, then the least objective (rad^2, the paper's (8)
summed over the solved ribbons), then the lowest index: the choice, and so the plan, depends
only on the scenario, ``seed``, ``K`` and the settings, never on the number of workers (as
long as no RRT time limit binds: a time limit is wall-clock, and a loaded machine reaches it
sooner; use ``max_iterations`` for a budget that never depends on the machine).

The plan records every start (``"starts"``: index, seed, order, status, solved ribbons,
objective) and the index of the one kept (``"chosen_start"``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ribbonplan.errors import InputError
from ribbonplan.io.scenario import build_problem
from ribbonplan.limits import check_work
from ribbonplan.parallel import check_workers, map_ordered
from ribbonplan.pipeline import run
from ribbonplan.planning.rrt import ORDERS, RRTSettings
from ribbonplan.planning.sqp import SQPSettings
from ribbonplan.planning.terms.objective import curvature_torsion_objective
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.schema import Scenario
from ribbonplan.status import SOLVED


@dataclass(frozen=True)
class StartTask:
    """One start, as sent to a worker: the validated scenario (and its file, for relative mesh
    paths), the stages and the settings."""

    index: int
    scenario: Scenario
    source: Path | None
    stage: str
    init: str
    rrt: RRTSettings
    sqp: SQPSettings


@dataclass(frozen=True)
class StartOutcome:
    """One start's verified plan and its figures.

    Attributes:
        index: the start's index k.
        seed: its RRT seed.
        order: its planning order.
        plan: its verified plan (ribbons that broke a rule marked failed).
        solved: solved ribbons of the plan.
        objective: the objective of the solved ribbons (rad^2).
    """

    index: int
    seed: int
    order: str
    plan: Plan
    solved: int
    objective: float

    def summary(self) -> dict[str, Any]:
        """The start's entry of the plan's ``"starts"``."""
        return {
            "start": self.index,
            "seed": self.seed,
            "order": self.order,
            "status": self.plan.status,
            "solved": self.solved,
            "objective": self.objective,
        }


def start_settings(rrt: RRTSettings, index: int, vary_order: bool) -> RRTSettings:
    """The RRT settings of start ``index``: seed ``rrt.seed + index`` and, with
    ``vary_order``, the order ``index`` places after ``rrt.order`` in :data:`ORDERS`."""
    order = rrt.order
    if vary_order:
        order = ORDERS[(ORDERS.index(rrt.order) + index) % len(ORDERS)]
    return replace(rrt, seed=rrt.seed + index, order=order)


_PROBLEMS: dict[tuple[str, str], Problem] = {}


def problem_of(scenario: Scenario, source: Path | None) -> Problem:
    """The problem of a validated scenario (and its file, for relative mesh paths), built
    once per process for the tasks that share it."""
    key = (str(source), scenario.model_dump_json())
    if key not in _PROBLEMS:
        _PROBLEMS.clear()
        _PROBLEMS[key] = build_problem(scenario, source)
    return _PROBLEMS[key]


def run_start(task: StartTask) -> StartOutcome:
    """Run one start (in whatever process holds it)."""
    problem = problem_of(task.scenario, task.source)
    result = run(problem, stage=task.stage, init=task.init, rrt=task.rrt, sqp=task.sqp)
    solved = [r for r in result.plan.ribbons if r.status == SOLVED]
    objective = sum(curvature_torsion_objective(r.steps, problem.weights) for r in solved)
    return StartOutcome(
        task.index, task.rrt.seed, task.rrt.order, result.plan, len(solved), float(objective)
    )


def best_start(outcomes: list[StartOutcome]) -> StartOutcome:
    """The start with the most solved ribbons, then the least objective, then the lowest
    index."""
    return min(outcomes, key=lambda o: (-o.solved, o.objective, o.index))


def check_starts(starts: int, workers: int | None = None, scheduler: str | None = None) -> None:
    """Refuse, before any work, a start count below 1 or past the ``starts`` work limit, and
    (without ``scheduler``) ``workers`` below 1 or above the cores
    (:func:`ribbonplan.parallel.check_workers`).

    Raises:
        InputError: naming ``starts`` or ``workers``.
    """
    if starts < 1:
        raise InputError("starts", f"must be at least 1, got {starts}")
    check_work("starts", starts, "starts", "starts, each an RRT + SQP pipeline", "fewer starts")
    if scheduler is None:
        check_workers(workers)


def plan_starts(
    problem: Problem,
    starts: int,
    *,
    stage: str = "full",
    init: str = "rrt",
    rrt: RRTSettings | None = None,
    sqp: SQPSettings | None = None,
    vary_order: bool = True,
    workers: int | None = None,
    scheduler: str | None = None,
    on_start: Callable[[StartOutcome], Any] | None = None,
) -> tuple[Plan, list[StartOutcome]]:
    """Plan ``problem`` ``starts`` times and keep the best verified plan (module docstring).

    Args:
        problem: the loaded scenario.
        starts: K, the number of starts (>= 1).
        stage, init: as for :func:`ribbonplan.pipeline.run`.
        rrt: the RRT settings of start 0 (its seed and order); defaults if ``None``.
        sqp: the optimizer's settings; defaults if ``None``.
        vary_order: cycle the planning order over the starts.
        workers: processes on this machine (default: every core); 1 runs in this process.
        scheduler: a Dask scheduler's address to run the starts on instead.
        on_start: called with each start's outcome as it finishes.

    Returns:
        ``(plan, outcomes)``: the best start's plan with ``"starts"`` and ``"chosen_start"``
        added, and every start's outcome in index order.

    Raises:
        InputError: naming ``starts`` or ``workers`` (:func:`check_starts`).
    """
    check_starts(starts, workers, scheduler)
    rrt, sqp = rrt or RRTSettings(), sqp or SQPSettings()
    tasks = [
        StartTask(
            k,
            problem.scenario,
            problem.source,
            stage,
            init,
            start_settings(rrt, k, vary_order),
            sqp,
        )
        for k in range(starts)
    ]
    report = (lambda _index, outcome: on_start(outcome)) if on_start else None
    outcomes = map_ordered(run_start, tasks, workers, scheduler, report)
    best = best_start(outcomes)
    extra = {
        **best.plan.extra,
        "starts": [o.summary() for o in outcomes],
        "chosen_start": best.index,
    }
    return replace(best.plan, extra=extra), outcomes
