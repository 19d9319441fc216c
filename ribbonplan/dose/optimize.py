"""Dwell-time optimization: a linear program in the manner of IPSA/HIPO, solved on HiGHS.

With the dose ``d_i`` (Gy) of the dwell times ``t`` (s) at the points of each structure and
the prescription P (Gy), the LP minimises (each term dimensionless; :class:`Weights`)::

      w_under  * mean over tumour points of (P - d)+ / P             coverage
    + w_hot    * mean over tumour points of (d - hot P)+ / P         hot spots in the tumours
    + w_normal * sum over normal-tissue points v_i (d_i - normal P)+ / (V_t P)
    + w_mucosa * sum over mucosa points a_i (d_i - mucosa P)+ / (A P)
    + w_organ  * mean over an organ's points of (d - L)+ / P         soft organ limits only
    + w_time   * sum t / T_ref
    + modulation * MODULATION_SCALE * sum |t_i - t_j| / T_ref         neighbours in a channel

subject to, for every organ at risk with a hard D2cc limit L (Gy), ``the mean dose of its
hottest 2 cm^3 <= L``: that mean is at least D2cc (the least dose of the hottest 2 cm^3), so
the constraint guarantees ``D2cc <= L``, and it is linear (Rockafellar and Uryasev's
``min_s s + sum_i v_i (d_i - s)+ / 2000 mm^3``; Romeijn et al. 2003 for dose). Normal tissue
is weighed against the tumours' volume ``V_t`` (``v_i`` the volume of point i, mm^3), the
mucosa by area (``a_i`` of its total A, mm^2). ``T_ref = P / mean`` dose rate of a dwell at
the tumour points: the time in which the mean dwell gives the mean tumour point P.

``modulation`` (0 to 1, like HIPO's dwell-time gradient restriction) restricts how much
neighbouring dwells of a channel differ; without it the optimum is a vertex that loads few
dwells (point-source loading). Times below ``min_time`` s are undeliverable: such dwells
are fixed at zero and the LP solved again, until every time is zero or at least
``min_time``.

**How it is solved.** As its dual (:mod:`ribbonplan.dose.lp`: one row per dwell), and by
generating rows of the primal: a point's row matters only where its dose passes its level, so
the LP starts with the tumours' coverage rows alone and, after each solve, adds the points
whose dose at the solution passes their level (and, for a hard limit, the organ's points in
its hottest 2 cm^3), until none does. The result is the optimum of the LP over all points.
Each point's row is counted against the ``lp_entries`` work limit before it is built.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ribbonplan.limits import check_work

from .kernel import DwellKernel
from .lp import DualLP, DualSolution

#: Weight of the modulation term per unit of :attr:`Weights.modulation`.
MODULATION_SCALE = 0.005
#: Relative slack on a level before a point outside the LP counts as passing it.
LEVEL_SLACK = 1e-6
#: Part of an organ's D2cc below which points are also added when its cap is violated.
CAP_MARGIN = 0.05
#: Most rounds of row generation (each adds rows, so it ends long before).
MAX_ROUNDS = 200


@dataclass(frozen=True)
class Weights:
    """Weights and levels of the dwell-time LP (see the module docstring).

    Attributes:
        under: weight of the tumours' mean under-dose below P.
        hot: weight of the tumours' mean dose above ``hot_level`` x P.
        normal: weight of the normal tissue's dose above ``normal_level`` x P, by volume.
        mucosa: weight of the mucosa's dose above ``mucosa_level`` x P, by area.
        organ: weight of each organ's mean dose above its D2cc limit (soft limits only).
        time: weight of the total dwell time in units of T_ref.
        modulation: the dwell-time modulation restriction, 0 (none) to 1 (each channel's
            loaded dwells nearly equal).
        hot_level: the tumours' hot-spot threshold, a multiple of P.
        normal_level: the normal tissue's threshold, a multiple of P.
        mucosa_level: the mucosa's threshold, a multiple of P.
    """

    under: float = 1.0
    hot: float = 0.003
    normal: float = 0.0005
    mucosa: float = 0.02
    organ: float = 0.1
    time: float = 0.001
    modulation: float = 0.5
    hot_level: float = 1.5
    normal_level: float = 1.0
    mucosa_level: float = 1.0


@dataclass(frozen=True, eq=False)
class Penalty:
    """An elastic term: ``sum_i prices_i * (d_i - level)+ / P`` over ``points`` (or of
    ``(level - d_i)+`` when ``under``).

    Attributes:
        name: what the points are, e.g. ``"tumours"`` (reports and errors).
        points: (N, 3) points (mm).
        level: the dose level (Gy).
        prices: (N,) each point's weight (dimensionless).
        under: the term penalises a dose below the level instead of above it.
        start: (N,) which points the LP holds from its first solve (default: all of an
            ``under`` term, none of another); the others join when their dose passes the
            level.
    """

    name: str
    points: np.ndarray
    level: float
    prices: np.ndarray
    under: bool = False
    start: np.ndarray | None = None

    def initial(self) -> np.ndarray:
        """(N,) bool: the points in the LP from its first solve."""
        if self.start is not None:
            return np.asarray(self.start, dtype=bool)
        return np.full(len(self.points), self.under)


@dataclass(frozen=True, eq=False)
class Cap:
    """A hard limit: the mean dose of the hottest ``volume`` mm^3 of ``points`` at most
    ``limit`` Gy (so the dose that volume receives at least is within it too).

    Attributes:
        name: the organ's name.
        points: (N, 3) points (mm).
        volumes: (N,) the volume each point stands for (mm^3).
        limit: the limit (Gy).
        volume: the tail's volume (mm^3), 2000 for D2cc.
    """

    name: str
    points: np.ndarray
    volumes: np.ndarray
    limit: float
    volume: float = 2000.0


@dataclass(frozen=True)
class Optimized:
    """The result of :func:`optimize_dwell_times`.

    Attributes:
        times: (M,) dwell times in s, each 0 or at least the minimum (zeros on failure).
        optimal: whether every solve reached its optimum.
        status: the solver's last status, in words.
        objective: the LP's objective (dimensionless), nan on failure.
        cap_prices: per cap (by name), how much the objective would fall per Gy the limit
            were raised: 0 where a limit does not bind.
        rows: per term (by name), how many of its points the LP ended with.
        rounds: solves of the LP.
        iterations: simplex iterations, all solves together.
        free_total: the total time (s) of the optimum before any short dwell was fixed at
            zero.
    """

    times: np.ndarray
    optimal: bool
    status: str
    objective: float
    cap_prices: dict[str, float] = field(default_factory=dict)
    rows: dict[str, int] = field(default_factory=dict)
    rounds: int = 0
    iterations: int = 0
    free_total: float = 0.0

    @property
    def binding(self) -> list[str]:
        """The caps that bind (positive price), the highest price first."""
        ranked = sorted(self.cap_prices.items(), key=lambda item: -item[1])
        return [name for name, price in ranked if price > 0]


def tail_mean(dose: ArrayLike, volumes: ArrayLike, volume: float) -> float:
    """The mean dose (Gy) of the hottest ``volume`` mm^3 of points with doses ``dose`` (N,)
    standing for ``volumes`` (N,) mm^3 each (the last point counted in part); nan when the
    points make up less than ``volume``."""
    dose, volumes = np.asarray(dose, dtype=float), np.asarray(volumes, dtype=float)
    if volumes.sum() < volume * (1 - 1e-12):
        return math.nan
    order = np.argsort(-dose, kind="stable")
    dose, volumes = dose[order], volumes[order]
    before = np.concatenate([[0.0], np.cumsum(volumes)[:-1]])
    counted = np.clip(volume - before, 0.0, volumes)
    return float(counted @ dose / volume)


class _Term:
    """One penalty or cap in the LP: which of its points the LP holds so far."""

    def __init__(self, included: np.ndarray) -> None:
        self.included = included.copy()

    def take(self, new: np.ndarray) -> np.ndarray:
        """Mark the points ``new`` (bool mask) included; their indices."""
        new = new & ~self.included
        self.included |= new
        return np.flatnonzero(new)


class _Generation:
    """The LP and the points it holds, grown by :meth:`add_passing`."""

    def __init__(self, kernel, penalties, caps, prescription, weights, neighbours) -> None:
        self.kernel, self.prescription = kernel, prescription
        self.penalties, self.caps = list(penalties), list(caps)
        self.terms = [_Term(p.initial()) for p in self.penalties]
        starts = [np.flatnonzero(t.included) for t in self.terms]
        self.entries = 0
        self._reserve(sum(len(index) for index in starts))
        first = [kernel.rows(p.points[i]) for p, i in zip(self.penalties, starts, strict=True)]
        coverage = [r for p, r in zip(self.penalties, first, strict=True) if p.under and r.size]
        mean = float(np.mean(np.vstack(coverage))) if coverage else 0.0
        self.t_ref = prescription / max(mean, 1e-300)
        self.scale = self.t_ref / prescription  # Gy per s -> P per unit of T_ref
        self.lp = DualLP(kernel.size, weights.time)
        for penalty, index, rows in zip(self.penalties, starts, first, strict=True):
            if len(index):
                self._add_penalty_rows(penalty, index, rows)
        self.cap_terms = [_Term(np.zeros(len(c.points), dtype=bool)) for c in self.caps]
        for cap in self.caps:
            self.lp.add_cap(cap.limit / prescription)
        price = weights.modulation * MODULATION_SCALE
        if price > 0 and neighbours is not None and len(neighbours):
            self.lp.add_pairs(neighbours, price)

    def _reserve(self, points: int) -> None:
        """Count ``points`` more points' entries in the LP (a dense row of every dwell, and
        one more), refusing them past the ``lp_entries`` work limit before they are built."""
        total = self.entries + points * (self.kernel.size + 1)
        check_work(
            "lp_entries",
            total,
            "coverage.grid",
            f"entries in the dwell-time LP (its points x {self.kernel.size:,} candidate dwells)",
            "a coarser coverage.grid, smaller organs or a larger step",
        )
        self.entries = total

    def _add_penalty_rows(self, penalty: Penalty, index: np.ndarray, rows=None) -> None:
        rows = self.kernel.rows(penalty.points[index]) if rows is None else rows
        levels = np.full(len(index), penalty.level / self.prescription)
        self.lp.add_points(rows * self.scale, levels, penalty.prices[index], penalty.under)

    def add_passing(self, times: np.ndarray) -> int:
        """Add the points outside the LP whose dose of ``times`` (s) passes their level, and
        the hottest points of every violated cap; how many were added."""
        added = 0
        for penalty, term in zip(self.penalties, self.terms, strict=True):
            index = term.take(self._passing(penalty, ~term.included, times))
            if len(index):
                self._reserve(len(index))
                self._add_penalty_rows(penalty, index)
            added += len(index)
        for k, (cap, term) in enumerate(zip(self.caps, self.cap_terms, strict=True)):
            added += self._grow_cap(k, cap, term, times)
        return added

    def _passing(self, penalty: Penalty, outside: np.ndarray, times: np.ndarray) -> np.ndarray:
        """(N,) bool: the points of ``outside`` whose dose of ``times`` passes the level of
        ``penalty``; above a level, only those whose dose bound passes it are evaluated."""
        slack = penalty.level * LEVEL_SLACK
        candidates = np.flatnonzero(outside)
        if not penalty.under and len(candidates):
            bound = self.kernel.dose_bound(penalty.points[candidates], 0.0, times)
            candidates = candidates[bound > penalty.level + slack]
        dose = self.kernel.dose(penalty.points[candidates], times)
        passing = np.zeros(len(outside), dtype=bool)
        passing[candidates] = (
            dose < penalty.level - slack if penalty.under else dose > penalty.level + slack
        )
        return passing

    def result(
        self, solution: DualSolution, times: np.ndarray, rounds: int, iterations: int, free: float
    ) -> Optimized:
        """The :class:`Optimized` of the last solve, with the times ``times`` (s)."""
        caps, penalties = self.caps, self.penalties
        rows = {p.name: int(t.included.sum()) for p, t in zip(penalties, self.terms, strict=True)}
        rows |= {c.name: int(t.included.sum()) for c, t in zip(caps, self.cap_terms, strict=True)}
        return Optimized(
            times=times,
            optimal=True,
            status=solution.status,
            objective=solution.objective,
            cap_prices={  # mu_k is per unit of P
                cap.name: float(price) / self.prescription
                for cap, price in zip(caps, solution.cap_prices, strict=True)
            },
            rows=rows,
            rounds=rounds,
            iterations=iterations,
            free_total=free,
        )

    def _grow_cap(self, k: int, cap: Cap, term: _Term, times: np.ndarray) -> int:
        dose = self.kernel.dose(cap.points, times)
        if not tail_mean(dose, cap.volumes, cap.volume) > cap.limit * (1 + LEVEL_SLACK):
            return 0
        order = np.argsort(-dose, kind="stable")
        reached = np.searchsorted(np.cumsum(cap.volumes[order]), cap.volume)
        threshold = dose[order[min(reached, len(order) - 1)]] * (1 - CAP_MARGIN)
        index = term.take(dose >= threshold)
        if len(index):
            self._reserve(len(index))
            rows = self.kernel.rows(cap.points[index]) * self.scale
            self.lp.add_cap_points(k, rows, cap.volumes[index] / cap.volume)
        return len(index)


def optimize_dwell_times(
    kernel: DwellKernel,
    penalties: Sequence[Penalty],
    prescription: float,
    weights: Weights | None = None,
    caps: Sequence[Cap] = (),
    neighbours: ArrayLike | None = None,
    min_time: float = 0.0,
) -> Optimized:
    """Dwell times (s) of the ``kernel``'s dwells minimising the LP of the module docstring.

    Args:
        kernel: the candidate dwells and their dose per second.
        penalties: the LP's elastic terms; those with ``under`` set are the tumours'
            coverage, whose mean dose rate at their starting points sets T_ref (none:
            nothing to optimize, zeros).
        prescription: P in Gy, > 0.
        weights: the time and modulation weights (the others are in ``penalties``).
        caps: the hard limits.
        neighbours: (K, 2) indices of neighbouring dwells of a channel (modulation).
        min_time: the least deliverable dwell time (s); shorter ones are set to zero.
    """
    weights = weights or Weights()
    m = kernel.size
    if m == 0 or not any(p.under and p.initial().any() for p in penalties):
        return Optimized(
            times=np.zeros(m), optimal=True, status="nothing to optimize", objective=0.0
        )
    generation = _Generation(kernel, penalties, caps, prescription, weights, neighbours)
    fixed = np.zeros(m, dtype=bool)
    rounds = iterations = 0
    free_total = math.nan
    while rounds < MAX_ROUNDS:
        solution = generation.lp.solve()
        rounds, iterations = rounds + 1, iterations + solution.iterations
        if not solution.optimal:
            return Optimized(
                times=np.zeros(m),
                optimal=False,
                status=solution.status,
                objective=math.nan,
                rounds=rounds,
            )
        times = np.where(fixed, 0.0, solution.tau * generation.t_ref)
        times[times < 1e-9 * generation.t_ref] = 0.0
        if generation.add_passing(times):
            continue
        if not fixed.any():
            free_total = float(times.sum())
        short = (times > 0) & (times < min_time)
        if not short.any():
            break
        fixed |= short
        generation.lp.fix_zero(np.flatnonzero(short))
    return generation.result(solution, times, rounds, iterations, free_total)
