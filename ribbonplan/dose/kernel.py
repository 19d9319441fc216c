"""The dose of a fixed set of candidate dwells, per second of dwell time (TG-43): the dose-rate
rows the dwell-time LP is built from, the dose of given dwell times, and an upper bound on
the dose far from the dwells that lets callers skip points which cannot reach a dose level.

Every value comes from :func:`ribbonplan.dose.tg43.dose_rate_matrix` (the one TG-43 engine);
:func:`rate_bound` only decides which points need it (looked up in :func:`bound_table`).
Units: mm, s, Gy, U.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .data import Source
from .tg43 import MM_PER_CM, R_MIN_CM, dose_rate_matrix, reference_geometry_factor

SECONDS_PER_HOUR = 3600.0
CGY_PER_GY = 100.0
#: Point-dwell pairs per block when a dose (or its bound) is evaluated at many points: the
#: engine's temporaries, a few (points, dwells) float64 matrices, stay about 1 MB each, within
#: the processor's caches (blocks of 20000 points, about 3.5 MB each with 22 dwells, took twice
#: as long), and the memory of a dose at a million points is that of one block.
BLOCK_PAIRS = 1 << 17
#: Spacing (mm) of the distances at which :func:`bound_table` holds :func:`rate_bound`, and
#: the distance (mm) it reaches; beyond it the bound is computed.
BOUND_STEP = 0.02
BOUND_EXTENT = 200.0


def gy_per_second(rate_matrix: np.ndarray, air_kerma_strength: float) -> np.ndarray:
    """Dose per second of dwell time in Gy s^-1, from a dose-rate matrix per U (any shape, in
    cGy h^-1 U^-1) and S_K in U: ``rate * S_K / 3600 / 100``."""
    return rate_matrix * (air_kerma_strength / SECONDS_PER_HOUR / CGY_PER_GY)


def rate_bound(source: Source, distance_mm: ArrayLike) -> np.ndarray:
    """An upper bound (cGy h^-1 U^-1) on the dose rate per unit S_K at every point at least
    ``distance_mm`` (any shape, mm) from the source's centre: ``Lambda * g_max(r) * F_max /
    G_L(1 cm, 90 deg) / (r^2 - L^2 / 4)``, with ``g_max(r)`` the largest ``g_L`` at r or
    beyond and ``F_max`` the largest ``F``; the line source's ``G_L(r, theta)`` is at most
    ``1 / (r^2 - L^2 / 4)``, its value on the axis. Infinite within ``L / 2 + R_MIN_CM``."""
    r = np.asarray(distance_mm, dtype=float) / MM_PER_CM
    half = source.active_length_cm / 2.0
    tail = np.maximum.accumulate(source.radial_g[::-1])[::-1]  # largest g_L at radius i on
    beyond = np.searchsorted(source.radial_r_cm, r, side="right")  # at most len(tail)
    g_max = np.maximum(
        np.interp(r, source.radial_r_cm, source.radial_g), np.append(tail, 0.0).take(beyond)
    )
    scale = source.dose_rate_constant * float(source.anisotropy.max())
    scale /= reference_geometry_factor(source.active_length_cm)
    with np.errstate(divide="ignore"):
        bound = scale * g_max / (r * r - half * half)
    return np.where(r > half + R_MIN_CM, bound, np.inf)


@functools.cache
def bound_table(source: Source) -> np.ndarray:
    """(K,) :func:`rate_bound` (cGy h^-1 U^-1) at ``(k - 1) * BOUND_STEP`` mm for entry k
    (at 0 for entry 0), out to :data:`BOUND_EXTENT`: entry ``floor(d / BOUND_STEP)`` bounds
    the rate at every distance d (mm) it covers, as the bound only falls with the distance
    (a whole step closer also covers the rounding of d / BOUND_STEP)."""
    count = round(BOUND_EXTENT / BOUND_STEP) + 1
    closer = np.maximum(np.arange(count) - 1, 0) * BOUND_STEP
    table = rate_bound(source, closer)
    table.flags.writeable = False
    return table


def bounded_rates(source: Source, distance_mm: np.ndarray) -> np.ndarray:
    """An upper bound (cGy h^-1 U^-1, the shape of ``distance_mm``) on the dose rate per unit
    S_K at the distances ``distance_mm`` (>= 0, mm): :func:`bound_table`'s entries, or
    :func:`rate_bound` beyond :data:`BOUND_EXTENT`. Faster than :func:`rate_bound`, a little
    looser (its value one to two steps of :data:`BOUND_STEP` mm closer)."""
    table = bound_table(source)
    index = np.minimum(distance_mm * (1.0 / BOUND_STEP), len(table)).astype(np.intp)
    rates = table.take(index, mode="clip")
    if index.size and index.max() == len(table):
        far = index == len(table)
        rates[far] = rate_bound(source, distance_mm[far])
    return rates


def distances(points: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(N, M) distances (mm) from ``points`` (N, 3) to ``positions`` (M, 3) (mm), as
    ``np.linalg.norm`` of the differences gives them, one axis at a time."""
    total = np.zeros((len(points), len(positions)))
    for axis in range(3):
        step = points[:, axis, None] - positions[None, :, axis]
        step *= step
        total += step
    return np.sqrt(total, out=total)


@dataclass(frozen=True, eq=False)
class DwellKernel:
    """M candidate dwells of one source model: where each sits and the dose it gives per second.

    Attributes:
        source: the TG-43 source model.
        positions: (M, 3) dwell positions, the source's centre (mm).
        directions: (M, 3) source axes, pointing to the tip (non-zero).
        air_kerma: S_K in U.
    """

    source: Source
    positions: np.ndarray
    directions: np.ndarray
    air_kerma: float

    @property
    def size(self) -> int:
        """M, the number of candidate dwells."""
        return len(self.positions)

    def rows(self, points: ArrayLike, dwells: np.ndarray | None = None) -> np.ndarray:
        """(N, M) dose per second of dwell time (Gy s^-1) of every dwell (or of the dwells of
        the index array ``dwells`` only) at ``points`` (N, 3) (mm)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        chosen = slice(None) if dwells is None else dwells
        positions, directions = self.positions[chosen], self.directions[chosen]
        rates = dose_rate_matrix(self.source, points, positions, directions)
        return gy_per_second(rates, self.air_kerma)

    def dose(self, points: ArrayLike, times: ArrayLike) -> np.ndarray:
        """(N,) dose (Gy) at ``points`` (N, 3) (mm) of the dwell times ``times`` (M,) (s);
        only the dwells with a time are evaluated, :data:`BLOCK_PAIRS` pairs at a time."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        times = np.asarray(times, dtype=float)
        loaded = np.flatnonzero(times > 0)
        if len(loaded) == 0 or len(points) == 0:
            return np.zeros(len(points))
        return _blocks(points, len(loaded), lambda part: self.rows(part, loaded) @ times[loaded])

    def dose_bound(self, centres: ArrayLike, radius: float, times: ArrayLike) -> np.ndarray:
        """(N,) an upper bound (Gy) on the dose of the dwell times ``times`` (M,) (s) at every
        point within ``radius`` mm of each of ``centres`` (N, 3) (mm), from
        :func:`bounded_rates`, :data:`BLOCK_PAIRS` pairs at a time."""
        centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        times = np.asarray(times, dtype=float)
        loaded = np.flatnonzero(times > 0)
        if len(loaded) == 0 or len(centres) == 0:
            return np.zeros(len(centres))
        positions, weights = self.positions[loaded], times[loaded]

        def bound(part: np.ndarray) -> np.ndarray:
            gap = distances(part, positions)
            gap -= radius
            np.maximum(gap, 0.0, out=gap)
            return gy_per_second(bounded_rates(self.source, gap) @ weights, self.air_kerma)

        return _blocks(centres, len(loaded), bound)


def _blocks(
    points: np.ndarray, dwells: int, value: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray:
    """``value(points)`` (N,) computed on blocks of ``points`` (N, 3) of :data:`BLOCK_PAIRS`
    point-dwell pairs each (``dwells`` dwells a point)."""
    block = max(1, BLOCK_PAIRS // max(dwells, 1))
    if len(points) <= block:
        return value(points)
    return np.concatenate([value(points[i : i + block]) for i in range(0, len(points), block)])
