"""The entry region: a planar disk or rectangle on the implant boundary where ribbons end.

Lengths are millimetres, angles radians. ``normal`` is a unit vector pointing out of the
implant; ``u`` and ``v`` are unit in-plane axes with ``u x v = normal``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from ribbonplan.geometry.shapes import circle_segments
from ribbonplan.schema import Entry

#: Point-triangle pairs :meth:`EntryRegion.surface_distance` measures at once.
PAIRS_PER_BLOCK = 1 << 18


@dataclass(frozen=True)
class EntryRegion:
    """A disk (``radius``) or rectangle (``half_size`` along ``u``, ``v``) in a plane.

    Attributes:
        kind: ``"disk"`` or ``"rectangle"``.
        center: (3,) centre of the region, mm.
        normal: (3,) unit outward normal.
        u, v: (3,) unit in-plane axes, ``u x v = normal``.
        radius: disk radius (mm); 0 for rectangles.
        half_size: (2,) half side lengths along ``u`` and ``v`` (mm); zeros for disks.
        max_exit_angle: largest angle (rad) between the last tangent and ``normal``.
    """

    kind: str
    center: np.ndarray
    normal: np.ndarray
    u: np.ndarray
    v: np.ndarray
    radius: float
    half_size: np.ndarray
    max_exit_angle: float

    @classmethod
    def from_model(cls, entry: Entry) -> EntryRegion:
        """Build from the validated scenario field ``entry``."""
        spec = entry.disk if entry.disk is not None else entry.rectangle
        normal = _unit(spec.normal)
        if entry.disk is not None:
            u = _unit(np.cross(normal, _least_aligned_axis(normal)))
            radius, half_size = float(spec.radius), np.zeros(2)
        else:
            u = _unit(np.asarray(spec.u, dtype=float) - normal * np.dot(spec.u, normal))
            radius, half_size = 0.0, np.asarray(spec.size, dtype=float) / 2.0
        return cls(
            kind="disk" if entry.disk is not None else "rectangle",
            center=np.asarray(spec.center, dtype=float),
            normal=normal,
            u=u,
            v=np.cross(normal, u),
            radius=radius,
            half_size=half_size,
            max_exit_angle=float(spec.max_exit_angle),
        )

    def plane_offset(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (mm) of ``points`` (..., 3) from the plane, positive outside."""
        return (np.asarray(points) - self.center) @ self.normal

    def surface_distance(
        self, mesh: trimesh.Trimesh, points: np.ndarray, reach: float
    ) -> np.ndarray:
        """(m,) distance (mm) from each of ``points`` (m, 3), which lie on the plane, to the
        surface of ``mesh``, exact where it is below ``reach`` mm and at least ``reach``
        elsewhere: a surface point nearer than ``reach`` lies within ``reach`` of the plane,
        so only the faces that come that near are measured, in blocks of pairs."""
        offsets = self.plane_offset(mesh.vertices)[mesh.faces]
        near = mesh.triangles[(offsets.min(axis=1) <= reach) & (offsets.max(axis=1) >= -reach)]
        found = np.full(len(points), np.inf)
        rows = max(1, PAIRS_PER_BLOCK // max(len(near), 1))
        for first in range(0, len(points) if len(near) else 0, rows):
            block = points[first : first + rows]
            pairs = np.repeat(block, len(near), axis=0)
            closest = trimesh.triangles.closest_point(np.tile(near, (len(block), 1, 1)), pairs)
            gaps = np.linalg.norm(closest - pairs, axis=1).reshape(len(block), len(near))
            found[first : first + rows] = gaps.min(axis=1)
        return found

    def inside_margin(self, points: np.ndarray) -> np.ndarray:
        """How far (mm) the projections of ``points`` (..., 3) lie inside the region's edge.

        Positive inside, negative outside; a point passes "inside the region shrunk by c"
        when its margin is at least c.
        """
        local = np.asarray(points) - self.center
        a, b = local @ self.u, local @ self.v
        if self.kind == "disk":
            return self.radius - np.hypot(a, b)
        return np.minimum(self.half_size[0] - np.abs(a), self.half_size[1] - np.abs(b))

    def exit_angle(self, tangent: np.ndarray) -> np.ndarray:
        """Angle (rad) between unit ``tangent`` (..., 3) and the outward normal."""
        return np.arccos(np.clip(np.asarray(tangent) @ self.normal, -1.0, 1.0))

    def outline(self) -> np.ndarray:
        """(n, 3) points of the region's edge in counter-clockwise order about ``normal``;
        an inscribed polygon for disks."""
        if self.kind == "disk":
            angles = np.linspace(0.0, 2 * math.pi, circle_segments(self.radius), endpoint=False)
            a, b = self.radius * np.cos(angles), self.radius * np.sin(angles)
        else:
            hu, hv = self.half_size
            a, b = np.array([hu, -hu, -hu, hu]), np.array([hv, hv, -hv, -hv])
            a, b = a[[3, 0, 1, 2]], b[[3, 0, 1, 2]]
        return self.center + np.outer(a, self.u) + np.outer(b, self.v)

    def sample_points(self, rings: int = 4, per_ring: int = 24) -> np.ndarray:
        """(m, 3) points spread over the region, its edge included (for boundary checks)."""
        fractions = np.linspace(0.0, 1.0, rings + 1)[1:]
        angles = np.linspace(0.0, 2 * math.pi, per_ring, endpoint=False)
        unit_a, unit_b = np.cos(angles), np.sin(angles)
        if self.kind == "disk":
            scale_a = scale_b = self.radius
        else:
            # Map the unit circle onto the rectangle (a square-to-rectangle stretch).
            peak = np.maximum(np.abs(unit_a), np.abs(unit_b))
            unit_a, unit_b = unit_a / peak, unit_b / peak
            scale_a, scale_b = self.half_size
        a = np.outer(fractions, unit_a * scale_a).ravel()
        b = np.outer(fractions, unit_b * scale_b).ravel()
        ring_points = self.center + np.outer(a, self.u) + np.outer(b, self.v)
        return np.vstack([self.center, ring_points])

    def prism_mesh(self, depth: float) -> trimesh.Trimesh:
        """The region extruded ``depth`` mm outwards along ``normal``: a closed mesh."""
        outline = self.outline()
        # The region is convex, so its prism is the hull of the two outlines.
        return trimesh.convex.convex_hull(np.vstack([outline, outline + depth * self.normal]))


def _unit(vector) -> np.ndarray:
    array = np.asarray(vector, dtype=float)
    return array / np.linalg.norm(array)


def _least_aligned_axis(normal: np.ndarray) -> np.ndarray:
    axis = np.zeros(3)
    axis[int(np.argmin(np.abs(normal)))] = 1.0
    return axis
