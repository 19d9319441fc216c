"""Random draws and steering of the RRT: target points and step controls, batched.

Target points come from the free implant volume (inside the implant, outside every obstacle
and, approximately, outside the ribbons planned so far), drawn many at a time and consumed one
by one; a fraction ``goal_bias`` of them come from the entry region instead, on or just beyond
its plane. Step controls are drawn ``K`` at a time within every bound; the RRT keeps the one
that ends closest to an aim point (:func:`arc_point`). Every draw comes from one numpy
Generator per stream, in batches, so a seed fixes everything. The tunings of the draws (batch
sizes, bridge pairs, the probabilities of zero and steered turns and twists) are fields of
:class:`~.settings.RRTSettings`. Lengths are millimetres, angles radians.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.planning.rrt.settings import RRTSettings
from ribbonplan.problem import Problem
from ribbonplan.schema import Limits

__all__ = [
    "ControlSampler",
    "Footprints",
    "TargetSampler",
    "Uniforms",
    "arc_point",
    "entry_points",
    "sample_controls",
    "twist_towards",
]


class Uniforms:
    """Uniform draws in [0, 1) from a generator, drawn ``batch`` rows at a time."""

    def __init__(self, rng: np.random.Generator, width: int, batch: int) -> None:
        """Rows of ``width`` draws from ``rng``, at least ``batch`` rows per draw."""
        self.rng = rng
        self.width = width
        self.batch = batch
        self._buffer = np.zeros((0, width))
        self._used = 0

    def take(self, count: int) -> np.ndarray:
        """The next ``count`` rows, shape (count, width)."""
        if self._used + count > len(self._buffer):
            self._buffer = self.rng.uniform(size=(max(self.batch, count), self.width))
            self._used = 0
        self._used += count
        return self._buffer[self._used - count : self._used]


def sample_controls(
    rng: np.random.Generator,
    count: int,
    step_length: float,
    limits: Limits,
    curvature_left: float,
    torsion_left: float,
    twist_to_target: float | None = None,
    *,
    settings: RRTSettings,
) -> np.ndarray:
    """``count`` random steps ``(s, k, w)`` (mm, rad, rad) within every bound, shape (K, 3).

    ``s = step_length``; ``|k| <= min(max_curvature * s, curvature_left)`` and
    ``|w| <= min(max_torsion * s, torsion_left)``, so a step never exceeds the totals left at
    its node. Each of ``k`` and ``w`` is zero with probability ``settings.zero_probability``;
    ``w`` is ``twist_to_target`` (clipped to its bound) with probability
    ``settings.steer_probability`` when given; otherwise each is uniform within its bound.

    Args:
        rng: the generator to draw from.
        count: number of steps K.
        step_length: ``s`` (mm), in (0, max_step].
        limits: the scenario's bounds.
        curvature_left: total curvature (rad) the node has left.
        torsion_left: total torsion (rad) the node has left.
        twist_to_target: the twist (rad) turning the node's normal towards the target.
        settings: the planner's settings (the two probabilities).
    """
    draws = rng.uniform(size=(count, 4))
    return _controls(
        draws, step_length, limits, curvature_left, torsion_left, twist_to_target, settings
    )


def _controls(
    draws: np.ndarray,
    step_length: float,
    limits: Limits,
    curvature_left: float,
    torsion_left: float,
    twist_to_target: float | None,
    settings: RRTSettings,
) -> np.ndarray:
    """The steps of :func:`sample_controls` from uniform draws (K, 4) in [0, 1)."""
    bound = np.array(
        [
            min(limits.max_curvature * step_length, max(curvature_left, 0.0)),
            min(limits.max_torsion * step_length, max(torsion_left, 0.0)),
        ]
    )
    steps = np.empty((len(draws), 3))
    steps[:, 0] = step_length
    values = steps[:, 1:]
    np.multiply(bound, 2.0 * draws[:, :2] - 1.0, out=values)
    if twist_to_target is not None:
        steer = min(max(twist_to_target, -bound[1]), bound[1])
        values[draws[:, 3] >= 1.0 - settings.steer_probability, 1] = steer
    values[draws[:, 2:] < settings.zero_probability] = 0.0
    return steps


class ControlSampler:
    """:func:`sample_controls` drawing from a buffer of uniforms refilled in batches."""

    def __init__(
        self, rng: np.random.Generator, limits: Limits, step_length: float, settings: RRTSettings
    ) -> None:
        """Draw from ``rng`` steps of length ``step_length`` (mm) within ``limits``, in batches
        and with the probabilities of ``settings``."""
        self.draws = Uniforms(rng, 4, settings.batch_size)
        self.limits = limits
        self.step_length = step_length
        self.settings = settings

    def sample(
        self,
        count: int,
        curvature_left: float,
        torsion_left: float,
        twist_to_target: float | None = None,
    ) -> np.ndarray:
        """``count`` steps (K, 3) as :func:`sample_controls` (mm, rad, rad)."""
        return _controls(
            self.draws.take(count),
            self.step_length,
            self.limits,
            curvature_left,
            torsion_left,
            twist_to_target,
            self.settings,
        )


def twist_towards(
    pose: np.ndarray, point: np.ndarray, previous: float = 0.0, *, hysteresis: float
) -> float | None:
    """The twist (rad) about the tangent of ``pose`` (4, 4) that points its normal (or the
    opposite) at ``point`` (3,) across the tangent; None if the point is on the tangent line.

    The shorter way round, in [-pi/2, pi/2], unless the other way keeps the sign of the
    ``previous`` twist (rad) and is at most ``hysteresis`` (rad,
    ``RRTSettings.twist_hysteresis``) longer than a quarter turn.
    """
    (_, n0, b0, p0), (_, n1, b1, p1), (_, n2, b2, p2) = pose[:3].tolist()
    x, y, z = point.tolist()
    d0, d1, d2 = x - p0, y - p1, z - p2
    across_n, across_b = d0 * n0 + d1 * n1 + d2 * n2, d0 * b0 + d1 * b1 + d2 * b2
    if across_n == 0.0 and across_b == 0.0:
        return None
    angle = math.atan2(across_b, across_n)
    if abs(angle) > math.pi / 2:
        angle -= math.copysign(math.pi, angle)
    other = angle - math.copysign(math.pi, angle)
    if previous * other > 0 and abs(other) <= math.pi / 2 + hysteresis:
        return other
    return angle


def arc_point(
    pose: np.ndarray, point: np.ndarray, length: float, max_curvature: float
) -> np.ndarray | None:
    """Where the reachability arc from ``pose`` to ``point`` is after ``length`` mm.

    The arc leaves ``pose`` (4, 4) along its tangent and passes through ``point`` (3,) (see
    :func:`ribbonplan.planning.rrt.tree.reachability_distance`). Aiming one step along it, rather
    than at the point, turns no sharper than the arc needs.

    Returns:
        (3,) the point on the arc, mm; ``point`` itself when it is nearer than ``length``
        along the arc; None when the arc is sharper than ``max_curvature`` (1/mm) or the point
        lies straight behind.
    """
    (t0, _, _, p0), (t1, _, _, p1), (t2, _, _, p2) = pose[:3].tolist()
    x, y, z = point.tolist()
    d0, d1, d2 = x - p0, y - p1, z - p2  # plain floats: a hot path, the same bits as numpy's
    along = d0 * t0 + d1 * t1 + d2 * t2
    a0, a1, a2 = d0 - along * t0, d1 - along * t1, d2 - along * t2
    side = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    squared = d0 * d0 + d1 * d1 + d2 * d2
    if side <= 1e-12 * math.sqrt(squared):
        if along < 0:
            return None
        return (
            point
            if along <= length
            else np.array([p0 + length * t0, p1 + length * t1, p2 + length * t2])
        )
    curvature = 2.0 * side / squared
    if curvature > max_curvature:
        return None
    if squared * math.atan2(side, along) / side <= length:
        return point
    turn = length * curvature
    sin, bend = math.sin(turn), 1.0 - math.cos(turn)
    return np.array(
        [
            p0 + (sin * t0 + bend * a0 / side) / curvature,
            p1 + (sin * t1 + bend * a1 / side) / curvature,
            p2 + (sin * t2 + bend * a2 / side) / curvature,
        ]
    )


def entry_points(
    rng: np.random.Generator, entry: EntryRegion, count: int, inset: float, depth: float
) -> np.ndarray:
    """Points (count, 3) uniform over the entry region shrunk by ``inset`` mm, at a plane
    offset uniform in [0, depth] mm (outside the implant)."""
    u = rng.uniform(size=(count, 3))
    if entry.kind == "disk":
        radius = max(entry.radius - inset, 0.0) * np.sqrt(u[:, 0])
        angle = 2.0 * math.pi * u[:, 1]
        a, b = radius * np.cos(angle), radius * np.sin(angle)
    else:
        half = np.maximum(entry.half_size - inset, 0.0)
        a, b = (2.0 * u[:, 0] - 1.0) * half[0], (2.0 * u[:, 1] - 1.0) * half[1]
    offset = np.outer(a, entry.u) + np.outer(b, entry.v) + np.outer(depth * u[:, 2], entry.normal)
    return entry.center + offset


class Footprints:
    """An approximate occupancy test for planned ribbons: boxes around their cross-sections.

    A point is occupied when, in the frame of the nearest cross-section centre, it lies within
    the spacing to the next cross-section along the tangent, and within ``thickness / 2 +
    margin`` and ``width / 2 + margin`` along the normal and binormal. Only steers sampling.
    """

    def __init__(self) -> None:
        """No ribbons."""
        self.poses = np.zeros((0, 4, 4))
        self.half = np.zeros((0, 3))
        self._tree: cKDTree | None = None

    def add(self, poses: np.ndarray, width: float, thickness: float, margin: float) -> None:
        """Add a ribbon's cross-section poses (n, 4, 4), a few mm apart or closer, in mm."""
        poses = np.asarray(poses, float)
        gaps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
        along = np.append(gaps, gaps[-1] if len(gaps) else 0.0)
        half = np.column_stack(
            [
                along,
                np.full(len(poses), thickness / 2 + margin),
                np.full(len(poses), width / 2 + margin),
            ]
        )
        self.poses = np.concatenate([self.poses, poses])
        self.half = np.concatenate([self.half, half])
        self._tree = cKDTree(self.poses[:, :3, 3])

    def occupied(self, points: np.ndarray) -> np.ndarray:
        """(n,) whether points (n, 3) in mm lie in a footprint."""
        if self._tree is None or len(points) == 0:
            return np.zeros(len(points), dtype=bool)
        _, nearest = self._tree.query(points)
        pose = self.poses[nearest]
        local = np.einsum("nij,ni->nj", pose[:, :3, :3], points - pose[:, :3, 3])
        return np.all(np.abs(local) <= self.half[nearest], axis=1)


class TargetSampler:
    """Target points for one tree, drawn in batches and consumed one at a time."""

    def __init__(
        self,
        problem: Problem,
        rng: np.random.Generator,
        settings: RRTSettings,
        depth: float,
        inset: float,
        footprints: Footprints,
    ) -> None:
        """Set up the sampler.

        Args:
            problem: the problem (implant, obstacles, entry region).
            rng: the generator of every draw.
            settings: the planner's settings: ``goal_bias`` (the fraction of targets drawn
                from the entry region), the batch sizes and the bridge test's.
            depth: how far beyond the entry plane entry targets may lie (mm).
            inset: entry targets keep this far (mm) inside the region's edge.
            footprints: the ribbons already planned, avoided approximately.
        """
        self.problem = problem
        self.rng = rng
        self.settings = settings
        self.depth = depth
        self.inset = inset
        self.footprints = footprints
        self._free = np.zeros((0, 3))
        self._entry = np.zeros((0, 3))
        self._coins = np.zeros(0)
        self._used = [0, 0, 0]  # free, entry, coins
        self._free_exhausted = False
        self._batch = settings.first_batch_size

    def next(self) -> tuple[np.ndarray, bool]:
        """One target point (3,) in mm, and whether it was drawn from the entry region."""
        if self._used[2] == len(self._coins):
            self._coins, self._used[2] = self.rng.uniform(size=self.settings.batch_size), 0
        self._used[2] += 1
        if self._free_exhausted or self._coins[self._used[2] - 1] < self.settings.goal_bias:
            return self.entry_point(), True
        if self._used[0] == len(self._free):
            self._refill()
            if self._free_exhausted:
                return self.next()
        self._used[0] += 1
        return self._free[self._used[0] - 1], False

    def entry_point(self) -> np.ndarray:
        """One target point (3,) in mm from the entry region (see :func:`entry_points`)."""
        if self._used[1] == len(self._entry):
            entry = self.problem.entry
            batch = self.settings.batch_size
            self._entry = entry_points(self.rng, entry, batch, self.inset, self.depth)
            self._used[1] = 0
        self._used[1] += 1
        return self._entry[self._used[1] - 1]

    def _refill(self) -> None:
        low, high = self.problem.implant.mesh.bounds
        settings = self.settings
        for _ in range(settings.max_empty_batches):
            points = self.rng.uniform(low, high, size=(self._batch, 3))
            pairs = settings.bridge_pairs * self._batch // settings.batch_size
            self._batch = min(2 * self._batch, settings.batch_size)
            points, bridges = points[self.free(points)], self.bridge_points(pairs)
            if len(bridges):
                points = self.rng.permutation(np.concatenate([points, bridges]))
            if len(points):
                self._free, self._used[0] = points, 0
                return
        self._free_exhausted = True

    def bridge_points(
        self, pairs: int | None = None, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Bridge-test targets (m, 3) in mm: midpoints of point pairs whose ends both lie in
        obstacles while the midpoint is free, from ``pairs`` pairs (``bridge_pairs`` if None;
        one end uniform in an obstacle's bounding box, the other offset by a normal draw of
        deviation ``bridge_scale`` mm). They mark narrow passages between obstacles, which
        uniform targets rarely hit. ``rng`` draws them (the sampler's own if None)."""
        pairs = self.settings.bridge_pairs if pairs is None else pairs
        rng = self.rng if rng is None else rng
        boxes = [shape.mesh.bounds for shape in self.problem.obstacles]
        if not boxes or pairs == 0:
            return np.zeros((0, 3))
        volumes = np.array([np.prod(high - low) for low, high in boxes])
        which = rng.choice(len(boxes), size=pairs, p=volumes / volumes.sum())
        low, high = np.stack([boxes[i] for i in which]).transpose(1, 0, 2)
        first = rng.uniform(low, high)
        second = first + rng.normal(scale=self.settings.bridge_scale, size=first.shape)
        middle = (first + second) / 2
        near = np.flatnonzero(self._in_obstacle(first) & self._in_obstacle(second))
        keep = np.zeros(len(first), dtype=bool)
        keep[near] = self.free(middle[near])
        return middle[keep]

    def _in_obstacle(self, points: np.ndarray) -> np.ndarray:
        """(n,) whether points (n, 3) in mm lie in an obstacle."""
        inside = np.zeros(len(points), dtype=bool)
        for shape in self.problem.obstacles:
            low, high = shape.mesh.bounds
            near = ~inside & np.all((points >= low) & (points <= high), axis=1)
            if near.any():
                inside[near] = shape.mesh.contains(points[near])
        return inside

    def free(self, points: np.ndarray) -> np.ndarray:
        """(n,) whether points (n, 3) in mm lie in the free implant volume (approximately
        outside the planned ribbons)."""
        keep = self.problem.depth_bound.contains(points, self.problem.implant.mesh, inscribed=True)
        keep[keep] = ~self._in_obstacle(points[keep])
        near = np.flatnonzero(keep)
        keep[near] = ~self.footprints.occupied(points[near])
        return keep
