"""The QP of one SQP iteration and the solvers that solve it.

The QP is over the step ``d`` (n,) and one slack per soft penalty group (G,): minimise
``d.(P*d)/2 + q.d + mu * sum(slacks)`` subject to rows ``lower <= A [d; slacks] <= upper``
(:func:`constraint_rows`: the trust-region box on d, slacks >= 0, the hard linear rows, the
hard terms' rows and the soft rows). Two solvers implement it, with one interface
(:class:`QPSolver`: built for a model and mu, then ``solve(box, tolerance)`` for any box,
``set_model`` for a model with the same rows):

* :class:`ClarabelQP` (the default): Clarabel's interior-point method. It reaches 1e-8 in a
  few tens of iterations whatever the conditioning, so one solve is enough (no refinement);
  a new box only changes the constraint constants, which Clarabel updates in place, keeping
  its factorisation's symbolic phase.
* :class:`OSQPQP`: OSQP's ADMM, warm-started. First-order: tight tolerances cost thousands of
  iterations, so :func:`~ribbonplan.planning.sqp.model.solve_qp` asks it for a tolerance
  relative to the objective and refines when the step looks poor.

Lengths are millimetres, angles radians, times seconds.
"""

from __future__ import annotations

import time
from typing import Protocol

import clarabel
import numpy as np
import scipy.sparse as sp

from ribbonplan.planning.sqp.settings import SQPSettings
from ribbonplan.planning.terms.linearization import Linearization
from ribbonplan.planning.terms.step_bounds import LinearConstraints
from ribbonplan.planning.terms.variables import Layout


class QPModel(Protocol):
    """What a QP is made of: the convex model of one SQP iteration
    (:class:`ribbonplan.planning.sqp.model.Model`), read only."""

    @property
    def layout(self) -> Layout:
        """The variables."""

    @property
    def hessian(self) -> np.ndarray:
        """(n,) the objective's diagonal Hessian."""

    @property
    def gradient(self) -> np.ndarray:
        """(n,) the objective's gradient."""

    @property
    def linear(self) -> LinearConstraints:
        """The hard linear constraints."""

    @property
    def terms(self) -> tuple[tuple[str, Linearization, bool], ...]:
        """(name, linearization, hard) of every constraint."""

    @property
    def box_scale(self) -> np.ndarray:
        """(n,) box per column for a box of 1."""

    @property
    def groups(self) -> int:
        """Number of penalty groups (slack variables) of the soft terms."""


__all__ = ["OSQPQP", "ClarabelQP", "QPSolver", "constraint_rows", "qp_solver"]


class QPSolver(Protocol):
    """A QP of one model and mu, solved for any trust-region box.

    Attributes:
        refines: whether a solve at a 100 times tighter tolerance can improve the step
            (first-order solvers); an interior-point solution is already tight.
        iterations: the solver's iterations so far (all solves).
        seconds: the time spent in the solver so far (s).
    """

    refines: bool
    iterations: int
    seconds: float

    def set_model(self, model: QPModel) -> None:
        """Use the constants of ``model``, a model with the same rows (a corrected one)."""

    def solve(self, box: float, tolerance: float) -> np.ndarray:
        """The step d (n,) within the box; ``tolerance`` is honoured by solvers that refine."""


def qp_solver(model: QPModel, mu: float, settings: SQPSettings) -> QPSolver:
    """The QP of ``model`` and ``mu`` in the solver ``settings.qp_solver`` names."""
    solvers = {"clarabel": ClarabelQP, "osqp": OSQPQP}
    return solvers[settings.qp_solver](model, mu, settings)


class _BoxedQP:
    """What both solvers share: the matrices of a model and the bounds of a box."""

    def __init__(self, model: QPModel, mu: float) -> None:
        n, groups = model.layout.size, model.groups
        self.n, self.model = n, model
        rows, cols, values, self.lower, self.upper = constraint_rows(model)
        self.matrix = sp.csc_matrix((values, (rows, cols)), shape=(len(self.lower), n + groups))
        self.hessian = sp.diags(np.concatenate([model.hessian, np.zeros(groups)]), format="csc")
        self.linear = np.concatenate([model.gradient, np.full(groups, mu)])
        self.iterations, self.seconds = 0, 0.0

    def set_model(self, model: QPModel) -> None:
        """Use the constants of ``model``, a model with the same rows (a corrected one)."""
        self.model = model
        _, _, _, self.lower, self.upper = constraint_rows(model)

    def bounds(self, box: float) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of every row with the box rows set for ``box``."""
        n, model = self.n, self.model
        lower, upper = self.lower.copy(), self.upper.copy()
        lower[:n] = np.maximum(model.linear.var_lower, -box * model.box_scale)
        upper[:n] = np.minimum(model.linear.var_upper, box * model.box_scale)
        lower[:n] = np.minimum(lower[:n], upper[:n])
        return lower, upper

    def step(self, x: np.ndarray | None, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """The step d (n,) of a solution ``x``, clipped to its box; zeros without one."""
        n = self.n
        if x is None or not np.all(np.isfinite(x[:n])):
            return np.zeros(n)
        return np.clip(x[:n], lower[:n], upper[:n])


class OSQPQP(_BoxedQP):
    """The QP in OSQP, set up once and re-solved in place, warm-started, for other boxes,
    tolerances and constants (the second-order correction)."""

    refines = True

    def __init__(self, model: QPModel, mu: float, settings: SQPSettings) -> None:
        super().__init__(model, mu)
        import osqp  # here, not at the top: its import is slow and Clarabel is the default

        clock = time.perf_counter()
        self.solver = osqp.OSQP()
        self.solver.setup(
            self.hessian,
            self.linear,
            self.matrix,
            self.lower,
            self.upper,
            verbose=False,
            polishing=True,
            eps_abs=settings.qp_tolerance,
            eps_rel=settings.qp_tolerance,
            max_iter=settings.qp_max_iterations,
            warm_starting=True,
        )
        self.seconds += time.perf_counter() - clock

    def solve(self, box: float, tolerance: float) -> np.ndarray:
        """The step d (n,) within the box, to ``tolerance`` (OSQP's absolute and relative)."""
        clock = time.perf_counter()
        lower, upper = self.bounds(box)
        self.solver.update(l=lower, u=upper)
        self.solver.update_settings(eps_abs=tolerance, eps_rel=tolerance)
        result = self.solver.solve(raise_error=False)
        self.iterations += int(result.info.iter)
        self.seconds += time.perf_counter() - clock
        return self.step(result.x, lower, upper)


class ClarabelQP(_BoxedQP):
    """The QP in Clarabel's conic form ``A x + s = b``, ``s`` in a zero cone (rows with
    ``lower == upper``) and a nonnegative cone (each finite ``upper``, and each finite
    ``lower`` with its row negated). Which rows are which is fixed by the model (a box only
    moves the constants), so a new box or corrected model updates ``b`` in place."""

    refines = False

    def __init__(self, model: QPModel, mu: float, settings: SQPSettings) -> None:
        super().__init__(model, mu)
        self.settings = settings
        self.solver: clarabel.DefaultSolver | None = None
        self.rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def solve(self, box: float, tolerance: float) -> np.ndarray:
        """The step d (n,) within the box, to Clarabel's ``clarabel_tolerance`` (the
        requested ``tolerance`` is for refining solvers)."""
        clock = time.perf_counter()
        lower, upper = self.bounds(box)
        rows = _cone_rows(lower, upper)
        b = np.concatenate([upper[rows[0]], upper[rows[1]], -lower[rows[2]]])
        if self.solver is None or not _same_rows(rows, self.rows):
            self.solver, self.rows = self._setup(rows, b), rows
        else:
            self.solver.update(b=b)
        solution = self.solver.solve()
        self.iterations += int(solution.iterations)
        self.seconds += time.perf_counter() - clock
        x = np.asarray(solution.x, float) if solution.x is not None else None
        return self.step(x, lower, upper)

    def _setup(self, rows: tuple[np.ndarray, ...], b: np.ndarray) -> clarabel.DefaultSolver:
        equal, upper, lower = rows
        matrix = sp.vstack(
            [self.matrix[equal], self.matrix[upper], -self.matrix[lower]], format="csc"
        )
        cones = [clarabel.ZeroConeT(len(equal)), clarabel.NonnegativeConeT(len(upper) + len(lower))]
        options = clarabel.DefaultSettings()
        options.verbose = False
        options.presolve_enable = False  # keeps every row, so that b can be updated
        tolerance = self.settings.clarabel_tolerance
        options.tol_gap_abs = options.tol_gap_rel = options.tol_feas = tolerance
        options.max_iter = self.settings.clarabel_max_iterations
        options.iterative_refinement_enable = self.settings.clarabel_refinement
        return clarabel.DefaultSolver(
            sp.triu(self.hessian, format="csc"), self.linear, matrix, b, cones, options
        )


def _cone_rows(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of the rows that are equalities, of the other rows with a finite upper bound,
    and of those with a finite lower bound."""
    equal = lower == upper
    return (
        np.flatnonzero(equal),
        np.flatnonzero(~equal & np.isfinite(upper)),
        np.flatnonzero(~equal & np.isfinite(lower)),
    )


def _same_rows(rows: tuple[np.ndarray, ...], other: tuple[np.ndarray, ...] | None) -> bool:
    return other is not None and all(np.array_equal(a, b) for a, b in zip(rows, other, strict=True))


def constraint_rows(
    model: QPModel,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Entries ``(rows, cols, values)`` and bounds ``(lower, upper)`` of the QP rows over
    (d (n), slacks (G)).

    Rows: the box on d (bounds set per solve), slacks >= 0, the hard linear rows, the hard
    terms' rows ``J d = -c``, then per soft row ``t_g - J d >= c`` (and ``t_g + J d >= -c``
    for equalities).
    """
    n, groups = model.layout.size, model.groups
    ident_n, ident_g = np.arange(n), np.arange(groups)
    rows = [ident_n, n + ident_g, n + groups + model.linear.rows]
    cols = [ident_n, n + ident_g, model.linear.cols]
    values = [np.ones(n), np.ones(groups), model.linear.values]
    lower = [np.zeros(n), np.zeros(groups), model.linear.lower]
    upper = [np.zeros(n), np.full(groups, np.inf), model.linear.upper]
    row, slack = n + groups + model.linear.count, n
    for _, lin, hard in model.terms:
        m = len(lin.constant)
        if hard:
            rows.append(row + lin.rows)
            cols.append(lin.cols)
            values.append(lin.values)
            lower.append(-lin.constant)
            upper.append(-lin.constant)
            row += m
            continue
        for sign in (1.0, -1.0) if lin.equality else (1.0,):
            rows += [row + lin.rows, row + np.arange(m)]
            cols += [lin.cols, slack + lin.group]
            values += [-sign * lin.values, np.ones(m)]
            lower.append(sign * lin.constant)
            upper.append(np.full(m, np.inf))
            row += m
        slack += lin.groups
    return (
        np.concatenate(rows),
        np.concatenate(cols),
        np.concatenate(values),
        np.concatenate(lower),
        np.concatenate(upper),
    )
