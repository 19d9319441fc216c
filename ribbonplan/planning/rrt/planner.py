"""Stage 1: a sequential RRT over a scenario's ribbons (paper Sec. V-A, Algorithm 1).

Each ribbon grows one tree rooted at its start pose (:mod:`.search`, which describes an
iteration and the additions to the paper's algorithm); the ribbons are planned one after
another, in a chosen order (:func:`planning_order`). Every ribbon's dwell segment is fixed
geometry for every other ribbon from the first tree on, and each solved ribbon's swept pieces
become obstacles for the ribbons after it. Every check keeps the RRT's distance
(:func:`~ribbonplan.tolerances.rrt_distance`) plus each piece's hull error (:mod:`.validity`).

Prioritised re-planning: a ribbon that fails after others were solved (which may block it) is
planned first in another attempt (``RRTSettings.attempts``); the attempt with the most solved
ribbons is returned.

The modules, from the bottom up: :mod:`.settings` (every setting and tuning),
:mod:`.sampling` (target points and step controls), :mod:`.passages` (narrow gaps and
how to pass them), :mod:`.validity` (collision checks of
swept pieces), :mod:`.steering` (the best of the sampled steps), :mod:`.tree` (the tree and
its nearest-node search), :mod:`.search`
(the search of one ribbon) and this one (the sequence, its attempts and the result).

Deterministic: every draw comes from numpy Generators seeded with ``(seed, ribbon index)``
(and the attempt, from the second on); the time limit can only cut a run short. Lengths are
millimetres, angles radians, times seconds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.geometry.ribbon import dwell_vertices
from ribbonplan.planning.rrt.sampling import Footprints
from ribbonplan.planning.rrt.search import Attempt, Progress, RibbonSearch
from ribbonplan.planning.rrt.settings import ORDERS, RRTSettings
from ribbonplan.planning.rrt.validity import PieceChecker
from ribbonplan.plans import Plan, RibbonPlan
from ribbonplan.problem import Problem
from ribbonplan.status import INVALID_START, SOLVED
from ribbonplan.tolerances import rrt_distance

__all__ = ["RRTResult", "entry_distance", "plan_rrt", "planning_order"]

# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class RRTResult:
    """The RRT's outcome for a whole problem.

    Attributes:
        ribbons: one ribbon per scenario ribbon, in the scenario's order: solved, or failed
            with its RRT status and why as the reason. Each one's ``extra["rrt"]`` holds the
            search's deterministic statistics: ``status`` (:mod:`ribbonplan.status`: solved,
            timeout, max_iterations, invalid_start), ``iterations``, ``tree_size``,
            ``collision_queries``, ``restarts`` (see :attr:`statuses`).
        order: the ribbons' names in the order they were planned (in the attempt returned).
        time: total seconds.
        ribbon_times: seconds spent on each ribbon (in the attempt returned), in the
            scenario's order; wall-clock times are kept out of the ribbons and plan files.
        settings: the settings used.
        attempts: sequences planned (see ``RRTSettings.attempts``).
    """

    ribbons: tuple[RibbonPlan, ...]
    order: tuple[str, ...]
    time: float
    ribbon_times: tuple[float, ...]
    settings: RRTSettings
    attempts: int = 1

    @property
    def solved(self) -> bool:
        """Whether every ribbon is solved."""
        return all(ribbon.status == SOLVED for ribbon in self.ribbons)

    @property
    def statuses(self) -> tuple[str, ...]:
        """The RRT status of every ribbon (``extra["rrt"]["status"]``), in the scenario's
        order: :data:`~ribbonplan.status.SOLVED` or why the search stopped."""
        return tuple(_rrt_status(ribbon) for ribbon in self.ribbons)

    def ribbon(self, name: str) -> RibbonPlan:
        """The ribbon called ``name``; ``KeyError`` if there is none."""
        for ribbon in self.ribbons:
            if ribbon.name == name:
                return ribbon
        raise KeyError(name)

    def to_plan(self, problem: Problem, delta: float = 1.0) -> Plan:
        """The plan (format ``ribbonplan/plan-1``) of these ribbons.

        Solved ribbons carry their poses and steps (written as controls ``(s / delta, k / s,
        w / s)``); the others are ``"failed"`` with empty poses and steps and the reason. Each
        ribbon's ``extra["rrt"]`` and the plan's ``extra["stages"]["rrt"]`` hold the
        deterministic statistics (no times), so that a seed always writes the same plan.

        Args:
            problem: the problem these results were planned for.
            delta: the duration each control is held (time units of the speed), > 0.

        Raises:
            ValueError: the problem's ribbons are not these results' ribbons.
        """
        names = [spec.name for spec in problem.ribbons]
        planned = [ribbon.name for ribbon in self.ribbons]
        if names != planned:
            raise ValueError(f"these results are for ribbons {planned}, the problem has {names}")
        return Plan(problem.name, delta, self.ribbons, {"stages": {"rrt": self.stage_summary()}})

    def stage_summary(self) -> dict[str, object]:
        """The RRT's entry in a plan's ``extra["stages"]``: order, seed and attempts."""
        return {"order": list(self.order), "seed": self.settings.seed, "attempts": self.attempts}


def _rrt_status(ribbon: RibbonPlan) -> str:
    """The RRT status of a ribbon the RRT planned."""
    return ribbon.extra["rrt"]["status"]


# ----------------------------------------------------------------------------- ordering


def entry_distance(entry: EntryRegion, points: np.ndarray) -> np.ndarray:
    """Euclidean distance (mm) from points (..., 3) to the (planar) entry region."""
    local = np.asarray(points, float) - entry.center
    height = local @ entry.normal
    a, b = local @ entry.u, local @ entry.v
    if entry.kind == "disk":
        beside = np.maximum(np.hypot(a, b) - entry.radius, 0.0)
    else:
        beside = np.hypot(
            np.maximum(np.abs(a) - entry.half_size[0], 0.0),
            np.maximum(np.abs(b) - entry.half_size[1], 0.0),
        )
    return np.hypot(height, beside)


def planning_order(problem: Problem, order: str) -> tuple[int, ...]:
    """Indices of the problem's ribbons in planning order (ties keep the scenario's order)."""
    if order not in ORDERS:
        raise ValueError(f"order must be one of {', '.join(ORDERS)}, got {order!r}")
    if order == "given":
        return tuple(range(len(problem.ribbons)))
    distance = entry_distance(problem.entry, np.stack([r.start[:3, 3] for r in problem.ribbons]))
    key = -distance if order == "farthest" else distance
    return tuple(int(i) for i in np.argsort(key, kind="stable"))


# ----------------------------------------------------------------------------- entry point


def plan_rrt(
    problem: Problem, settings: RRTSettings | None = None, progress: Progress | None = None
) -> RRTResult:
    """Plan every ribbon of ``problem`` with the sequential RRT.

    Args:
        problem: the problem (see :func:`ribbonplan.io.scenario.load_scenario`).
        settings: the planner's settings; ``RRTSettings()`` if None.
        progress: optional ``(ribbon_name, iteration, tree_size) -> None``, called every
            :data:`~.search.PROGRESS_INTERVAL` iterations and once at the end of each
            ribbon.

    Returns:
        The results, one ribbon per scenario ribbon in the scenario's order. A ribbon that is
        not solved is failed with its RRT status and why; nothing is raised for "no path
        found".

    Raises:
        ValueError: the settings do not fit the problem (a step length above ``max_step``).
    """
    settings = RRTSettings() if settings is None else settings
    started = time.perf_counter()
    step_length = settings.resolved_step_length(problem)
    distance = rrt_distance(problem.clearance)
    order = planning_order(problem, settings.order)
    best: tuple[dict[int, _Planned], tuple[int, ...]] | None = None
    for number in range(settings.attempts):
        attempt = Attempt(
            problem,
            settings,
            step_length,
            PieceChecker(problem, distance),
            Footprints(),
            progress,
            number,
        )
        dwells = np.stack([dwell_vertices(spec) for spec in problem.ribbons])
        attempt.checker.fixed.add(dwells, 0.0, np.arange(len(problem.ribbons)))
        results = _plan_sequence(attempt, order, final=number == settings.attempts - 1)
        if best is None or _solved_count(results) > _solved_count(best[0]):
            best = results, order
        blocked = _blocked(results, order)
        if not blocked:
            break
        order = blocked + tuple(i for i in order if i not in blocked)
    results, order = best
    planned = [results[i] for i in range(len(problem.ribbons))]
    return RRTResult(
        ribbons=tuple(one.ribbon for one in planned),
        order=tuple(problem.ribbons[i].name for i in order),
        time=time.perf_counter() - started,
        ribbon_times=tuple(one.seconds for one in planned),
        settings=settings,
        attempts=number + 1,
    )


class _Planned(NamedTuple):
    """One ribbon as the RRT planned it, and the seconds that took."""

    ribbon: RibbonPlan
    seconds: float


def _plan_sequence(attempt: Attempt, order: tuple[int, ...], final: bool) -> dict[int, _Planned]:
    """Plan the ribbons one after another in ``order``; the results by ribbon index. Unless
    this is the ``final`` attempt, a ribbon planned after a solved one gives up after
    ``blocked_iterations`` (it may be blocked, and the next attempt plans it first)."""
    results: dict[int, _Planned] = {}
    settings = attempt.settings
    for index in order:
        solved_before = _solved_count(results) > 0
        cap = settings.max_iterations
        if not final and solved_before:
            cap = min(cap, settings.blocked_iterations)
        started = time.perf_counter()
        ribbon = RibbonSearch(attempt, index).run(cap)
        results[index] = _Planned(ribbon, time.perf_counter() - started)
    return results


def _solved_count(results: dict[int, _Planned]) -> int:
    return sum(planned.ribbon.status == SOLVED for planned in results.values())


def _blocked(results: dict[int, _Planned], order: tuple[int, ...]) -> tuple[int, ...]:
    """The unsolved ribbons (in ``order``) that ribbons solved before them may have blocked;
    ribbons with an invalid start are never blocked."""
    blocked, solved_before = [], False
    for index in order:
        ribbon = results[index].ribbon
        if ribbon.status == SOLVED:
            solved_before = True
        elif solved_before and _rrt_status(ribbon) != INVALID_START:
            blocked.append(index)
    return tuple(blocked)
