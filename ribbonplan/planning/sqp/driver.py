"""Stage 2: local optimization of ribbons by l1-penalty SQP (paper Sec. V-B).

The ribbons found by the RRT (or straight lines) are re-discretised into equal steps and
optimized for ``alpha_kappa sum k^2 + alpha_tau sum w^2`` over their poses and steps, after
TrajOpt's ``sco``. Each iteration convexifies every term at the current point and solves
one sparse QP inside a box trust region; after every step the poses are re-integrated and
the ribbon landed on the entry plane; when the steps stall with constraints still violated,
the penalty weight mu grows. The parts, from the bottom up:

* :mod:`ribbonplan.planning.terms`: the QP's variables and iterate, the term protocol and
  its linear models, the cost and the constraints (step bounds, dynamics, entry, collision);
* :mod:`.settings`, :mod:`.results`, :mod:`.model` (``convexify``, ``solve_qp``, ``merit``,
  ``update_trust_region``), :mod:`.run` (one run: penalty loop, trust-region steps,
  restoration, second-order correction), :mod:`.inputs` and :mod:`.discretize`;
* this module: the driver, :func:`optimize`.

Modes: ``simultaneous`` (one QP over all ribbons) and ``sequential`` (one ribbon at a time,
the others fixed obstacles). The result is checked by :func:`ribbonplan.verifier.verify_plan`
and the optimizer never returns something worse than it got (see :func:`optimize`). Every
distance the optimizer keeps is resolved once here, :func:`~ribbonplan.tolerances.sqp_distance`
of the clearance and the ``margin`` setting, and handed to the terms that keep it.

Lengths are millimetres, angles radians, times seconds.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ribbonplan.planning.rrt import planning_order
from ribbonplan.planning.sqp.inputs import (
    InputRibbon,
    finished_ribbon,
    input_ribbons,
    starting_form,
)
from ribbonplan.planning.sqp.model import CostAndConstraints
from ribbonplan.planning.sqp.results import IterationRecord, SQPResult
from ribbonplan.planning.sqp.run import Run, run_penalty_loop, snap_small_angles
from ribbonplan.planning.sqp.settings import SQPSettings
from ribbonplan.planning.terms.collision_world import CollisionWorld
from ribbonplan.planning.terms.objective import curvature_torsion_objective
from ribbonplan.planning.terms.variables import Iterate, Layout
from ribbonplan.plans import Plan, RibbonPlan, failed_ribbon, solved_ribbon
from ribbonplan.problem import Problem
from ribbonplan.status import (
    FALLBACK_INPUT,
    FALLBACK_ITERATE,
    NOT_RUN,
    OPTIMIZED,
    PARTLY_OPTIMIZED,
    SOLVED,
)
from ribbonplan.tolerances import sqp_distance
from ribbonplan.verifier import verify_plan

__all__ = ["optimize"]

log = logging.getLogger(__name__)


@dataclass
class _Driver:
    """Everything one :func:`optimize` call shares; ribbons are in exact form
    (:mod:`.inputs`), one per scenario ribbon, and ``world`` holds the distance every
    ribbon keeps."""

    problem: Problem
    settings: SQPSettings
    world: CollisionWorld
    inputs: list[RibbonPlan]
    started: float
    history: list[IterationRecord] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    iterations: int = 0
    converged: bool = True
    verify_time: float = 0.0
    qp_time: float = 0.0

    def objective(self, ribbon: RibbonPlan) -> float:
        """The ribbon's objective (rad^2); 0 for a failed one."""
        return curvature_torsion_objective(ribbon.steps, self.problem.weights)

    def valid(self, ribbons: Sequence[RibbonPlan]) -> bool:
        """Whether the plan of these exact ribbons passes the verifier."""
        clock = time.perf_counter()
        report = verify_plan(self.problem, Plan(self.problem.name, 1.0, tuple(ribbons)))
        self.verify_time += time.perf_counter() - clock
        return report.valid

    def optimize(self, current: list[RibbonPlan], active: list[int], label: str | None) -> Run:
        """One SQP run over the ``active`` ribbons, the others fixed in ``current``."""
        poses, steps = [], []
        for r, ribbon in enumerate(current):
            start = self.problem.ribbons[r].start
            if ribbon.status != SOLVED:
                poses.append(start[None])
                steps.append(np.zeros((0, 3)))
            elif r in active:
                p, s = starting_form(ribbon, start, self.problem, self.settings)
                poses.append(p)
                steps.append(s)
            else:
                poses.append(ribbon.poses)
                steps.append(ribbon.steps)
        layout = Layout([len(s) for s in steps], [r in active for r in range(len(steps))])
        terms = CostAndConstraints(
            self.problem, layout, self.world, self.world.distance, self.settings
        )
        run = Run.start(
            terms, Iterate(tuple(poses), tuple(steps)), label, self.started, self.settings
        )
        run_penalty_loop(run, self.settings)
        snap_small_angles(run, self.settings)
        self.history += run.history
        self.iterations += run.iterations
        self.converged &= run.converged
        self.qp_time += run.qp_time
        return run

    def finish(
        self, layout: Layout, iterate: Iterate, current: list[RibbonPlan]
    ) -> list[RibbonPlan]:
        """``current`` with the active ribbons replaced by the iterate's in exact form."""
        out = list(current)
        for r in layout.ribbons():
            out[r] = finished_ribbon(self.problem, r, iterate.steps[r], self.settings)
        return out

    def candidates(self, run: Run, current: list[RibbonPlan]) -> list[list[RibbonPlan]]:
        """Exact ribbon sets of the iterates worth returning: the final one if it was reached
        by a step and is feasible, then the best (least objective) earlier feasible ones."""
        final = [it for _, it in run.feasible[-1:] if it is run.iterate]
        earlier = [
            it for _, it in sorted(run.feasible, key=lambda item: item[0]) if it is not run.iterate
        ]
        chosen = [*final, *earlier[: self.settings.max_fallback_checks]]
        return [self.finish(run.terms.layout, iterate, current) for iterate in chosen]

    def choose(
        self, run: Run, current: list[RibbonPlan], active: list[int]
    ) -> tuple[list[RibbonPlan], str, bool | None]:
        """The best verified of the run's candidates, never worse than ``current``: the
        ribbons, the status and whether they passed the verifier (None: not checked)."""
        verify = self.settings.verify
        before = sum(self.objective(current[r]) for r in active)
        current_valid: bool | None = None
        for n, candidate in enumerate(self.candidates(run, current)):
            objective = sum(self.objective(candidate[r]) for r in active)
            if verify and not self.valid(candidate):
                continue
            if objective > before + 1e-12:
                if current_valid is None:
                    current_valid = self.valid(current) if verify else True
                if current_valid:
                    continue
            final = n == 0 and bool(run.feasible) and run.feasible[-1][1] is run.iterate
            return candidate, OPTIMIZED if final else FALLBACK_ITERATE, True if verify else None
        if verify and current_valid is None:
            current_valid = self.valid(current)
        return current, FALLBACK_INPUT, current_valid


def optimize(
    problem: Problem,
    initial: Sequence[InputRibbon] | None = None,
    settings: SQPSettings | None = None,
) -> SQPResult:
    """Optimize the ribbons of ``problem`` (paper Sec. V-B).

    Args:
        problem: the problem.
        initial: one entry per scenario ribbon: a :class:`~ribbonplan.plans.RibbonPlan`
            (e.g. the RRT's ``ribbons``: the solved ones are optimized, the failed ones stay
            failed with their reason, and each keeps its ``extra``), or a (T, 3) array of
            steps ``(s, k, w)`` (mm, rad, rad) integrated from the start pose, or ``None``
            (absent); ``None`` starts every ribbon from a straight line to the entry region
            (:func:`~ribbonplan.planning.sqp.discretize.straight_line`).
        settings: the settings; ``SQPSettings()`` if None.

    Returns:
        The result. The optimizer never hands back something worse than it got: the final
        iterate (re-integrated and landed on the entry plane) is returned only if it passes
        :func:`~ribbonplan.verifier.verify_plan` and its objective is not above the input's
        (unless the input itself fails the verifier); else the best verified feasible
        iterate; else the input ribbons, with the status saying so (and a logged warning).
        In sequential mode this holds ribbon by ribbon. Only iterates reached by accepted
        steps with every constraint within ``constraint_tolerance`` count as feasible; the
        last one has its turns and twists below ``snap_angle`` rounded to zero first, if it
        stays feasible.
    """
    settings = SQPSettings() if settings is None else settings
    started = time.perf_counter()
    inputs = input_ribbons(problem, initial)
    distance = sqp_distance(problem.clearance, settings.margin)
    world = CollisionWorld(problem, distance, settings.distance_cutoff)
    driver = _Driver(
        problem=problem, settings=settings, world=world, inputs=inputs, started=started
    )
    present = [r for r, ribbon in enumerate(inputs) if ribbon.status == SOLVED]
    run = _simultaneous if settings.mode == "simultaneous" else _sequential
    carried = [_carried(given) for given in initial or [None] * len(inputs)]
    return _result(driver, carried, run(driver, present), started)


def _carried(given: InputRibbon) -> dict:
    """What an input ribbon plan's ``extra`` holds from the stages before this one."""
    if not isinstance(given, RibbonPlan):
        return {}
    return {stage: dict(value) for stage, value in given.extra.items() if stage != "sqp"}


_Outcome = tuple[list[RibbonPlan], dict[int, str], bool | None]


def _simultaneous(driver: _Driver, present: list[int]) -> _Outcome:
    current = list(driver.inputs)
    if not present:
        return current, {}, None
    run = driver.optimize(current, present, None)
    final, status, valid = driver.choose(run, current, present)
    return final, dict.fromkeys(present, status), valid


def _sequential(driver: _Driver, present: list[int]) -> _Outcome:
    current = list(driver.inputs)
    statuses, valid = {}, None
    for r in planning_order(driver.problem, driver.settings.order):
        if r not in present:
            continue
        run = driver.optimize(current, [r], driver.problem.ribbons[r].name)
        current, statuses[r], valid = driver.choose(run, current, [r])
    return current, statuses, valid


def _result(driver: _Driver, carried: list[dict], outcome: _Outcome, started: float) -> SQPResult:
    problem, inputs = driver.problem, driver.inputs
    final, statuses, valid = outcome
    ribbons = tuple(
        _reported(driver, r, ribbon, carried[r], statuses.get(r)) for r, ribbon in enumerate(final)
    )
    status = _overall(statuses)
    if status == NOT_RUN:
        driver.converged = False
        driver.messages.append("SQP not run: no ribbon was solved by stage 1")
    elif status != OPTIMIZED:
        message = f"SQP returned {status.replace('_', ' ')} ribbons"
        driver.messages.append(message)
        log.warning("%s (%s)", message, problem.name)
    return SQPResult(
        ribbons=ribbons,
        status=status,
        valid=valid,
        objective_before=float(sum(driver.objective(x) for x in inputs)),
        objective=float(sum(driver.objective(x) for x in final)),
        iterations=driver.iterations,
        converged=driver.converged,
        time=time.perf_counter() - started,
        verify_time=driver.verify_time,
        qp_time=driver.qp_time,
        history=tuple(driver.history),
        messages=tuple(driver.messages),
        mode=driver.settings.mode,
    )


def _reported(
    driver: _Driver, r: int, ribbon: RibbonPlan, carried: dict, status: str | None
) -> RibbonPlan:
    """Ribbon ``r`` of the result with the earlier stages' statistics ``carried`` and its
    own (see :attr:`SQPResult.ribbons`); ``status`` is how its optimization ended (``None``:
    not optimized)."""
    spec = driver.problem.ribbons[r]
    extra: dict = dict(carried)
    if ribbon.status != SOLVED:
        return failed_ribbon(spec, ribbon.reason, extra)
    totals = ribbon.totals()
    extra["sqp"] = {
        "optimized": status in (OPTIMIZED, FALLBACK_ITERATE),
        "objective_before": driver.objective(driver.inputs[r]),
        "objective": driver.objective(ribbon),
        "total_curvature": totals.total_curvature,
        "total_torsion": totals.total_torsion,
        "steps": totals.steps,
    }
    return solved_ribbon(spec, ribbon.poses, ribbon.steps, extra)


def _overall(statuses: dict[int, str]) -> str:
    if not statuses:
        return NOT_RUN
    values = set(statuses.values())
    if values <= {OPTIMIZED}:
        return OPTIMIZED
    if len(values) == 1:
        return values.pop()
    return PARTLY_OPTIMIZED
