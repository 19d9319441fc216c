"""One SQP run of the stage-2 optimizer: the penalty loop and its trust-region steps.

For one layout (the ribbons optimized together, the others fixed) the run convexifies and
steps (:mod:`.model`) until the steps stall; when they stall with constraints still
violated, mu grows x10 (:func:`run_penalty_loop`). Two things make the steps large, where
the plain method needs boxes of hundredths of a mm:

* **Restoration.** After every QP step the poses are re-integrated from the start pose with
  the new steps, and the step lengths moved (least-norm, within bounds) so that the ribbon
  ends exactly on the entry plane (:func:`~ribbonplan.planning.sqp.discretize.land_on_entry`).
  Every iterate thus meets the dynamics and the entry plane exactly, and is a valid plan
  as far as the kinematics go; the linearised dynamics are kept as hard QP rows.
* **Second-order correction.** A rejected step is re-solved once, warm-started, with the
  constants of :func:`~ribbonplan.planning.sqp.model.corrected_model`, before the box
  shrinks.

At the end, turns and twists too small to matter are rounded to zero
(:func:`snap_small_angles`). Lengths are millimetres, angles radians, times seconds.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ribbonplan.planning.sqp.discretize import clip_and_land
from ribbonplan.planning.sqp.model import (
    CostAndConstraints,
    Merit,
    Model,
    convexify,
    corrected_model,
    merit,
    solve_qp,
    update_trust_region,
)
from ribbonplan.planning.sqp.qp import QPSolver, qp_solver
from ribbonplan.planning.sqp.results import IterationRecord
from ribbonplan.planning.sqp.settings import SQPSettings
from ribbonplan.planning.terms.variables import Iterate, restore

__all__ = ["Run", "run_penalty_loop", "snap_small_angles"]

log = logging.getLogger(__name__)


@dataclass
class Run:
    """The state of one optimization (one layout)."""

    terms: CostAndConstraints
    iterate: Iterate
    current: Merit
    mu: float
    box: float
    label: str | None
    started: float
    deadline: float
    history: list[IterationRecord] = field(default_factory=list)
    feasible: list[tuple[float, Iterate]] = field(default_factory=list)
    iterations: int = 0
    converged: bool = False
    qp_tolerance: float = 1e-5
    qp_time: float = 0.0

    @classmethod
    def start(
        cls,
        terms: CostAndConstraints,
        iterate: Iterate,
        label: str | None,
        started: float,
        settings: SQPSettings,
    ) -> Run:
        """A run from ``iterate`` with the initial mu and box; ``label`` names its ribbon in
        the history (sequential mode), ``started`` is when the optimization began (s)."""
        mu = settings.initial_mu
        return cls(
            terms,
            iterate,
            merit(terms, iterate, mu),
            mu,
            settings.initial_box,
            label,
            started,
            started + settings.time_limit,
            qp_tolerance=settings.qp_tolerance,
        )


def run_penalty_loop(run: Run, settings: SQPSettings) -> None:
    """The penalty loop: SQP iterations, then mu *= mu_factor while constraints are violated."""
    tolerance = settings.constraint_tolerance
    for increase in range(settings.max_mu_increases + 1):
        stalled = _iterate(run, settings)
        if run.current.max_violation <= tolerance:
            run.converged = stalled
            return
        if not stalled or increase == settings.max_mu_increases:
            return
        run.mu *= settings.mu_factor
        run.current = merit(run.terms, run.iterate, run.mu)
        run.box = max(run.box, settings.min_box / settings.box_shrink * 1.5)


def snap_small_angles(run: Run, settings: SQPSettings) -> None:
    """Round turns and twists below ``snap_angle`` (rad) to zero in a feasible final iterate
    (inexact QP solutions leave such crumbs, which the objective cannot see); the rounded
    iterate replaces it if it is still feasible."""
    if not run.feasible or run.feasible[-1][1] is not run.iterate or settings.snap_angle <= 0:
        return
    steps = list(run.iterate.steps)
    for r in run.terms.layout.ribbons():
        steps[r] = steps[r].copy()
        angles = steps[r][:, 1:]
        angles[np.abs(angles) < settings.snap_angle] = 0.0
    layout = run.terms.layout
    snapped = _step(run.terms, Iterate(run.iterate.poses, tuple(steps)), np.zeros(layout.size))
    new = merit(run.terms, snapped, run.mu)
    feasible = new.max_violation <= settings.constraint_tolerance
    if feasible and new.objective <= run.current.objective:
        run.iterate, run.current = snapped, new
        run.feasible.append((new.objective, snapped))


def _iterate(run: Run, settings: SQPSettings) -> bool:
    """Convexify and step until the steps stall (True) or a limit is hit (False)."""
    while run.iterations < settings.max_iterations:
        if time.perf_counter() > run.deadline:
            return False
        model = convexify(run.terms, run.iterate)
        run.iterations += 1
        if _trust_region_steps(run, model, settings) or _creeping(run, settings):
            return True
    return False


def _creeping(run: Run, settings: SQPSettings) -> bool:
    """Whether the merit fell by less than ``stall_fraction`` of itself over the last
    ``stall_window`` accepted steps at this mu (the tail of a converged run)."""
    merits = [h.merit for h in run.history if h.accepted and h.mu == run.mu]
    window = settings.stall_window
    if window <= 0 or len(merits) <= window:
        return False
    return merits[-window - 1] - merits[-1] < settings.stall_fraction * abs(merits[-1])


def _trust_region_steps(run: Run, model: Model, settings: SQPSettings) -> bool:
    """Solve the model in shrinking boxes until a step is accepted (False) or the steps
    stall (True: box below ``min_box`` or no worthwhile model improvement); the QP's
    seconds add up in ``run.qp_time``."""
    if run.box < settings.min_box:
        return True
    qp = qp_solver(model, run.mu, settings)
    try:
        return _steps_in_boxes(run, model, qp, settings)
    finally:
        run.qp_time += qp.seconds


def _steps_in_boxes(run: Run, model: Model, qp: QPSolver, settings: SQPSettings) -> bool:
    """The loop of :func:`_trust_region_steps` over boxes, with the QP of ``model``."""
    while run.box >= settings.min_box:
        spent = qp.iterations
        d, predicted, qp = solve_qp(model, run.box, run.mu, settings, qp)
        if predicted < 0.0:  # the QP stopped short of the optimum: a smaller box is easier
            run.box *= settings.box_shrink
            continue
        if predicted < max(
            settings.min_improvement, settings.min_relative_improvement * run.current.value
        ):
            return True
        candidate = _step(run.terms, run.iterate, d)
        new = merit(run.terms, candidate, run.mu)
        if _ratio(run, new, predicted) < settings.accept_ratio and settings.second_order:
            candidate, new = _second_order_step(run, model, qp, d, candidate, new)
        if _judge(run, model, d, predicted, candidate, new, qp.iterations - spent, settings):
            return False
        if time.perf_counter() > run.deadline:
            return False
    return True


def _second_order_step(
    run: Run, model: Model, qp: QPSolver, d: np.ndarray, trial: Iterate, trial_merit: Merit
) -> tuple[Iterate, Merit]:
    """A second-order correction of a rejected trial step d: the same QP, warm-started, with
    the constants of :func:`corrected_model`; the better of the two trial points."""
    qp.set_model(corrected_model(model, run.terms, run.iterate, trial, d))
    corrected = _step(run.terms, run.iterate, qp.solve(run.box, run.qp_tolerance))
    qp.set_model(model)
    corrected_merit = merit(run.terms, corrected, run.mu)
    if corrected_merit.value < trial_merit.value:
        return corrected, corrected_merit
    return trial, trial_merit


def _judge(
    run: Run,
    model: Model,
    d: np.ndarray,
    predicted: float,
    candidate: Iterate,
    new: Merit,
    qp_iterations: int,
    settings: SQPSettings,
) -> bool:
    """Accept or reject a trial point (judged against the prediction of step d), update the
    box, record the step; whether it was accepted."""
    ratio = _ratio(run, new, predicted)
    box = run.box
    run.box, accepted = update_trust_region(run.box, ratio, settings)
    _log_terms(model, d, run.current, new, ratio, accepted)
    actual = run.current.value - new.value
    if accepted:
        run.iterate, run.current = candidate, new
        if new.max_violation <= settings.constraint_tolerance:
            run.feasible.append((new.objective, candidate))
    run.history.append(_record(run, box, predicted, actual, ratio, accepted, qp_iterations))
    return accepted


def _ratio(run: Run, new: Merit, predicted: float) -> float:
    return (run.current.value - new.value) / predicted


def _step(terms: CostAndConstraints, iterate: Iterate, d: np.ndarray) -> Iterate:
    """The iterate moved by d, then restored: steps clipped into their bounds, lengths
    adjusted to end on the entry plane, poses re-integrated (dynamics and entry plane then
    hold exactly). Only the steps' part of d counts: the poses follow from the steps (what
    :func:`~ribbonplan.planning.terms.variables.retract` would do to them is undone)."""
    layout, steps = terms.layout, list(iterate.steps)
    for r in layout.ribbons():
        moved = steps[r] + d[layout.step_base[r][:, None] + np.arange(3)]
        start = iterate.poses[r][0]
        steps[r] = clip_and_land(start, moved, terms.entry, terms.limits, terms.min_step)
    return restore(Iterate(iterate.poses, tuple(steps)), layout)


def _record(run: Run, box, predicted, actual, ratio, accepted, qp_iterations) -> IterationRecord:
    return IterationRecord(
        iteration=run.iterations,
        ribbon=run.label,
        objective=run.current.objective,
        max_violation=run.current.max_violation,
        merit=run.current.value,
        model_improvement=predicted,
        exact_improvement=actual,
        ratio=ratio,
        box=box,
        mu=run.mu,
        accepted=accepted,
        qp_iterations=qp_iterations,
        time=time.perf_counter() - run.started,
    )


def _log_terms(
    model: Model, d: np.ndarray, old: Merit, new: Merit, ratio: float, accepted: bool
) -> None:
    """The per-term table (old exact, model change, exact change, ratio) at debug level."""
    if not log.isEnabledFor(logging.DEBUG):
        return
    zero = np.zeros(model.layout.size)
    lines = [f"{'term':<22}{'old exact':>12}{'model chg':>12}{'exact chg':>12}{'ratio':>11}"]
    rows = [
        (
            "objective",
            old.objective,
            model.objective_at(d) - model.objective,
            new.objective - old.objective,
        )
    ]
    before, after = model.penalties_at(zero), model.penalties_at(d)
    for name, _, hard in model.terms:
        if hard:
            continue
        rows.append(
            (
                name,
                old.penalties[name],
                after[name] - before[name],
                new.penalties[name] - old.penalties[name],
            )
        )
    for name, exact_old, model_change, exact_change in rows:
        term_ratio = exact_change / model_change if model_change else math.nan
        lines.append(
            f"{name:<22}{exact_old:12.4g}{model_change:12.4g}{exact_change:12.4g}{term_ratio:11.3g}"
        )
    verdict = "accepted" if accepted else "rejected"
    log.debug("mu %g, ratio %.3g, %s\n%s", old.mu, ratio, verdict, "\n".join(lines))
