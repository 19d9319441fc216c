"""Settings of the stage-2 optimizer (:func:`ribbonplan.planning.sqp.optimize`), frozen and
checked when made. Lengths are millimetres, angles radians, times seconds."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ribbonplan.schema import Limits
from ribbonplan.tolerances import SQP_MARGIN

__all__ = ["MODES", "QP_SOLVERS", "SQPSettings"]

#: Optimization modes.
MODES = ("simultaneous", "sequential")
#: QP solvers (:mod:`ribbonplan.planning.sqp.qp`): Clarabel's interior point, OSQP's ADMM.
QP_SOLVERS = ("clarabel", "osqp")


@dataclass(frozen=True)
class SQPSettings:
    """Settings of :func:`~ribbonplan.planning.sqp.optimize` (defaults after TrajOpt's
    ``sco`` where it has one).

    Attributes:
        mode: ``"simultaneous"`` (one QP over all ribbons) or ``"sequential"``.
        order: ribbon order in sequential mode: ``"given"``, ``"farthest"`` or ``"nearest"``
            (from the entry region, as for the RRT).
        max_iterations: convexifications allowed (per ribbon in sequential mode), >= 0.
        initial_box: initial trust-region box: mm of position or length change, and
            ``box_angle_scale`` times it in rad of rotation, turn or twist.
        box_angle_scale: rad of rotation allowed per mm of box.
        min_box: the box below which steps count as stalled.
        max_box: the largest box.
        box_grow, box_shrink: box factors after an accepted / rejected step.
        accept_ratio: least (true merit improvement) / (model improvement) to accept.
        initial_mu: initial penalty weight of the constraint violations (rad^2 per mm or
            rad). TrajOpt's 10 suits objectives of order 1 per unit of violation; here the
            objective is a few tenths of rad^2 and the constraints' multipliers are below
            0.1, so 10 only makes the QPs LP-like (OSQP much slower) and the merit reject
            good steps over tiny violations; mu still grows x10 when violations remain.
        mu_factor: factor of mu when the steps stall with violated constraints.
        max_mu_increases: how often mu may grow.
        constraint_tolerance: the largest violation (mm or rad) counted as satisfied.
        min_improvement: the least model merit improvement (rad^2) worth a step.
        min_relative_improvement: ... and the least as a fraction of the merit.
        stall_window, stall_fraction: the steps also stall when the merit fell by less than
            ``stall_fraction`` of itself over the last ``stall_window`` accepted steps.
        margin: distance (mm) kept beyond the clearance, before each piece's hull error
            (:func:`~ribbonplan.tolerances.sqp_distance`;
            :data:`~ribbonplan.tolerances.SQP_MARGIN` by default).
        distance_cutoff: contacts farther than their needed distance plus this (mm) are
            left out of the QP.
        vertex_window: piece vertices within this distance (mm) of a contact's separating
            plane get a constraint row.
        min_step_fraction: the least step length as a fraction of ``max_step``.
        resample: re-discretise each input ribbon into about length / max_step equal steps.
        time_limit: seconds for the whole optimization (inf: none; a finite limit makes the
            result depend on the machine).
        verify: check the result with the dense verifier (and fall back if it fails).
        max_fallback_checks: earlier feasible iterates verified when the final one fails.
        second_order: try a second-order correction of a rejected step before shrinking.
        qp_solver: the QP solver, one of :data:`QP_SOLVERS`. Clarabel (interior point)
            solves the SQP's QPs to 1e-8 in a fraction of OSQP's time at OSQP's tolerances.
        qp_tolerance: OSQP's absolute and relative tolerance (at most; see
            :func:`~ribbonplan.planning.sqp.model.solve_qp`).
        qp_refine: OSQP re-solves a QP 100 times tighter when it predicts a merit improvement
            below this fraction of the objective.
        qp_max_iterations: OSQP's iteration limit per QP (its iterate at the limit is still
            used: the model merit of the step decides).
        clarabel_tolerance: Clarabel's feasibility and (absolute and relative) gap tolerance.
        clarabel_max_iterations: Clarabel's iteration limit per QP (its iterate at the limit
            is still used).
        clarabel_refinement: Clarabel's iterative refinement of each linear solve. Off, a QP
            costs about a third less in as many Clarabel iterations, and the plans' objectives
            agree to about 1e-8 on every built-in scenario (``python -m benchmarks.sqp
            --sections 6``).
        snap_angle: turns and twists (rad) below this are rounded to zero at the end if the
            ribbon stays feasible (see :func:`~ribbonplan.planning.sqp.optimize`).
    """

    mode: str = "simultaneous"
    order: str = "given"
    max_iterations: int = 100
    initial_box: float = 1.0
    box_angle_scale: float = 0.1
    min_box: float = 1e-4
    max_box: float = 10.0
    box_grow: float = 1.5
    box_shrink: float = 0.1
    accept_ratio: float = 0.25
    initial_mu: float = 0.1
    mu_factor: float = 10.0
    max_mu_increases: int = 5
    constraint_tolerance: float = 1e-4
    min_improvement: float = 1e-10
    min_relative_improvement: float = 1e-5
    stall_window: int = 5
    stall_fraction: float = 5e-3
    margin: float = SQP_MARGIN
    distance_cutoff: float = 2.0
    vertex_window: float = 1.0
    min_step_fraction: float = 0.05
    resample: bool = True
    time_limit: float = math.inf
    verify: bool = True
    max_fallback_checks: int = 3
    second_order: bool = True
    qp_solver: str = "clarabel"
    qp_tolerance: float = 1e-5
    qp_refine: float = 0.05
    qp_max_iterations: int = 4000
    clarabel_tolerance: float = 1e-8
    clarabel_max_iterations: int = 200
    clarabel_refinement: bool = False
    snap_angle: float = 1e-4

    def __post_init__(self) -> None:
        """Check the values; ``ValueError`` names the first bad one."""
        checks = (
            (self.mode in MODES, f"mode must be one of {MODES}, got {self.mode!r}"),
            (self.order in ("given", "farthest", "nearest"), f"bad order {self.order!r}"),
            (self.max_iterations >= 0, "max_iterations must be >= 0"),
            (
                0 < self.min_box <= self.initial_box <= self.max_box,
                "need 0 < min_box <= initial_box <= max_box",
            ),
            (
                self.box_grow >= 1 and 0 < self.box_shrink < 1,
                "need box_grow >= 1, 0 < box_shrink < 1",
            ),
            (0 < self.accept_ratio < 1, "accept_ratio must lie in (0, 1)"),
            (self.initial_mu > 0 and self.mu_factor > 1, "need initial_mu > 0, mu_factor > 1"),
            (self.max_mu_increases >= 0, "max_mu_increases must be >= 0"),
            (self.constraint_tolerance > 0, "constraint_tolerance must be > 0"),
            (self.margin >= 0 and self.distance_cutoff > 0, "need margin >= 0, cutoff > 0"),
            (0 < self.min_step_fraction < 1, "min_step_fraction must lie in (0, 1)"),
            (self.time_limit > 0, "time_limit must be > 0"),
            (
                self.qp_solver in QP_SOLVERS,
                f"qp_solver must be one of {QP_SOLVERS}, got {self.qp_solver!r}",
            ),
            (
                0 < self.clarabel_tolerance < 1 and self.clarabel_max_iterations >= 1,
                "need 0 < clarabel_tolerance < 1 and clarabel_max_iterations >= 1",
            ),
        )
        for ok, message in checks:
            if not ok:
                raise ValueError(message)

    def min_step(self, limits: Limits) -> float:
        """The least step length (mm): ``min_step_fraction`` of ``limits.max_step``."""
        return self.min_step_fraction * limits.max_step
