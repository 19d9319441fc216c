"""Linear models of the stage-2 optimizer's constraints, TrajOpt-style.

Every constraint is a small object (:class:`Constraint`) with ``name``, ``equality``,
``hard``, ``value(iterate)`` (one value per penalty group: ``h`` for equalities, ``g <= 0``
for inequalities) and ``convexify(iterate)`` (a :class:`Linearization` in the variables of
:mod:`~ribbonplan.planning.terms.variables`); the optimizer alone turns soft ones into l1
penalties. The helpers below assemble the sparse rows the terms are made of.

All lengths are mm, angles rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from ribbonplan.planning.terms.variables import Iterate

__all__ = [
    "Constraint",
    "Entries",
    "Linearization",
    "group_violation",
    "linearization_of",
    "pose_gradient",
    "sparse_entries",
    "stack_entries",
    "violation",
]

#: Sparse matrix entries ``(rows, cols, values)``, each (nnz,).
Entries = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Linearization:
    """Rows ``constant + J d`` of a linearised constraint, grouped into penalties.

    An equality's penalty is ``sum |row|`` (one row per group); an inequality's is
    ``sum over groups of max(0, max of its rows)``.

    Attributes:
        rows, cols, values: (nnz,) the entries of the sparse J (m, n).
        constant: (m,) row values at d = 0.
        group: (m,) the penalty group of each row, in ``range(groups)``.
        groups: number of groups.
        equality: whether the rows are equalities.
    """

    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray
    constant: np.ndarray
    group: np.ndarray
    groups: int
    equality: bool

    def evaluate(self, d: np.ndarray) -> np.ndarray:
        """(m,) row values at the step d (n,)."""
        out = self.constant.copy()
        np.add.at(out, self.rows, self.values * d[self.cols])
        return out

    def group_values(self, d: np.ndarray) -> np.ndarray:
        """(groups,) the model's group values at d: the row for an equality, the largest row
        (or -inf) for an inequality."""
        rows = self.evaluate(d)
        if self.equality:
            return rows
        out = np.full(self.groups, -np.inf)
        np.maximum.at(out, self.group, rows)
        return out

    def shifted(self, shift: np.ndarray) -> Linearization:
        """The same rows with each group's constants moved by ``shift`` (groups,)."""
        constant = self.constant + shift[self.group]
        return Linearization(
            self.rows, self.cols, self.values, constant, self.group, self.groups, self.equality
        )

    def penalty(self, d: np.ndarray) -> float:
        """The l1 penalty of the model at the step d (n,) (mm or rad)."""
        violations = group_violation(self.evaluate(d), self.group, self.groups, self.equality)
        return float(violations.sum())


def group_violation(rows: np.ndarray, group: np.ndarray, groups: int, equality: bool) -> np.ndarray:
    """(groups,) violation per group of row values (m,): |h| or max(0, max g)."""
    if equality:
        return np.abs(rows)
    out = np.zeros(groups)
    np.maximum.at(out, group, rows)
    return out


def violation(values: np.ndarray, equality: bool) -> np.ndarray:
    """Violation of exact constraint values: |h| for equalities, max(g, 0) for inequalities."""
    return np.abs(values) if equality else np.maximum(values, 0.0)


class Constraint(Protocol):
    """A constraint term: its exact values and its linear model at an iterate."""

    #: The term's name in the merit's per-term table.
    name: str
    #: Whether its values are equalities ``h = 0`` (else inequalities ``g <= 0``).
    equality: bool
    #: Whether the QP keeps its linear model exactly (else it is an l1 penalty).
    hard: bool

    def value(self, iterate: Iterate) -> np.ndarray:
        """One exact value per penalty group (mm or rad)."""
        ...

    def convexify(self, iterate: Iterate) -> Linearization:
        """The linear model at the iterate, in the QP step d."""
        ...


def sparse_entries(row: np.ndarray, base: np.ndarray, blocks: np.ndarray) -> Entries:
    """Sparse entries of blocks (K, R, C) placed at rows ``row + 0..R-1`` and columns
    ``base + 0..C-1`` (K,); blocks whose base is -1 (fixed variables) are dropped."""
    keep = base >= 0
    row, base, blocks = row[keep], base[keep], blocks[keep]
    k, r, c = blocks.shape
    rows = np.broadcast_to(row[:, None, None] + np.arange(r)[:, None], (k, r, c))
    cols = np.broadcast_to(base[:, None, None] + np.arange(c), (k, r, c))
    return rows.ravel(), cols.ravel(), blocks.ravel()


def stack_entries(parts: list[Entries]) -> Entries:
    """The entries of all parts, in order."""
    if not parts:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    return tuple(np.concatenate(a) for a in zip(*parts, strict=True))  # type: ignore[return-value]


def linearization_of(
    parts: list[Entries],
    constant: np.ndarray,
    group: np.ndarray | None,
    groups: int | None,
    equality: bool,
) -> Linearization:
    """The linearization with entries ``parts`` and row constants (m,); ``group`` and
    ``groups`` ``None`` give each row its own penalty group."""
    rows, cols, values = stack_entries(parts)
    group = np.arange(len(constant)) if group is None else group
    groups = len(constant) if groups is None else groups
    return Linearization(rows, cols, values, np.asarray(constant, float), group, groups, equality)


def pose_gradient(vectors: np.ndarray, lever: np.ndarray) -> np.ndarray:
    """(K, 1, 6) gradient rows ``[e ; lever x e]`` of ``e . x`` for points x = p + lever moved
    by a local increment about p (vectors, lever (K, 3))."""
    return np.concatenate([vectors, np.cross(lever, vectors)], axis=1)[:, None, :]
