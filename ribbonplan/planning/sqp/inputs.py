"""The ribbons the stage-2 optimizer starts from, and the exact form it hands back.

A ribbon in exact form is a :class:`~ribbonplan.plans.RibbonPlan` whose poses are integrated
from its start pose with its steps. The input ribbons come from the RRT, from hand-built
steps or from straight lines (:func:`input_ribbons`); an active ribbon starts re-discretised
into equal steps within the bounds (:func:`starting_form`), and an iterate's steps become a
ribbon again clipped and landed on the entry plane (:func:`finished_ribbon`). Lengths are
millimetres, angles radians.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ribbonplan.kinematics import integrate
from ribbonplan.planning.rrt import RRTResult
from ribbonplan.planning.sqp.discretize import clip_and_land, resample, step_count, straight_line
from ribbonplan.planning.sqp.settings import SQPSettings
from ribbonplan.plans import RibbonPlan, failed_ribbon, solved_ribbon
from ribbonplan.problem import Problem
from ribbonplan.status import SOLVED

__all__ = ["finished_ribbon", "input_ribbons", "starting_form"]


def input_ribbons(
    problem: Problem, initial: RRTResult | Sequence[np.ndarray | None] | None
) -> list[RibbonPlan]:
    """One exact ribbon per scenario ribbon from ``initial`` (see
    :func:`~ribbonplan.planning.sqp.optimize`): solved, or failed with the reason it is
    absent."""
    specs = problem.ribbons
    if initial is None:
        steps_list = [straight_line(s.start, problem.entry, problem.limits.max_step) for s in specs]
        reasons: list[str | None] = [None] * len(specs)
    elif isinstance(initial, RRTResult):
        reasons = [r.reason for r in initial.ribbons]  # "<rrt status>: <why>" unless solved
        steps_list = [r.steps if r.status == SOLVED else None for r in initial.ribbons]
    else:
        if len(initial) != len(specs):
            raise ValueError(f"initial has {len(initial)} ribbons, the problem {len(specs)}")
        steps_list = list(initial)
        reasons = [None] * len(specs)
    return [
        failed_ribbon(spec, reason or "no input ribbon")
        if steps is None or len(steps) == 0
        else solved_ribbon(spec, integrate(spec.start, np.asarray(steps, float)), steps)
        for spec, steps, reason in zip(specs, steps_list, reasons, strict=True)
    ]


def starting_form(
    ribbon: RibbonPlan, start: np.ndarray, problem: Problem, settings: SQPSettings
) -> tuple[np.ndarray, np.ndarray]:
    """Poses (integrated from ``start``) and steps the optimizer starts an active ribbon from:
    the input re-discretised into equal steps, clipped into the bounds."""
    steps = ribbon.steps
    if settings.resample:
        length = float(ribbon.steps[:, 0].sum())
        count = step_count(length, problem.limits.max_step)
        _, steps = resample(ribbon.poses, ribbon.steps, count)
    steps = clip_and_land(
        start, steps, problem.entry, problem.limits, settings.min_step(problem.limits)
    )
    return integrate(start, steps), steps


def finished_ribbon(
    problem: Problem, r: int, steps: np.ndarray, settings: SQPSettings
) -> RibbonPlan:
    """The exact ribbon ``r`` of optimized steps: clipped, landed on the entry plane,
    integrated."""
    spec, limits = problem.ribbons[r], problem.limits
    landed = clip_and_land(spec.start, steps, problem.entry, limits, settings.min_step(limits))
    return solved_ribbon(spec, integrate(spec.start, landed), landed)
