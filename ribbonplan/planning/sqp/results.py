"""What the stage-2 optimizer hands back: its ribbons, its statistics and the plan of both.

Lengths are millimetres, angles radians, times seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

from ribbonplan.plans import Plan, RibbonPlan
from ribbonplan.problem import Problem
from ribbonplan.status import OPTIMIZED

__all__ = ["IterationRecord", "SQPResult"]


@dataclass(frozen=True)
class IterationRecord:
    """One trust-region step (figures in rad^2 for objective and merit, mm or rad else).

    Attributes:
        iteration: the convexification this step belongs to (1-based).
        ribbon: the ribbon optimized (sequential mode), or ``None`` (all).
        objective: objective at the iterate after the step (the old one if rejected).
        max_violation: largest constraint violation there.
        merit: objective + mu * penalties there.
        model_improvement, exact_improvement: predicted and true merit decrease.
        ratio: their ratio.
        box: the box the step was solved in.
        mu: the penalty weight.
        accepted: whether the step was taken.
        qp_iterations: QP solver iterations spent on this step (refinement and second-order
            correction included).
        time: seconds since the start of :func:`~ribbonplan.planning.sqp.optimize`.
    """

    iteration: int
    ribbon: str | None
    objective: float
    max_violation: float
    merit: float
    model_improvement: float
    exact_improvement: float
    ratio: float
    box: float
    mu: float
    accepted: bool
    qp_iterations: int
    time: float


@dataclass(frozen=True)
class SQPResult:
    """The optimizer's outcome.

    Attributes:
        ribbons: one plan ribbon per scenario ribbon, in the scenario's order: the returned
            ribbon (``"solved"``) or, without an input ribbon (the RRT failed), a
            ``"failed"`` one with the reason. Each one's ``extra`` holds what its input ribbon
            plan's held (``"rrt"``, the RRT's statistics, when it started from the RRT's
            ribbons) and, when solved, ``"sqp"``:
            ``optimized`` (False when the input ribbon was returned), ``objective_before``
            and ``objective`` (rad^2, of the input and the returned ribbon),
            ``total_curvature``, ``total_torsion`` (rad) and ``steps``.
        status: :data:`OPTIMIZED`, :data:`PARTLY_OPTIMIZED`, :data:`FALLBACK_ITERATE` or
            :data:`FALLBACK_INPUT`; :data:`NOT_RUN` (``converged`` False) when no ribbon was
            solved by stage 1.
        valid: whether the returned ribbons passed the verifier (``None``: not checked).
        objective_before, objective: summed objective (rad^2) of the input and the result.
        iterations: convexifications run (all ribbons).
        converged: whether every optimization ended with its constraints satisfied and its
            steps stalled (rather than at an iteration or time limit).
        time: seconds of the whole call, verification included.
        verify_time: seconds spent in the verifier.
        qp_time: seconds spent in the QP solver (set-up included).
        history: every trust-region step.
        messages: warnings (fallbacks, limits hit).
        mode: the mode used.
    """

    ribbons: tuple[RibbonPlan, ...]
    status: str
    valid: bool | None
    objective_before: float
    objective: float
    iterations: int
    converged: bool
    time: float
    verify_time: float
    qp_time: float
    history: tuple[IterationRecord, ...]
    messages: tuple[str, ...]
    mode: str

    @property
    def fell_back(self) -> bool:
        """Whether some ribbon is not the optimizer's final iterate."""
        return self.status != OPTIMIZED

    def to_plan(
        self, problem: Problem, delta: float = 1.0, earlier_stages: dict | None = None
    ) -> Plan:
        """The plan (``ribbonplan/plan-1``) of these ribbons, with the stages' figures.

        The ribbons carry their statistics (see ``ribbons``); the plan's
        ``extra["stages"]`` holds ``earlier_stages`` (e.g. ``{"rrt": ...}``, the RRT's
        :meth:`~ribbonplan.planning.rrt.RRTResult.stage_summary`) then the optimizer's.
        Wall-clock times are left out so that a plan is reproducible byte for byte; they are
        in the result objects.
        """
        stages: dict = dict(earlier_stages or {})
        stages["sqp"] = {
            "mode": self.mode,
            "status": self.status,
            "valid": self.valid,
            "iterations": self.iterations,
            "converged": self.converged,
            "objective_before": self.objective_before,
            "objective": self.objective,
        }
        return Plan(problem.name, delta, self.ribbons, {"stages": stages})
