"""The TG-43U1 line-source dose-rate engine, vectorised with numpy.

``D(r, theta) / S_K = Lambda * G_L(r, theta) / G_L(1 cm, 90 deg) * g_L(r) * F(r, theta)`` in
cGy h^-1 U^-1 (1 U = 1 cGy cm^2 h^-1), with r in cm from the source centre and theta in degrees
from the source axis pointing to its tip (0 deg tip side, 180 deg cable side). ``g_L`` is
interpolated linearly in r and held constant below the first and beyond the last tabulated
radius; ``F`` bilinearly in (r, theta), r held constant outside its table likewise.

Inside the source (r -> 0): the line-source ``G_L`` diverges on the active segment itself
(|z| <= L/2 on the axis). A point closer than :data:`R_MIN_CM` (0.01 cm = 0.1 mm) to the active
segment is evaluated at the nearest point at distance ``R_MIN_CM`` from it (the segment is
treated as a capsule of radius 0.1 mm), so every dose rate is finite; on the transverse axis
this clamps r to at least 0.1 mm. Points at least 0.1 mm from the segment are untouched.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike

from .data import Source

#: Least distance from the active segment at which the dose rate is evaluated, in cm (0.1 mm).
R_MIN_CM = 0.01
MM_PER_CM = 10.0
#: Point-dwell pairs evaluated at once by :func:`dose_rate_matrix`: few enough that the
#: engine's temporaries (a few dozen arrays of this many floats) stay near the processor
#: (faster than one pass over 10^6 pairs; ``python -m benchmarks.dose`` times the dose-rate
#: rows of the LP), enough that the per-call cost of numpy's few dozen calls is small.
CHUNK_PAIRS = 65536


def _geometry_zy(
    z: np.ndarray, y: np.ndarray, length: float, r2: np.ndarray | None = None
) -> np.ndarray:
    """G_L in cm^-2 at axial z and perpendicular y >= 0 (cm) of a segment of ``length`` cm
    centred at the origin along z (``r2``, ``z^2 + y^2``, when the caller has it):
    ``beta / (L y)``, with ``beta = atan2(L y, r^2 - L^2/4)`` the angle the segment subtends;
    ``1 / (r^2 - L^2/4)`` on the axis beyond the tips; inf on the segment itself."""
    d = (z * z + y * y if r2 is None else r2) - length * length / 4.0
    ly = length * y
    on_axis = ~(ly > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = np.arctan2(ly, d, out=np.empty(np.shape(d)))
        factor /= ly
        if np.any(on_axis):  # rare: the axis itself, or a point source
            d = d[on_axis]
            factor[on_axis] = np.where(d > 0, 1.0 / d, np.inf)
    return factor


def geometry_factor(r_cm: ArrayLike, theta_deg: ArrayLike, length_cm: float) -> np.ndarray:
    """The line-source geometry factor ``G_L(r, theta) = beta / (L r sin theta)`` in cm^-2,
    broadcast over ``r_cm`` (cm) and ``theta_deg`` (degrees from the axis); on the axis
    (theta = 0 or 180 deg) its exact limit ``1 / (r^2 - L^2/4)`` for r > L/2, inf for
    r <= L/2 (the point lies on the segment). ``length_cm`` is L in cm; L = 0 gives the point
    source ``1 / r^2``."""
    r = np.asarray(r_cm, dtype=float)
    theta = np.radians(np.asarray(theta_deg, dtype=float))
    z = r * np.cos(theta)
    y = np.abs(r * np.sin(theta))
    if length_cm == 0:
        with np.errstate(divide="ignore"):
            return 1.0 / (r * r)
    return _geometry_zy(z, y, float(length_cm))


def radial_dose(source: Source, r_cm: ArrayLike) -> np.ndarray:
    """g_L(r), dimensionless, at ``r_cm`` (any shape, cm): linear in r between the table's
    radii, held constant below the first and beyond the last."""
    return np.interp(np.asarray(r_cm, dtype=float), source.radial_r_cm, source.radial_g)


def _buckets(values: np.ndarray, start: float, step: float) -> np.ndarray:
    """The bucket of width ``step`` from ``start`` holding each of ``values`` (>= start)."""
    return ((values - start) * (1.0 / step)).astype(np.intp)


def _bracket_index(axis: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The index i of a binary search, ``searchsorted(axis, values, "right") - 1``, clipped
    to ``[0, len(axis) - 2]``."""
    return np.clip(np.searchsorted(axis, values, side="right") - 1, 0, len(axis) - 2)


def _table(axis: np.ndarray, step: float) -> np.ndarray:
    """The bracket index of the start of every bucket of width ``step`` over ``axis``."""
    count = int(np.ceil((axis[-1] - axis[0]) / step)) + 1
    return _bracket_index(axis, axis[0] + step * np.arange(count)).astype(np.intp)


@functools.cache
def _bucket_table(key: bytes) -> tuple[np.ndarray, float, bool]:
    """For the ascending axis whose float64 bytes are ``key``: the bracket index of the start
    of every bucket of width ``step``, ``step``, and whether the table alone gives the index.

    It does with buckets as wide as the axis's least spacing when every node starts one (the
    nodes lie on a lattice, as the shipped tables' do): checked at every node and just below
    it, which suffices as both the bucket and the index only grow with the value. Otherwise
    ``step`` is half the least spacing (a bucket holds at most one node) and
    :func:`_bracket` corrects the table's index by a comparison each way."""
    axis = np.frombuffer(key)
    step = float(np.min(np.diff(axis)))
    table = _table(axis, step)
    probes = np.concatenate([axis, np.nextafter(axis[1:], -np.inf)])
    buckets = _buckets(probes, axis[0], step)
    if buckets.max() < len(table) and np.array_equal(table[buckets], _bracket_index(axis, probes)):
        return table, step, True
    return _table(axis, step / 2.0), step / 2.0, False


def _bracket(axis: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index i, weight t) with ``values ~ (1 - t) axis[i] + t axis[i + 1]``, values clipped
    to the axis; t is exactly 0 or 1 at the nodes. The index is that of a binary search
    (:func:`_bracket_index`), found in a table of buckets (:func:`_bucket_table`)."""
    values = np.clip(values, axis[0], axis[-1])
    table, step, alone = _bucket_table(np.ascontiguousarray(axis, dtype=float).tobytes())
    index = table.take(_buckets(values, axis[0], step), mode="clip")
    if not alone:
        index += (values >= axis.take(index + 1)) & (index < len(axis) - 2)
        index -= (values < axis.take(index)) & (index > 0)
    low = axis.take(index)
    return index, (values - low) / (axis.take(index + 1) - low)


def anisotropy(source: Source, r_cm: ArrayLike, theta_deg: ArrayLike) -> np.ndarray:
    """F(r, theta), dimensionless, broadcast over ``r_cm`` (cm) and ``theta_deg`` (degrees):
    bilinear in (r, theta), r held constant outside the table, theta clipped to [0, 180]."""
    r, theta = np.broadcast_arrays(
        np.asarray(r_cm, dtype=float), np.asarray(theta_deg, dtype=float)
    )
    flat = source.anisotropy.ravel()
    columns = source.anisotropy.shape[1]
    i, s = _bracket(source.anisotropy_r_cm, r)
    j, t = _bracket(source.anisotropy_theta_deg, theta)
    corner = i * columns + j  # flat index of F[i, j]; np.take is faster than F[i, j]
    near = (1.0 - t) * flat.take(corner) + t * flat.take(corner + 1)
    corner += columns
    far = (1.0 - t) * flat.take(corner) + t * flat.take(corner + 1)
    return (1.0 - s) * near + s * far


def _clamp_to_capsule(z: np.ndarray, y: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """(z, y) in cm moved to distance :data:`R_MIN_CM` from the segment |z| <= L/2 on the axis
    where they are closer (on the segment: straight out sideways); unchanged elsewhere."""
    foot = np.clip(z, -length / 2.0, length / 2.0)
    dz = z - foot
    distance = np.hypot(dz, y)
    close = distance < R_MIN_CM
    if not np.any(close):
        return z, y
    on = distance == 0
    scale = R_MIN_CM / np.where(close & ~on, distance, 1.0)
    dz = np.where(close, np.where(on, 0.0, dz * scale), dz)
    y = np.where(close, np.where(on, R_MIN_CM, y * scale), y)
    return foot + dz, y


@functools.cache
def reference_geometry_factor(length: float) -> float:
    """G_L(1 cm, 90 deg) in cm^-2 of a segment of ``length`` cm."""
    return float(_geometry_zy(np.zeros(1), np.ones(1), length)[0])


def _dose_rate_zy(
    source: Source, z: np.ndarray, y: np.ndarray, r2: np.ndarray | None = None
) -> np.ndarray:
    """Dose rate per unit S_K in cGy h^-1 U^-1 at axial ``z`` and perpendicular ``y >= 0``
    (cm, same shape; ``r2``, ``z^2 + y^2``, when the caller has it) in the source frame,
    with the r -> 0 rule of the module."""
    length = source.active_length_cm
    r2 = z * z + y * y if r2 is None else r2
    near = r2 < (length / 2.0 + R_MIN_CM) ** 2  # only these can be within R_MIN_CM
    if np.any(near):
        z, y = np.array(z, dtype=float), np.array(y, dtype=float)
        z[near], y[near] = _clamp_to_capsule(z[near], y[near], length)
        r2 = np.where(near, z * z + y * y, r2)
    r = np.sqrt(r2)
    theta = np.arctan2(y, z)
    theta *= 180.0 / np.pi
    rate = _geometry_zy(z, y, length, r2)
    rate *= source.dose_rate_constant / reference_geometry_factor(length)
    rate *= radial_dose(source, r)
    rate *= anisotropy(source, r, theta)
    return rate


def dose_rate(source: Source, r_cm: ArrayLike, theta_deg: ArrayLike) -> np.ndarray:
    """Dose rate per unit air-kerma strength, in cGy h^-1 U^-1, broadcast over ``r_cm`` (cm
    from the source centre, >= 0) and ``theta_deg`` (degrees from the axis pointing to the
    tip): ``Lambda * G_L(r, theta) / G_L(1, 90) * g_L(r) * F(r, theta)``. Points within
    :data:`R_MIN_CM` of the active segment follow the module's r -> 0 rule."""
    r, theta = np.broadcast_arrays(
        np.asarray(r_cm, dtype=float), np.asarray(theta_deg, dtype=float)
    )
    radians = np.radians(theta)
    z = r * np.cos(radians)
    y = np.abs(r * np.sin(radians))
    return _dose_rate_zy(source, z, y)


def dose_rate_matrix(
    source: Source, points: ArrayLike, positions: ArrayLike, directions: ArrayLike
) -> np.ndarray:
    """Dose rate per unit air-kerma strength of every dwell at every point, (N, M) in
    cGy h^-1 U^-1 (multiply by S_K in U and the dwell time in h for cGy).

    Args:
        points: (N, 3) dose points in mm.
        positions: (M, 3) dwell positions (source centres) in mm.
        directions: (M, 3) source axes, pointing to the tip (away from the entry); normalised
            here, so they need only be non-zero.

    Distances are converted from mm to cm for the tables; points within :data:`R_MIN_CM`
    (0.1 mm) of a dwell's active segment follow the module's r -> 0 rule. Raises
    ``ValueError`` for wrong shapes, non-finite values or zero directions.
    """
    p = _array(points, "points")
    q = _array(positions, "positions")
    u = _array(directions, "directions")
    if u.shape != q.shape:
        raise ValueError(f"directions {u.shape} must match positions {q.shape}")
    norms = np.linalg.norm(u, axis=1)
    if np.any(norms == 0):
        raise ValueError("directions must be non-zero")
    u = u / norms[:, None]
    # In cm about the dwells' centre: z by a matrix product, r^2 by the expansion of |p - q|^2
    # (about 1e-13 cm^2 from the direct differences), y from both.
    centre = q.mean(axis=0) if len(q) else np.zeros(3)
    p, q = (p - centre) / MM_PER_CM, (q - centre) / MM_PER_CM
    rates = np.empty((len(p), len(q)))
    step = max(1, CHUNK_PAIRS // max(len(q), 1))
    for start in range(0, len(p), step):
        chunk = slice(start, start + step)
        rates[chunk] = _frame_rates(source, p[chunk], q, u)
    return rates


def _frame_rates(source: Source, p: np.ndarray, q: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(n, M) dose rates (cGy h^-1 U^-1) at points ``p`` (n, 3) of dwells at ``q`` (M, 3)
    with unit axes ``u`` (M, 3), in cm about a common centre."""
    z = p @ u.T
    z -= np.einsum("mk,mk->m", q, u)
    r2 = p @ q.T
    r2 *= -2.0
    r2 += np.einsum("nk,nk->n", p, p)[:, None]
    r2 += np.einsum("mk,mk->m", q, q)[None, :]
    np.maximum(r2, 0.0, out=r2)
    y = np.sqrt(np.maximum(r2 - z * z, 0.0))
    return _dose_rate_zy(source, z, y, np.maximum(r2, z * z, out=r2))


def _array(values: ArrayLike, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must be an (n, 3) array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array
