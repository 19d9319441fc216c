"""The step bounds of the stage-2 optimizer, as hard linear constraints of the QP.

``min_step <= s <= max_step`` (mm), ``|k| <= max_curvature s`` and ``|w| <= max_torsion s``
per step, and the totals ``sum |k|``, ``sum |w|`` (rad) within their bounds through the
epigraph variables ``a_i >= |k_i|``, ``b_i >= |w_i|`` (:mod:`~ribbonplan.planning.terms.variables`).
They are linear in the steps, so the QP keeps them exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ribbonplan.planning.terms.linearization import Entries, stack_entries
from ribbonplan.planning.terms.variables import Iterate, Layout
from ribbonplan.schema import Limits
from ribbonplan.tolerances import sqp_total_bound

__all__ = ["LinearConstraints", "linear_constraints"]


@dataclass(frozen=True)
class LinearConstraints:
    """Hard linear constraints ``lower <= A d <= upper`` and bounds on d.

    Attributes:
        rows, cols, values: (nnz,) entries of A (m, n).
        lower, upper: (m,) row bounds.
        var_lower, var_upper: (n,) bounds on d itself.
    """

    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    var_lower: np.ndarray
    var_upper: np.ndarray

    @property
    def count(self) -> int:
        """Number of rows m."""
        return len(self.lower)


def linear_constraints(
    layout: Layout, iterate: Iterate, limits: Limits, min_step: float
) -> LinearConstraints:
    """The step bounds as hard constraints on the step d from the iterate.

    ``min_step <= s <= max_step`` (bounds on d), ``|k| <= max_curvature s``,
    ``|w| <= max_torsion s``, ``a_i >= |k_i|``, ``b_i >= |w_i|``, ``sum a <= total curvature``
    and ``sum b <= total torsion`` (each total its :func:`~ribbonplan.tolerances.sqp_total_bound`).
    """
    var_lower, var_upper = np.full(layout.size, -np.inf), np.full(layout.size, np.inf)
    parts, lower, upper = [], [], []
    row = 0
    for r in layout.ribbons():
        steps, base, absolute = iterate.steps[r], layout.step_base[r], layout.abs_base[r]
        var_lower[base] = min_step - steps[:, 0]
        var_upper[base] = limits.max_step - steps[:, 0]
        count = len(steps)
        for column, (bound, total) in enumerate(
            (
                (limits.max_curvature, limits.max_total_curvature),
                (limits.max_torsion, limits.max_total_torsion),
            ),
            start=1,
        ):
            block = _angle_rows(steps, base, absolute + (column - 1) * count, column, bound, total)
            (rows, cols, values), lo, hi = block
            parts.append((rows + row, cols, values))
            lower.append(lo)
            upper.append(hi)
            row += len(lo)
    rows, cols, values = stack_entries(parts)
    lower_ = np.concatenate(lower) if lower else np.zeros(0)
    upper_ = np.concatenate(upper) if upper else np.zeros(0)
    return LinearConstraints(rows, cols, values, lower_, upper_, var_lower, var_upper)


def _angle_rows(
    steps: np.ndarray,
    base: np.ndarray,
    absolute: np.ndarray,
    column: int,
    bound: float,
    total: float,
) -> tuple[Entries, np.ndarray, np.ndarray]:
    """Rows for one angle (turn: column 1, twist: column 2) of one ribbon's steps (T, 3):
    ``+-x - bound s <= 0``, ``a -+ x >= 0`` per step (4T rows) and ``sum a <= total``."""
    count = len(steps)
    s, x = steps[:, 0], steps[:, column]
    a0 = np.abs(x)
    i = np.arange(count)
    # rows 4i, 4i+1: +-dx - bound ds <= bound s0 -+ x0; rows 4i+2, 4i+3: da -+ dx >= +-x0 - a0
    sign = np.array([1.0, -1.0])
    rows = np.concatenate(
        [
            np.repeat(4 * i[:, None] + np.arange(2), 2, axis=1).ravel(),
            np.repeat(4 * i[:, None] + 2 + np.arange(2), 2, axis=1).ravel(),
            np.full(count, 4 * count),
        ]
    )
    cols = np.concatenate(
        [
            np.stack([base + column, base, base + column, base], axis=1).ravel(),
            np.stack([absolute, base + column, absolute, base + column], axis=1).ravel(),
            absolute,
        ]
    )
    values = np.concatenate(
        [
            np.tile([sign[0], -bound, sign[1], -bound], count),
            np.tile([1.0, -1.0, 1.0, 1.0], count),
            np.ones(count),
        ]
    )
    inf = np.full(count, np.inf)
    lower = np.concatenate([np.stack([-inf, -inf, x - a0, -x - a0], axis=1).ravel(), [-np.inf]])
    upper = np.concatenate(
        [
            np.stack([bound * s - x, bound * s + x, inf, inf], axis=1).ravel(),
            [sqp_total_bound(total) - a0.sum()],
        ]
    )
    return (rows, cols, values), lower, upper
