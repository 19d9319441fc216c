"""The RRT's steering kernel: of K sampled steps from a pose, the one ending closest to an aim.

An extension samples ``K`` steps (:class:`~.sampling.ControlSampler`), integrates each at the
fractions ``j / m`` of its step (``m`` sub-pieces, enough for the sharpest candidate's hull
error, :func:`~.validity.edge_subdivision`) and keeps the one whose end is closest to the aim
point. This runs for every step an extension takes, the RRT's innermost loop, so it is
written as few numpy calls on small arrays: :func:`step_transforms` is
:func:`ribbonplan.kinematics.step_transform` with its entries computed straight into the
output (the same operations in the same order, so the same bits), and the sub-piece count
comes from the largest hull error alone (the count is monotone in it). Lengths are
millimetres, angles radians.
"""

from __future__ import annotations

import math

import numpy as np

from ribbonplan.geometry.ribbon import hull_error
from ribbonplan.lie import SMALL_ANGLE
from ribbonplan.planning.rrt.validity import MAX_HULL_ERROR

__all__ = ["best_step", "step_transforms"]

# Taylor series of sin(t)/t, (1 - cos t)/t^2 and (t - sin t)/t^3 in t^2, as in ribbonplan.lie:
# coefficients (3, 1) from the highest power down.
_SERIES = tuple(
    np.array(column)[:, None]
    for column in reversed(
        list(
            zip(
                (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880),
                (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800),
                (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800),
                strict=True,
            )
        )
    )
)


def _rodrigues(t2: np.ndarray) -> np.ndarray:
    """``(a, b, c)`` of :func:`ribbonplan.lie.rodrigues_coefficients` for squared angles (n,)
    (rad^2), shape (3, n): the closed forms, and the series below ``SMALL_ANGLE``."""
    small = t2 < SMALL_ANGLE**2
    t = np.sqrt(np.where(small, 1.0, t2))
    sin_t = np.sin(t)
    half = np.sin(0.5 * t)
    t_squared = t * t
    out = np.empty((3, len(t2)))
    np.divide(sin_t, t, out=out[0])
    np.divide(2.0 * half**2, t_squared, out=out[1])
    np.divide(t - sin_t, t_squared * t, out=out[2])
    series = np.empty((3, len(t2)))
    series[:] = _SERIES[0]  # Horner's scheme, in place, everywhere: fewer calls than a subset
    for coefficient in _SERIES[1:]:
        series *= t2
        series += coefficient
    np.copyto(out, series, where=small)
    return out


def step_transforms(steps: np.ndarray) -> np.ndarray:
    """Relative poses (n, 4, 4) of steps ``(s, k, w)`` (n, 3) (mm, rad, rad), bit for bit
    :func:`ribbonplan.kinematics.step_transform`, in fewer numpy calls."""
    s, k, w = steps[:, 0], steps[:, 1], steps[:, 2]
    kk, ww, wk = k * k, w * w, w * k
    t2 = kk + ww
    a, b, c = _rodrigues(t2)
    out = np.zeros((len(steps), 16))
    np.subtract(1.0, b * kk, out=out[:, 0])
    minus_a = -a
    np.multiply(minus_a, k, out=out[:, 1])
    np.multiply(b, wk, out=out[:, 2])
    np.multiply(s, 1.0 - c * kk, out=out[:, 3])
    np.multiply(a, k, out=out[:, 4])
    np.subtract(1.0, b * t2, out=out[:, 5])
    np.multiply(minus_a, w, out=out[:, 6])
    np.multiply(s * b, k, out=out[:, 7])
    out[:, 8] = out[:, 2]
    np.multiply(a, w, out=out[:, 9])
    np.subtract(1.0, b * ww, out=out[:, 10])
    np.multiply(s * c, wk, out=out[:, 11])
    out[:, 15] = 1.0
    return out.reshape(-1, 4, 4)


def best_step(
    pose: np.ndarray, aim: np.ndarray, controls: np.ndarray, radius: float
) -> tuple[int, np.ndarray, float]:
    """Of the steps ``controls`` (K, 3) from ``pose`` (4, 4), the one ending closest to
    ``aim`` (3,) (the first on ties).

    Args:
        pose: the node's pose, mm.
        aim: the point to end near, mm.
        controls: the candidate steps ``(s, k, w)``: mm, rad, rad.
        radius: the cross-section's corner radius (mm), for the hull errors.

    Returns:
        Its index, its poses (m, 4, 4) at the fractions ``j / m`` of the step (the last is its
        end; ``m`` sub-pieces keep the sharpest candidate's hull error within
        :data:`~.validity.MAX_HULL_ERROR`) and the hull error (mm) of those sub-pieces.
    """
    single = hull_error(controls, 1, radius)
    count = _pieces(float(single.max()))
    fractions = np.arange(1, count + 1)[:, None, None] / count
    steps = (fractions * controls).reshape(-1, 3)
    along = (pose @ step_transforms(steps)).reshape(count, len(controls), 4, 4)
    gap = along[-1, :, :3, 3] - aim
    best = int(np.argmin(np.sqrt(np.add.reduce(gap * gap, axis=1))))
    own = _pieces(float(single[best]))
    error = float(single[best]) / own**2 * (own / count) ** 2  # split into count, not own
    return best, along[:, best], error


def _pieces(single: float) -> int:
    """:func:`~.validity.edge_subdivision`'s sub-piece count of an edge whose one-piece hull
    error is ``single`` mm."""
    return max(1, math.ceil(math.sqrt(single / MAX_HULL_ERROR) - 1e-12))
