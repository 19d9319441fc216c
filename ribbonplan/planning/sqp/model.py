"""The convex model of one SQP iteration, its QP, the merit and the trust region.

Each iteration convexifies every term at the current point (:func:`convexify`) and solves
one sparse QP (:func:`solve_qp`, with the solver of :mod:`.qp` the settings name): the
objective is exact, the step bounds and the linearised dynamics are hard, every other
constraint is an l1 penalty (a slack per group, weighted by ``mu``), all inside a box trust
region. A step is accepted when the true merit
(:func:`merit`) improves by at least ``accept_ratio`` of the model's prediction
(:func:`update_trust_region`: the box grows x1.5, else shrinks x0.1). A rejected step is
re-solved once, warm-started, with each penalty's constant moved by the model's error at
the trial point (:func:`corrected_model`), before the box shrinks (Fletcher's second-order
correction against the Maratos effect).

Lengths are millimetres, angles radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ribbonplan.planning.sqp.qp import QPSolver, qp_solver
from ribbonplan.planning.sqp.settings import SQPSettings
from ribbonplan.planning.terms.collision import CollisionTerm
from ribbonplan.planning.terms.collision_world import COLLISION_KINDS, CollisionWorld
from ribbonplan.planning.terms.dynamics import Dynamics
from ribbonplan.planning.terms.entry import EntryInside, EntryPlane, ExitAngle
from ribbonplan.planning.terms.linearization import Constraint, Linearization, violation
from ribbonplan.planning.terms.objective import CurvatureTorsionCost
from ribbonplan.planning.terms.step_bounds import LinearConstraints, linear_constraints
from ribbonplan.planning.terms.variables import Iterate, Layout
from ribbonplan.problem import Problem

__all__ = [
    "CostAndConstraints",
    "Merit",
    "Model",
    "convexify",
    "corrected_model",
    "merit",
    "solve_qp",
    "update_trust_region",
]

#: The tightest tolerance :func:`solve_qp` asks a refining solver (OSQP) for.
MIN_QP_TOLERANCE = 1e-10


class CostAndConstraints:
    """The cost and the constraint terms of one optimization (one layout).

    Attributes:
        layout: the variables.
        cost: the objective.
        constraints: the dynamics (hard), then the soft entry and collision terms.
        limits, entry: the problem's step bounds and entry region.
        min_step: the least step length (mm).
        angle_scale: the box's rad per mm (``box_angle_scale``).
    """

    def __init__(
        self,
        problem: Problem,
        layout: Layout,
        world: CollisionWorld,
        distance: float,
        settings: SQPSettings,
    ) -> None:
        """The terms of ``problem`` over the active ribbons of ``layout``; ``distance`` (mm)
        is what every ribbon keeps from the entry region's edge, as ``world`` keeps it from
        everything else (:func:`~ribbonplan.tolerances.sqp_distance`)."""
        self.layout = layout
        self.cost = CurvatureTorsionCost(layout, problem.weights)
        self.constraints: list[Constraint] = [
            Dynamics(layout),
            EntryPlane(layout, problem),
            EntryInside(layout, problem, distance),
            ExitAngle(layout, problem),
            *(
                CollisionTerm(kind, layout, world, settings.vertex_window)
                for kind in COLLISION_KINDS
            ),
        ]
        self.limits, self.entry = problem.limits, problem.entry
        self.min_step = settings.min_step(problem.limits)
        self.angle_scale = settings.box_angle_scale


@dataclass(frozen=True)
class Model:
    """The convex model of the problem at an iterate, in the step d (n,).

    Attributes:
        layout: the variables.
        objective: the exact objective at d = 0 (rad^2).
        hessian, gradient: (n,) the objective changes by ``gradient.d + d.(hessian*d)/2``.
        linear: the hard linear constraints.
        terms: (name, linearization, hard) of every constraint; soft ones are l1
            penalties, hard ones (the dynamics) are kept exactly.
        box_scale: (n,) box per column for a box of 1 (inf: not boxed).
    """

    layout: Layout
    objective: float
    hessian: np.ndarray
    gradient: np.ndarray
    linear: LinearConstraints
    terms: tuple[tuple[str, Linearization, bool], ...]
    box_scale: np.ndarray

    @property
    def groups(self) -> int:
        """Number of penalty groups (slack variables) of the soft terms."""
        return sum(lin.groups for _, lin, hard in self.terms if not hard)

    def objective_at(self, d: np.ndarray) -> float:
        """The model objective (rad^2) at d."""
        return self.objective + float(self.gradient @ d + 0.5 * d @ (self.hessian * d))

    def penalties_at(self, d: np.ndarray) -> dict[str, float]:
        """Each soft term's model penalty (mm or rad) at d."""
        return {name: lin.penalty(d) for name, lin, hard in self.terms if not hard}

    def merit_at(self, d: np.ndarray, mu: float) -> float:
        """The model merit at d."""
        return self.objective_at(d) + mu * sum(self.penalties_at(d).values())


def convexify(terms: CostAndConstraints, iterate: Iterate) -> Model:
    """The convex model of every term at the iterate."""
    hessian, gradient = terms.cost.convexify(iterate)
    return Model(
        layout=terms.layout,
        objective=terms.cost.value(iterate),
        hessian=hessian,
        gradient=gradient,
        linear=linear_constraints(terms.layout, iterate, terms.limits, terms.min_step),
        terms=tuple((c.name, c.convexify(iterate), c.hard) for c in terms.constraints),
        box_scale=terms.layout.box_scale(terms.angle_scale),
    )


@dataclass(frozen=True)
class Merit:
    """The exact merit at an iterate: objective (rad^2), per-term penalties, their worst."""

    objective: float
    penalties: dict[str, float]
    max_violation: float
    mu: float

    @property
    def value(self) -> float:
        """objective + mu * sum of penalties."""
        return self.objective + self.mu * sum(self.penalties.values())


def merit(terms: CostAndConstraints, iterate: Iterate, mu: float) -> Merit:
    """The exact merit of the iterate with penalty weight mu (hard terms count only in the
    worst violation)."""
    penalties, worst = {}, 0.0
    for constraint in terms.constraints:
        values = violation(constraint.value(iterate), constraint.equality)
        if not constraint.hard:
            penalties[constraint.name] = float(values.sum())
        worst = max(worst, float(values.max(initial=0.0)))
    return Merit(terms.cost.value(iterate), penalties, worst, mu)


def solve_qp(
    model: Model, box: float, mu: float, settings: SQPSettings, qp: QPSolver | None = None
) -> tuple[np.ndarray, float, QPSolver]:
    """Solve the model's QP in a box (re-using ``qp`` when given).

    A refining solver (OSQP) solves to ``qp_tolerance``, or to ``1e-4`` times the objective
    when that is smaller (near a straight ribbon the objective is tiny, and a coarse step
    would be rejected until the box collapses). A coarse solution is poor where the objective
    is nearly flat, so when it predicts a merit improvement below ``qp_refine`` times the
    objective, the QP is solved again, warm-started, 100 times tighter. An interior-point
    solver (Clarabel) solves once, to its own tight tolerance.

    Returns:
        ``(d (n,), the model merit improvement at d, the QP object)``.
    """
    qp = qp_solver(model, mu, settings) if qp is None else qp
    old = model.merit_at(np.zeros(model.layout.size), mu)
    tolerance = max(min(settings.qp_tolerance, 1e-4 * model.objective), MIN_QP_TOLERANCE)
    d = qp.solve(box, tolerance)
    predicted = old - model.merit_at(d, mu)
    if qp.refines and predicted < max(
        settings.qp_refine * model.objective, settings.min_improvement
    ):
        fine = qp.solve(box, tolerance * 1e-2)
        better = old - model.merit_at(fine, mu)
        if better > predicted:
            d, predicted = fine, better
    return d, predicted, qp


def update_trust_region(box: float, ratio: float, settings: SQPSettings) -> tuple[float, bool]:
    """The next box and whether the step is accepted (ratio >= ``accept_ratio``)."""
    if ratio >= settings.accept_ratio:
        return min(box * settings.box_grow, settings.max_box), True
    return box * settings.box_shrink, False


def corrected_model(
    model: Model, terms: CostAndConstraints, iterate: Iterate, trial: Iterate, d: np.ndarray
) -> Model:
    """The second-order correction model: the model at ``iterate`` with each soft penalty
    group's constant moved by (exact value at ``trial``) - (model value at d), so that the
    corrected model is exact at the trial step d."""
    shifted = []
    for constraint, (name, lin, hard) in zip(terms.constraints, model.terms, strict=True):
        if hard:
            shifted.append((name, lin, hard))
            continue
        like = getattr(constraint, "values_like", None)
        exact = like(trial, iterate) if like is not None else constraint.value(trial)
        shift = np.nan_to_num(exact - lin.group_values(d), nan=0.0, posinf=0.0, neginf=0.0)
        shifted.append((name, lin.shifted(shift), hard))
    return Model(
        model.layout,
        model.objective,
        model.hessian,
        model.gradient,
        model.linear,
        tuple(shifted),
        model.box_scale,
    )
