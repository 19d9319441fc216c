"""The ribbons the stage-2 optimizer starts from, and the exact form it hands back.

A ribbon in exact form is a :class:`~ribbonplan.plans.RibbonPlan` whose poses are integrated
from its start pose with its steps. The input ribbons come from ribbon plans (the RRT's),
from hand-built steps or from straight lines (:func:`input_ribbons`); an active ribbon starts
re-discretised into equal steps within the bounds (:func:`starting_form`), and an iterate's
steps become a ribbon again clipped and landed on the entry plane (:func:`finished_ribbon`).
Lengths are millimetres, angles radians.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ribbonplan.geometry.ribbon import RibbonSpec
from ribbonplan.kinematics import integrate
from ribbonplan.planning.sqp.discretize import clip_and_land, resample, step_count, straight_line
from ribbonplan.planning.sqp.settings import SQPSettings
from ribbonplan.plans import RibbonPlan, failed_ribbon, solved_ribbon
from ribbonplan.problem import Problem
from ribbonplan.status import SOLVED

__all__ = ["InputRibbon", "finished_ribbon", "input_ribbons", "starting_form"]


#: What the optimizer may start a ribbon from: a ribbon plan (its steps when solved, its
#: reason when not), (T, 3) steps ``(s, k, w)`` (mm, rad, rad), or ``None`` (absent).
InputRibbon = RibbonPlan | np.ndarray | None


def input_ribbons(problem: Problem, initial: Sequence[InputRibbon] | None) -> list[RibbonPlan]:
    """One exact ribbon per scenario ribbon from ``initial`` (see
    :func:`~ribbonplan.planning.sqp.optimize`; ``None``: straight lines to the entry region):
    solved, or failed with the reason it is absent.

    Raises:
        ValueError: ``initial`` does not hold one entry per scenario ribbon.
    """
    specs = problem.ribbons
    if initial is None:
        initial = [straight_line(s.start, problem.entry, problem.limits.max_step) for s in specs]
    if len(initial) != len(specs):
        raise ValueError(f"initial has {len(initial)} ribbons, the problem {len(specs)}")
    return [_input_ribbon(spec, given) for spec, given in zip(specs, initial, strict=True)]


def _input_ribbon(spec: RibbonSpec, given: InputRibbon) -> RibbonPlan:
    reason = "no input ribbon"
    if isinstance(given, RibbonPlan):
        reason = given.reason or reason  # "<rrt status>: <why>" for the RRT's unsolved ones
        given = given.steps if given.status == SOLVED else None
    if given is None or len(given) == 0:
        return failed_ribbon(spec, reason)
    steps = np.asarray(given, float)
    return solved_ribbon(spec, integrate(spec.start, steps), steps)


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
