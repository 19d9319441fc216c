"""Ribbon discretisations for the stage-2 optimizer: re-sampling, straight lines, landing.

* :func:`resample` re-discretises a ribbon (an RRT path) into equal steps: the new poses are
  sampled on the old curve at equal arc lengths, and each step's ``(s, k, w)`` is the
  projection of the relative pose's logarithm onto the step model (the small remainder is
  a dynamics residual the optimizer's l1 penalty absorbs).
* :func:`straight_line` is the naive initialisation of the paper's Fig. 6b.
* :func:`clip_steps` and :func:`land_on_entry` turn steps into a ribbon that meets the
  bounds and ends exactly on the entry plane; the optimizer applies both, in that order
  (:func:`clip_and_land`), to its starting ribbons and after every step.

Steps are ``(s, k, w)``: length (mm), turn about the binormal (rad), twist about the tangent
(rad). Poses are (4, 4) ``[t n b p; 0 0 0 1]`` with positions in mm.
"""

from __future__ import annotations

import math

import numpy as np

from ribbonplan import lie
from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.kinematics import integrate, step_transform
from ribbonplan.schema import Limits

__all__ = [
    "LANDING_TOLERANCE",
    "clip_and_land",
    "clip_steps",
    "land_on_entry",
    "resample",
    "step_count",
    "steps_from_poses",
    "straight_line",
]

#: The landed ribbon's last position lies this close to the entry plane (mm).
LANDING_TOLERANCE = 1e-9


def step_count(length: float, max_step: float) -> int:
    """About ``ceil(length / max_step)`` (at least 1): equal steps of at most ``max_step`` mm."""
    return max(1, math.ceil(length / max_step - 1e-9))


def steps_from_poses(poses: np.ndarray) -> np.ndarray:
    """Least-squares steps (T, 3) between consecutive poses (T+1, 4, 4) (mm, rad, rad).

    The relative pose's twist ``(rho, phi) = log(X[i]^-1 X[i+1])`` is projected onto the step
    model ``(s, 0, 0 | w, 0, k)``: ``s = rho_x``, ``w = phi_x``, ``k = phi_z``.
    """
    relative = lie.inverse(poses[:-1]) @ poses[1:]
    twist = lie.log(relative)
    return np.stack([twist[:, 0], twist[:, 5], twist[:, 3]], axis=1)


def resample(poses: np.ndarray, steps: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Re-discretise a ribbon into ``count`` steps of equal arc length.

    Args:
        poses: (T+1, 4, 4) poses of the ribbon, mm.
        steps: (T, 3) its steps ``(s, k, w)`` (mm, rad, rad), ``s > 0``.
        count: the number of new steps (>= 1).

    Returns:
        ``(new_poses (count+1, 4, 4), new_steps (count, 3))``; the poses lie exactly on the
        old curve (first and last pose unchanged), the steps are :func:`steps_from_poses`.
    """
    lengths = steps[:, 0]
    ends = np.cumsum(lengths)
    targets = ends[-1] * np.arange(1, count) / count
    index = np.minimum(np.searchsorted(ends, targets, side="right"), len(steps) - 1)
    before = ends[index] - lengths[index]
    fraction = np.clip((targets - before) / lengths[index], 0.0, 1.0)
    inner = poses[index] @ step_transform(fraction[:, None] * steps[index])
    new_poses = np.concatenate([poses[:1], inner, poses[-1:]])
    return new_poses, steps_from_poses(new_poses)


def clip_steps(steps: np.ndarray, limits: Limits, min_step: float) -> np.ndarray:
    """Steps (T, 3) moved into the bounds: ``min_step <= s <= max_step`` (mm),
    ``|k| <= max_curvature s``, ``|w| <= max_torsion s`` and totals within their bounds
    (each total scaled down when over)."""
    s = np.clip(steps[:, 0], min_step, limits.max_step)
    k = np.clip(steps[:, 1], -limits.max_curvature * s, limits.max_curvature * s)
    w = np.clip(steps[:, 2], -limits.max_torsion * s, limits.max_torsion * s)
    k = k * min(1.0, limits.max_total_curvature / max(np.abs(k).sum(), 1e-300))
    w = w * min(1.0, limits.max_total_torsion / max(np.abs(w).sum(), 1e-300))
    return np.stack([s, k, w], axis=1)


def straight_line(start: np.ndarray, entry: EntryRegion, max_step: float) -> np.ndarray:
    """Steps (T, 3) of a straight ribbon from a start pose to the entry plane (the paper's
    naive initialisation, Fig. 6b).

    The ribbon runs along the start tangent until it meets the plane (wherever that is), in
    equal steps of at most ``max_step`` mm; if the tangent does not point towards the plane
    it runs as far as the entry centre is from the start.
    """
    p0, t0 = start[:3, 3], start[:3, 0]
    height = float(entry.plane_offset(p0))  # < 0 inside
    rate = float(t0 @ entry.normal)
    length = -height / rate if rate > 1e-3 else float(np.linalg.norm(entry.center - p0))
    count = step_count(length, max_step)
    return np.tile([length / count, 0.0, 0.0], (count, 1))


def land_on_entry(
    start: np.ndarray, steps: np.ndarray, entry: EntryRegion, limits: Limits, min_step: float
) -> np.ndarray:
    """Steps whose integration from ``start`` ends on the entry plane, by changing lengths.

    With the turn and twist angles fixed, every rotation along the ribbon is fixed and each
    step's translation is its length times a fixed vector, so the end's plane offset is
    linear in the lengths: ``h(s + ds) = h(s) + a . ds``. The least-norm change
    ``ds = lambda a``, clipped so that ``max(min_step, |k| / max_curvature,
    |w| / max_torsion) <= s + ds <= max_step`` (curvature and torsion stay within their
    bounds), is found by bisection on lambda (the clipped sum is monotone in it). If the
    bounds do not allow the plane to be reached, the steps go as far as they can.

    Args:
        start: (4, 4) start pose, mm.
        steps: (T, 3) steps ``(s, k, w)`` (mm, rad, rad), within the bounds.
        entry: the entry region.
        limits: the step bounds.
        min_step: the least step length (mm).

    Returns:
        (T, 3) steps; only the lengths differ.
    """
    steps = np.asarray(steps, float)
    if len(steps) == 0:
        return steps
    poses = integrate(start, steps)
    offset = float(entry.plane_offset(poses[-1, :3, 3]))
    if abs(offset) <= LANDING_TOLERANCE:
        return steps
    unit = step_transform(np.column_stack([np.ones(len(steps)), steps[:, 1:]]))[:, :3, 3]
    slope = np.einsum("tij,tj->ti", poses[:-1, :3, :3], unit) @ entry.normal  # (T,)
    s = steps[:, 0]
    low, high = _length_changes(steps, limits, min_step)

    def change(lam: float) -> np.ndarray:
        return np.clip(lam * slope, low, high)

    scale = 1.0 / max(float(slope @ slope), 1e-300)
    lo_lam, hi_lam = sorted((0.0, -offset * scale))
    while float(slope @ change(hi_lam)) + offset < 0 and hi_lam < 1e12:
        hi_lam = 2 * hi_lam + scale
    while float(slope @ change(lo_lam)) + offset > 0 and lo_lam > -1e12:
        lo_lam = 2 * lo_lam - scale
    for _ in range(200):
        mid = 0.5 * (lo_lam + hi_lam)
        value = float(slope @ change(mid)) + offset
        if abs(value) <= 0.1 * LANDING_TOLERANCE or hi_lam - lo_lam <= 1e-15 * abs(mid):
            break
        lo_lam, hi_lam = (mid, hi_lam) if value < 0 else (lo_lam, mid)
    landed = steps.copy()
    landed[:, 0] = s + change(mid)
    return landed


def _length_changes(
    steps: np.ndarray, limits: Limits, min_step: float
) -> tuple[np.ndarray, np.ndarray]:
    """(T,) the least and (T,) the greatest change (mm) of each step's length that keeps
    ``max(min_step, |k| / max_curvature, |w| / max_torsion) <= s <= max_step`` (never
    asking a step already past a bound to move further past it)."""
    s, k, w = steps.T
    least = np.maximum.reduce(
        [
            np.full_like(s, min_step),
            np.abs(k) / limits.max_curvature,
            np.abs(w) / limits.max_torsion,
        ]
    )
    return np.minimum(least - s, 0.0), np.maximum(limits.max_step - s, 0.0)


def clip_and_land(
    start: np.ndarray, steps: np.ndarray, entry: EntryRegion, limits: Limits, min_step: float
) -> np.ndarray:
    """Steps (T, 3) moved into the bounds (:func:`clip_steps`), then landed on the entry
    plane from ``start`` (:func:`land_on_entry`)."""
    clipped = clip_steps(steps, limits, min_step)
    return land_on_entry(start, clipped, entry, limits, min_step)
