"""The objective of the stage-2 optimizer (paper Sec. V-B, eq. 8).

``alpha_kappa sum k^2 + alpha_tau sum w^2`` (rad^2) over every step's turn ``k`` and twist
``w``: :func:`curvature_torsion_objective` computes it for one ribbon, and every figure of
it (the optimizer's merit, the objectives before and after in the result and the plan) comes
from there. :class:`CurvatureTorsionCost` is the cost term of the QP, exactly quadratic in
the steps.
"""

from __future__ import annotations

import numpy as np

from ribbonplan.planning.terms.variables import Iterate, Layout
from ribbonplan.schema import Weights

__all__ = ["CurvatureTorsionCost", "curvature_torsion_objective"]


def curvature_torsion_objective(steps: np.ndarray, weights: Weights) -> float:
    """``alpha_kappa sum k^2 + alpha_tau sum w^2`` (rad^2) of one ribbon's steps (T, 3)
    ``(s, k, w)``; 0 for no steps."""
    steps = np.asarray(steps, float)
    return float(
        weights.curvature * (steps[:, 1] ** 2).sum() + weights.torsion * (steps[:, 2] ** 2).sum()
    )


class CurvatureTorsionCost:
    """The objective (rad^2) of the active ribbons of a layout, exactly quadratic in the
    steps."""

    name = "objective"

    def __init__(self, layout: Layout, weights: Weights) -> None:
        """Cost over the active ribbons of ``layout`` with ``weights`` (alpha_kappa, alpha_tau)."""
        self.layout, self.weights = layout, weights
        self.alpha = np.array([weights.curvature, weights.torsion])

    def value(self, iterate: Iterate) -> float:
        """The objective (rad^2) at the iterate."""
        ribbons = self.layout.ribbons()
        return float(
            sum(curvature_torsion_objective(iterate.steps[r], self.weights) for r in ribbons)
        )

    def convexify(self, iterate: Iterate) -> tuple[np.ndarray, np.ndarray]:
        """``(P, q)``, each (n,): the change of the objective is ``q.d + d.(P*d)/2`` exactly."""
        diagonal, linear = np.zeros(self.layout.size), np.zeros(self.layout.size)
        for r in self.layout.ribbons():
            cols = self.layout.step_base[r][:, None] + np.array([1, 2])
            diagonal[cols] = 2.0 * self.alpha
            linear[cols] = 2.0 * self.alpha * iterate.steps[r][:, 1:]
        return diagonal, linear
