"""Where the ribbons end: on the entry plane, inside the entry region, within the exit angle.

Three soft constraint terms of the stage-2 optimizer on the last pose of each active ribbon
(:class:`EntryPlane`, :class:`EntryInside`, :class:`ExitAngle`), linear in its increment
(:mod:`~ribbonplan.planning.terms.variables`). Lengths are mm, angles rad.
"""

from __future__ import annotations

import math

import numpy as np

from ribbonplan.geometry.ribbon import cross_section_corners
from ribbonplan.planning.terms.linearization import (
    Linearization,
    linearization_of,
    pose_gradient,
    sparse_entries,
)
from ribbonplan.planning.terms.variables import Iterate, Layout
from ribbonplan.problem import Problem
from ribbonplan.tolerances import SQP_EXIT_COSINE_MARGIN

__all__ = ["EntryInside", "EntryPlane", "ExitAngle"]


class EntryPlane:
    """Equality: the last position of each active ribbon lies on the entry plane (mm)."""

    name = "entry plane"
    equality = True
    hard = False

    def __init__(self, layout: Layout, problem: Problem) -> None:
        """For the active ribbons of ``layout`` in ``problem``."""
        self.layout, self.entry = layout, problem.entry

    def value(self, iterate: Iterate) -> np.ndarray:
        """(R_active,) plane offsets of the last positions (mm, > 0 outside)."""
        last = np.array([iterate.poses[r][-1, :3, 3] for r in self.layout.ribbons()])
        return self.entry.plane_offset(last.reshape(-1, 3))

    def convexify(self, iterate: Iterate) -> Linearization:
        """Gradient ``[N ; 0]`` on the last pose's increment."""
        ribbons = self.layout.ribbons()
        base = np.array([self.layout.pose_base[r][-1] for r in ribbons], dtype=np.int64)
        normal = np.tile(self.entry.normal, (len(ribbons), 1))
        block = pose_gradient(normal, np.zeros_like(normal))
        parts = [sparse_entries(np.arange(len(ribbons)), base, block)]
        return linearization_of(parts, self.value(iterate), None, None, True)


class EntryInside:
    """Inequalities: the last cross-section's corners lie inside the entry region shrunk by
    ``inset`` mm (a rectangle: two per corner and axis; a disk: one per corner)."""

    name = "entry region"
    equality = False
    hard = False

    def __init__(self, layout: Layout, problem: Problem, inset: float) -> None:
        """For the active ribbons of ``layout``; ``inset`` is the distance the optimizer keeps
        (mm, :func:`~ribbonplan.tolerances.sqp_distance`)."""
        self.layout, self.entry, self.inset = layout, problem.entry, inset
        self.specs = problem.ribbons

    def _rows(self, iterate: Iterate) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Row values (m,), their gradient vectors (m, 3), levers (m, 3) and ribbons (m,)."""
        entry = self.entry
        values, vectors, levers, owners = [], [], [], []
        for r in self.layout.ribbons():
            last, spec = iterate.poses[r][-1], self.specs[r]
            corners = cross_section_corners(last, spec.width, spec.thickness)  # (4, 3)
            local = corners - entry.center
            lever = corners - last[:3, 3]
            if entry.kind == "disk":
                flat = local - np.outer(local @ entry.normal, entry.normal)
                radius = np.linalg.norm(flat, axis=1)
                direction = flat / np.maximum(radius, 1e-12)[:, None]
                values.append(radius - (entry.radius - self.inset))
                vectors.append(direction)
                levers.append(lever)
            else:
                for axis, half in zip((entry.u, entry.v), entry.half_size, strict=True):
                    for sign in (1.0, -1.0):
                        values.append(sign * (local @ axis) - (half - self.inset))
                        vectors.append(np.tile(sign * axis, (4, 1)))
                        levers.append(lever)
            owners.append(np.full(4 * (1 if entry.kind == "disk" else 4), r))
        if not values:
            return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
        return (
            np.concatenate(values),
            np.concatenate(vectors),
            np.concatenate(levers),
            np.concatenate(owners),
        )

    def value(self, iterate: Iterate) -> np.ndarray:
        """(m,) row values (mm, <= 0 inside)."""
        return self._rows(iterate)[0]

    def convexify(self, iterate: Iterate) -> Linearization:
        """Gradients ``[e ; (q - p) x e]`` for each corner q and in-plane direction e."""
        values, vectors, levers, owners = self._rows(iterate)
        base = np.array([self.layout.pose_base[r][-1] for r in owners], dtype=np.int64)
        parts = [sparse_entries(np.arange(len(values)), base, pose_gradient(vectors, levers))]
        return linearization_of(parts, values, None, None, False)


class ExitAngle:
    """Inequalities: the last tangent t of each active ribbon has ``t . N >= c`` with
    ``c = max(cos(max_exit_angle), 0) + SQP_EXIT_COSINE_MARGIN``."""

    name = "exit angle"
    equality = False
    hard = False

    def __init__(self, layout: Layout, problem: Problem) -> None:
        """For the active ribbons of ``layout`` in ``problem``."""
        self.layout, self.entry = layout, problem.entry
        self.cosine = max(math.cos(problem.entry.max_exit_angle), 0.0) + SQP_EXIT_COSINE_MARGIN

    def value(self, iterate: Iterate) -> np.ndarray:
        """(R_active,) ``c - t . N`` (<= 0 when it holds)."""
        tangents = np.array([iterate.poses[r][-1, :3, 0] for r in self.layout.ribbons()])
        return self.cosine - tangents.reshape(-1, 3) @ self.entry.normal

    def convexify(self, iterate: Iterate) -> Linearization:
        """Gradient ``-[0 ; t x N]`` on the last pose's increment."""
        ribbons = self.layout.ribbons()
        tangents = np.array([iterate.poses[r][-1, :3, 0] for r in ribbons]).reshape(-1, 3)
        base = np.array([self.layout.pose_base[r][-1] for r in ribbons], dtype=np.int64)
        block = np.concatenate(
            [np.zeros_like(tangents), -np.cross(tangents, self.entry.normal)], axis=1
        )[:, None, :]
        parts = [sparse_entries(np.arange(len(ribbons)), base, block)]
        return linearization_of(parts, self.value(iterate), None, None, False)
