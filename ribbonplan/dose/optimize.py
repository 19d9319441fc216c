"""Dwell-time optimization: a linear program on HiGHS (``scipy.optimize.linprog``).

With ``A`` the dose per second of dwell time (Gy s^-1) of every dwell (M of them) at the
tumour points (N_t) and ``B`` at the shell points just outside the tumours (N_s), the
prescription ``P`` (Gy) and the dwell times ``t`` (s), the LP is::

    minimise   w_under / (N_t P) * sum u  +  w_hot / (N_t P) * sum h
             + w_shell / (N_s P) * sum s  +  sum_k w_organ / (N_k P) * sum o_k
             + w_time / T_ref * sum t  +  w_mod / T_ref * sum |t_i - t_j|
    subject to A t + u >= P              (u: under-dose below the prescription, Gy)
               A t - h <= hot * P        (h: dose above ``hot`` x P in the tumours, Gy)
               B t - s <= shell * P      (s: dose above ``shell`` x P outside them, Gy)
               C_k t - o_k <= L_k        (o_k: dose above the limit L_k in organ k, Gy)
               t, u, h, s, o >= 0

The last sum runs over the pairs ``(i, j)`` of neighbouring dwells of a channel: a
dwell-time modulation restriction. Off by default (``w_mod = 0``), the LP's optimum is a
vertex that gives time to few dwells (6 of 192 on the demo plan); a positive ``w_mod``
spreads the times along each channel, as the modulation restrictions of clinical inverse
planning do.

``C_k`` is the dose per second at the N_k points of an organ at risk with a D2cc limit ``L_k``
(Gy). D2cc (the least dose of the hottest 2 cm^3) is a quantile, which no LP holds exactly;
the penalty on every point above ``L_k`` is its convex surrogate: it is zero exactly when the
organ's maximum is within the limit, so that D2cc then is too.

Each penalty is a mean over its points in units of the prescription, so the weights
(:class:`Weights`) compare fractions of P; the time term counts the total time in units of
``T_ref = P / mean(A)``, the time in which the mean dwell would give the mean tumour point
the prescription, so ``w_time`` is a mild preference for short treatments that keeps the LP
bounded. The dose-rate matrices are computed once, in float64, by the caller.

**Solved as its dual.** Every row ``i`` above is an elastic constraint ``g_i(t) <= c_i`` with
its own slack priced ``w_i``; written over all rows as ``D t - e <= c`` (``D`` stacks ``-A``,
``A``, ``B``, the ``C_k`` and, for the modulation, ``t_i - t_j <= 0`` and ``t_j - t_i <= 0``
per pair, each priced ``w_mod``), the dual LP is::

    minimise   c . y    subject to   -D^T y <= w_time,   0 <= y_i <= w_i

with one row per dwell (M, about 200) instead of one per point (N_t + N_t + N_s, about 16,000).
HiGHS solves it 4-5x faster (1.8 s against 8.6 s on implant-fig8's demo plan, 192 dwells and
16,268 points, ``python -m benchmarks.dose``); the dwell times are the dual's row marginals,
and both objectives agree to the solver's tolerance (strong duality).

The default weights (:class:`Weights`: under 1, hot 0.01, shell 0.01, time 0.001) make
coverage dominant: the dwell segments of ``implant-fig8`` lie 5-6 mm outside their tumours,
so the dose must fall off across each tumour by about 10x and the near side and the shell by
the dwells are necessarily far above P; heavier hot or shell weights trade V100 away (0.2 on
the shell gives V100 ~ 79 % there, 0.01 gives ~ 98 %).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linprog
from scipy.spatial import cKDTree

#: Distance (mm) around the tumours within which grid points form the shell.
DEFAULT_SHELL_MARGIN = 3.0
#: Distance (mm) from the tumour points within which grid points are not in the shell.
DEFAULT_SHELL_GAP = 0.0


@dataclass(frozen=True)
class Weights:
    """Weights and thresholds of the dwell-time LP (see the module docstring).

    Attributes:
        under: weight of the mean under-dose at tumour points (fraction of P).
        hot: weight of the mean dose above ``hot_level`` x P at tumour points.
        shell: weight of the mean dose above ``shell_level`` x P at shell points.
        organ: weight of each organ's mean dose above its D2cc limit (in units of P).
        time: weight of the total dwell time in units of ``T_ref``.
        modulation: weight of the summed time differences (in units of ``T_ref``) between
            neighbouring dwells of a channel; 0 (the default) leaves the times unrestricted.
        hot_level: the tumours' hot-spot threshold, a multiple of P (1.5: V150).
        shell_level: the shell's threshold, a multiple of P.
    """

    under: float = 1.0
    hot: float = 0.01
    shell: float = 0.01
    organ: float = 0.1
    time: float = 0.001
    modulation: float = 0.0
    hot_level: float = 1.5
    shell_level: float = 1.0


@dataclass(frozen=True)
class Optimized:
    """The result of :func:`optimize_dwell_times`.

    Attributes:
        times: (M,) dwell times in s, >= 0 (zeros when the solver failed).
        status: the solver's status code (0: optimal; ``scipy.optimize.linprog``'s codes).
        message: the solver's message.
        objective: the LP's objective (dimensionless), nan when the solver failed.
    """

    times: np.ndarray
    status: int
    message: str
    objective: float

    @property
    def success(self) -> bool:
        """Whether the LP was solved to optimality."""
        return self.status == 0


def differences(neighbours: ArrayLike, m: int) -> np.ndarray:
    """(K, M) rows ``t_i - t_j`` of the pairs ``(i, j)`` of ``neighbours`` ((K, 2) indices of
    dwells, each below ``m``); ``ValueError`` for an index out of range or a pair of one
    dwell."""
    pairs = np.asarray(neighbours, dtype=np.int64).reshape(-1, 2)
    if np.any((pairs < 0) | (pairs >= m)) or np.any(pairs[:, 0] == pairs[:, 1]):
        raise ValueError(f"neighbours must be pairs of distinct dwell indices below {m}")
    rows = np.zeros((len(pairs), m))
    rows[np.arange(len(pairs)), pairs[:, 0]] = 1.0
    rows[np.arange(len(pairs)), pairs[:, 1]] = -1.0
    return rows


def shell_points(
    tumour: ArrayLike,
    spacing: float,
    margin: float = DEFAULT_SHELL_MARGIN,
    gap: float = DEFAULT_SHELL_GAP,
) -> np.ndarray:
    """(S, 3) grid points ``spacing * (i, j, k)`` (mm) farther than ``gap`` mm from every
    tumour point but within ``margin`` mm of one: the shell just outside the tumours.

    Args:
        tumour: (N, 3) tumour points on the grid of ``spacing`` (mm).
        spacing: grid spacing (mm), > 0.
        margin: the shell's outer distance from the tumour points (mm), >= 0.
        gap: the shell's inner distance (mm), >= 0: the points closer than this, where the
            dose cannot fall below the prescription's level, are left out.
    """
    tumour = np.asarray(tumour, dtype=float).reshape(-1, 3)
    if len(tumour) == 0 or margin <= 0:
        return np.zeros((0, 3))
    index = np.rint(tumour / spacing).astype(np.int64)
    reach = int(np.ceil(margin / spacing))
    low, high = index.min(axis=0) - reach, index.max(axis=0) + reach
    axes = [np.arange(a, b + 1) for a, b in zip(low, high, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    distance, _ = cKDTree(index).query(grid, distance_upper_bound=margin / spacing + 1e-9)
    keep = (distance > gap / spacing + 1e-9) & np.isfinite(distance)
    return grid[keep] * spacing


def elastic_rows(
    a: np.ndarray,
    b: np.ndarray,
    prescription: float,
    w: Weights,
    organ_doses: Sequence[tuple[ArrayLike, float]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The dose rows ``D`` of the module docstring (one per point, Gy s^-1: ``-A``, ``A``,
    ``B``, then the ``C_k`` of the organs with points), their levels ``c`` (in units of P) and
    their slacks' prices ``w_i``; ``a`` is (N_t, M), ``b`` (N_s, M)."""
    n_t, m = a.shape
    n_s = b.shape[0]
    organs = [(np.asarray(c, dtype=float).reshape(-1, m), limit) for c, limit in organ_doses]
    organs = [(c, limit) for c, limit in organs if len(c)]
    rows = np.vstack([-a, a, b, *(c for c, _ in organs)])
    levels = np.concatenate(
        [np.full(n_t, -1.0), np.full(n_t, w.hot_level), np.full(n_s, w.shell_level)]
        + [np.full(len(c), limit / prescription) for c, limit in organs]
    )
    prices = np.concatenate(
        [
            np.full(n_t, w.under / n_t),
            np.full(n_t, w.hot / n_t),
            np.full(n_s, w.shell / max(n_s, 1)),
        ]
        + [np.full(len(c), w.organ / len(c)) for c, _ in organs]
    )
    return rows, levels, prices


def optimize_dwell_times(
    tumour_dose: ArrayLike,
    shell_dose: ArrayLike,
    prescription: float,
    weights: Weights | None = None,
    organ_doses: Sequence[tuple[ArrayLike, float]] = (),
    neighbours: ArrayLike | None = None,
) -> Optimized:
    """Dwell times (s) minimising the LP of the module docstring.

    Args:
        tumour_dose: (N_t, M) dose per second of each dwell at the tumour points, Gy s^-1.
        shell_dose: (N_s, M) the same at the shell points (N_s may be 0).
        prescription: P in Gy, > 0.
        weights: the LP's weights (:class:`Weights` by default).
        organ_doses: per organ at risk with a D2cc limit, its (N_k, M) dose per second
            (Gy s^-1) and the limit (Gy).
        neighbours: (K, 2) indices of neighbouring dwells of a channel, the pairs the
            modulation term (``weights.modulation``) restricts; none when ``None``.
    """
    w = weights or Weights()
    a = np.asarray(tumour_dose, dtype=float)
    b = np.asarray(shell_dose, dtype=float).reshape(-1, a.shape[1])
    n_t, m = a.shape
    if n_t == 0 or m == 0:
        return Optimized(np.zeros(m), 0, "nothing to optimize", 0.0)
    # Scaled variables: times in units of T_ref, doses and slacks in units of P, so that the
    # matrix's entries are about 1 (the solver's tolerances then mean the same for any P, S_K).
    t_ref = prescription / max(float(a.mean()), 1e-300)
    scale = t_ref / prescription
    rows, levels, prices = elastic_rows(a, b, prescription, w, organ_doses)
    rows = rows * scale  # dose per unit of scaled time, in units of P
    if w.modulation > 0 and neighbours is not None:
        steps = differences(neighbours, m)  # rows on the times in units of T_ref
        rows = np.vstack([rows, steps, -steps])
        levels = np.concatenate([levels, np.zeros(2 * len(steps))])
        prices = np.concatenate([prices, np.full(2 * len(steps), w.modulation)])
    result = linprog(
        levels,
        A_ub=-rows.T,
        b_ub=np.full(m, w.time),
        bounds=np.stack([np.zeros_like(prices), prices], axis=1),
        method="highs",
    )
    if result.status != 0:
        return Optimized(np.zeros(m), int(result.status), str(result.message), float("nan"))
    times = np.maximum(-result.ineqlin.marginals, 0.0) * t_ref
    return Optimized(times, int(result.status), str(result.message), -float(result.fun))
