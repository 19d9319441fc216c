"""Random draws of the RRT: target points and step controls, batched.

Target points come from the free implant volume (inside the implant, outside every obstacle
and, approximately, outside the ribbons planned so far), drawn many at a time and consumed one
by one; a fraction ``goal_bias`` of them come from the entry region instead, on or just beyond
its plane. Lengths are millimetres, angles radians.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.io.schema import Limits
from ribbonplan.problem import Problem

__all__ = ["Footprints", "TargetSampler", "entry_points", "sample_controls"]

#: Candidate points drawn per batch (before rejection).
BATCH = 1024
#: Probability that a sampled turn or twist is zero.
ZERO_PROBABILITY = 0.25
#: Probability that a sampled twist repeats that of the step into the node.
REPEAT_PROBABILITY = 0.8
#: Probability that a sampled twist turns the normal towards the target.
STEER_PROBABILITY = 0.5
#: Batches drawn in a row without a single free point before giving up on free samples.
MAX_EMPTY_BATCHES = 20


def sample_controls(
    rng: np.random.Generator,
    count: int,
    step_length: float,
    limits: Limits,
    curvature_left: float,
    torsion_left: float,
    twist_towards: float | None = None,
    previous_twist: float | None = None,
) -> np.ndarray:
    """Random steps of length ``step_length`` within every bound.

    The turn ``k`` and twist ``w`` lie in ``|k| <= min(max_curvature * s, curvature_left)``
    and ``|w| <= min(max_torsion * s, torsion_left)``, so a step never exceeds the totals left
    at its node. Each is zero with probability :data:`ZERO_PROBABILITY` (uniform draws alone
    would spend about half the bound on every step and exhaust the totals long before the
    entry); the twist is ``twist_towards`` (clipped to its bound) with probability
    :data:`STEER_PROBABILITY` when given; otherwise each is uniform within its bound.

    Args:
        rng: the generator to draw from.
        count: number of steps K.
        step_length: ``s`` (mm), in (0, max_step].
        limits: the scenario's bounds.
        curvature_left: total curvature (rad) still allowed, >= 0.
        torsion_left: total torsion (rad) still allowed, >= 0.
        twist_towards: the twist (rad) that would turn the node's normal towards the target,
            or None.

    Returns:
        (K, 3) steps ``(s, k, w)``: mm, rad, rad.
    """
    bound = np.array(
        [
            min(limits.max_curvature * step_length, max(curvature_left, 0.0)),
            min(limits.max_torsion * step_length, max(torsion_left, 0.0)),
        ]
    )
    values = bound * rng.uniform(-1.0, 1.0, size=(count, 2))
    choice = rng.uniform(size=(count, 2))
    if twist_towards is not None:
        steer = float(np.clip(twist_towards, -bound[1], bound[1]))
        values[:, 1] = np.where(choice[:, 1] >= 1.0 - STEER_PROBABILITY, steer, values[:, 1])
    values = np.where(choice < ZERO_PROBABILITY, 0.0, values)
    if previous_twist is not None:
        fresh = bound[1] * rng.integers(-1, 2, size=count)
        repeat = np.clip(previous_twist, -bound[1], bound[1])
        values[:, 1] = np.where(rng.uniform(size=count) < REPEAT_PROBABILITY, repeat, fresh)
    return np.column_stack([np.full(count, step_length), values])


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
    height = depth * u[:, 2]
    return (
        entry.center + np.outer(a, entry.u) + np.outer(b, entry.v) + np.outer(height, entry.normal)
    )


class Footprints:
    """An approximate occupancy test for planned ribbons: boxes around their cross-sections.

    A point is occupied when, in the frame of the nearest cross-section centre, it lies within
    half a sample spacing along the tangent and within ``width / 2 + margin`` and
    ``thickness / 2 + margin`` along the binormal and normal. Only used to steer sampling.
    """

    def __init__(self) -> None:
        """No ribbons."""
        self.poses = np.zeros((0, 4, 4))
        self.half = np.zeros((0, 3))
        self._tree: cKDTree | None = None

    def add(self, poses: np.ndarray, width: float, thickness: float, margin: float) -> None:
        """Add a ribbon's cross-section poses (n, 4, 4) (about one per mm or finer), in mm."""
        poses = np.asarray(poses, float)
        spacing = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
        along = np.maximum(np.concatenate([spacing, spacing[-1:]]) if len(spacing) else [0.0],
                           1e-6)  # fmt: skip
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
        if self._tree is None:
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
        goal_bias: float,
        depth: float,
        footprints: Footprints,
    ) -> None:
        """Set up the sampler.

        Args:
            problem: the problem (implant, obstacles, entry region).
            rng: the generator of every draw.
            goal_bias: the fraction of targets drawn from the entry region, in [0, 1].
            depth: how far beyond the entry plane entry targets may lie (mm).
            footprints: the ribbons already planned, avoided approximately.
        """
        self.problem = problem
        self.rng = rng
        self.goal_bias = goal_bias
        self.depth = depth
        self.footprints = footprints
        self.inset = problem.clearance + min(r.thickness for r in problem.ribbons) / 2
        self._pool = np.zeros((0, 3))
        self._used = 0
        self._free_exhausted = False

    def next(self) -> tuple[np.ndarray, bool]:
        """One target point (3,) in mm, and whether it was drawn from the entry region."""
        if self._free_exhausted or self.rng.uniform() < self.goal_bias:
            return entry_points(self.rng, self.problem.entry, 1, self.inset, self.depth)[0], True
        if self._used == len(self._pool):
            self._refill()
            if self._free_exhausted:
                return self.next()
        self._used += 1
        return self._pool[self._used - 1], False

    def _refill(self) -> None:
        mesh = self.problem.implant.mesh
        for _ in range(MAX_EMPTY_BATCHES):
            points = self.rng.uniform(mesh.bounds[0], mesh.bounds[1], size=(BATCH, 3))
            points = points[self._free(points)]
            if len(points):
                self._pool, self._used = points, 0
                return
        self._free_exhausted = True

    def _free(self, points: np.ndarray) -> np.ndarray:
        """(n,) whether points (n, 3) lie in the free implant volume."""
        keep = self.problem.implant.mesh.contains(points)
        for shape in self.problem.obstacles:
            box = shape.mesh.bounds
            near = keep & np.all((points >= box[0]) & (points <= box[1]), axis=1)
            if near.any():
                keep[near] = ~shape.mesh.contains(points[near])
        near = np.flatnonzero(keep)
        keep[near] = ~self.footprints.occupied(points[near])
        return keep
