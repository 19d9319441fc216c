"""What the stage-2 optimizer's collision constraints measure against, and the contacts.

Piece ``j`` of a ribbon is the convex hull of its cross-sections at poses j and j+1. The
collision constraints keep ``sd >= need`` between every piece and the implant wall, the
obstacles, the other ribbons' dwell boxes and their pieces, with ``need`` the optimizer's
distance (:func:`~ribbonplan.tolerances.sqp_distance`, handed to :class:`CollisionWorld`
once) plus the hull error of each piece involved (:func:`hull_error_bound`: a hull misses
the swept ribbon by that much, which is geometry, not a margin). :class:`CollisionWorld`
finds the near contacts of an iterate (:class:`Contacts`); :mod:`.collision` linearises
them. All lengths are mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import trimesh

from ribbonplan.geometry.collision import (
    ConvexPieces,
    DistanceBatch,
    boundary_clearance,
    distances_to_solid,
    pairwise_distances,
    pairwise_distances_between_groups,
)
from ribbonplan.geometry.ribbon import (
    RibbonSpec,
    cross_section_corners,
    dwell_vertices,
    hull_error,
    piece_vertices,
    section_corner_radius,
)
from ribbonplan.geometry.solids import Solid
from ribbonplan.planning.terms.variables import Iterate
from ribbonplan.problem import Problem
from ribbonplan.schema import Limits

__all__ = ["COLLISION_KINDS", "CollisionWorld", "Contacts", "RibbonPieces", "hull_error_bound"]

#: Collision constraint families, in table order.
COLLISION_KINDS = ("implant", "obstacles", "dwell", "ribbons")


def hull_error_bound(limits: Limits, width: float, thickness: float) -> float:
    """Largest distance (mm) from a ribbon's swept step to the hull of its end cross-sections.

    :func:`~ribbonplan.geometry.ribbon.hull_error` of the sharpest step the limits allow
    (``max_step`` long, turning and twisting at ``max_curvature`` and ``max_torsion``).
    """
    s = limits.max_step
    sharpest = np.array([[s, limits.max_curvature * s, limits.max_torsion * s]])
    return float(hull_error(sharpest, 1, section_corner_radius(width, thickness))[0])


@dataclass(frozen=True)
class Contacts:
    """M near contacts of ribbon pieces with one kind of other object.

    Piece ``j`` of ribbon ``r`` is the hull of the cross-sections at poses j and j+1.

    Attributes:
        ribbon, piece: (M,) the piece.
        other_ribbon: (M,) the other ribbon, -1 for fixed geometry.
        other_piece: (M,) the other ribbon's piece; for fixed geometry an index telling
            the objects of one kind apart (obstacle solid, dwell box's ribbon), else -1.
        distance: (M,) signed distance (mm).
        normal: (M, 3) unit normal from the other object towards the piece.
        point, other_point: (M, 3) witness points on the piece and the other object (mm).
        need: (M,) the distance to keep (mm).
    """

    ribbon: np.ndarray
    piece: np.ndarray
    other_ribbon: np.ndarray
    other_piece: np.ndarray
    distance: np.ndarray
    normal: np.ndarray
    point: np.ndarray
    other_point: np.ndarray
    need: np.ndarray

    def take(self, index: np.ndarray) -> Contacts:
        """The contacts at index (k,) (ints or a boolean mask)."""
        return Contacts(*(getattr(self, f)[index] for f in self.__dataclass_fields__))

    @staticmethod
    def of_batch(
        ribbon: np.ndarray,
        piece: np.ndarray,
        other_ribbon: np.ndarray,
        other_piece: np.ndarray,
        batch: DistanceBatch,
        need: np.ndarray,
    ) -> Contacts:
        """Contacts from a distance batch (M,) and index arrays (M,)."""
        return Contacts(
            ribbon=ribbon,
            piece=piece,
            other_ribbon=other_ribbon,
            other_piece=other_piece,
            distance=batch.distance,
            normal=batch.normal,
            point=batch.point_on_piece,
            other_point=batch.point_on_other,
            need=need,
        )

    @staticmethod
    def concatenate(parts: list[Contacts]) -> Contacts:
        """All contacts of parts, in order."""
        fields = Contacts.__dataclass_fields__
        if not parts:
            shapes = {"normal": (0, 3), "point": (0, 3), "other_point": (0, 3)}
            ints = {"ribbon", "piece", "other_ribbon", "other_piece"}
            return Contacts(
                *(
                    np.zeros(shapes.get(f, (0,)), dtype=np.int64 if f in ints else float)
                    for f in fields
                )
            )
        return Contacts(*(np.concatenate([getattr(p, f) for p in parts]) for f in fields))


@dataclass(frozen=True)
class RibbonPieces:
    """Every ribbon's pieces at an iterate: vertices per ribbon and one coal batch."""

    vertices: tuple[np.ndarray, ...]  # per ribbon (T, 8, 3)
    pieces: ConvexPieces  # all ribbons' pieces, ribbon by ribbon
    owner: np.ndarray  # (P,) ribbon of each piece
    index: np.ndarray  # (P,) piece index within its ribbon


#: Margin (mm) of :class:`_Memory`'s bounds, far above coal's distance errors (about 1e-9).
_BOUND_SLACK = 1e-3


class _Memory:
    """Clearances measured at earlier iterates, to skip measurements they already decide.

    The signed distance of a point to a surface changes by at most how far the point moves,
    and the clearance of a convex hull inside a closed surface by at most how far the farthest
    of its vertices moves (every point of the moved hull lies that close to the old hull). So
    a clearance ``c`` measured before bounds the one now from below by ``c - moved``; where
    that bound exceeds what the caller asks of a measurement, the caller skips it, and the
    outcome is the same as if it had measured. The bounds hold whatever was measured where,
    so a query of another shape simply starts afresh.

    Attributes:
        points: (N, K, 3) where each item (a hull's K vertices, or a point: K = 1) was last
            measured (mm).
        clearance: (N,) what was measured there (mm); ``nan``: no bound.
    """

    def __init__(self) -> None:
        self.points = np.zeros((0, 1, 3))
        self.clearance = np.zeros(0)

    def lower_bound(self, points: np.ndarray) -> np.ndarray:
        """(N,) lower bounds (mm) on the clearances of items at ``points`` (N, K, 3), minus
        ``_BOUND_SLACK``; -inf where none is known."""
        if self.points.shape != points.shape:
            self.points, self.clearance = points.copy(), np.full(len(points), np.nan)
        moved = np.linalg.norm(points - self.points, axis=2).max(axis=1, initial=0.0)
        bound = self.clearance - moved - _BOUND_SLACK
        return np.where(np.isnan(bound), -np.inf, bound)

    def remember(self, points: np.ndarray, clearance: np.ndarray, where: np.ndarray) -> None:
        """Record the clearances (N,) (mm; ``nan``: no bound) of the items ``where`` (k,),
        measured at ``points`` (N, K, 3) (the shape of the last :meth:`lower_bound`)."""
        self.points[where] = points[where]
        self.clearance[where] = clearance[where]


class CollisionWorld:
    """The geometry the collision constraints measure against, and the contact search.

    Every ribbon's dwell box is fixed geometry for the others, a failed ribbon's included
    (as in the RRT). Obstacles given as meshes are measured to their surfaces (see
    :class:`~ribbonplan.geometry.collision.Solid`): a piece that got wholly inside one would
    look clear, so such obstacles rely on the verifier (no built-in scenario has one).

    Attributes:
        specs: the problem's ribbons.
        distance: the distance (mm) every piece keeps, before its hull error.
        hull_errors: (R,) :func:`hull_error_bound` of each ribbon (mm).
        cutoff: contacts farther than need + cutoff (mm) are left out.
        reach: the farthest a searched contact can be (mm): the largest need plus cutoff.
    """

    def __init__(self, problem: Problem, distance: float, cutoff: float) -> None:
        """Build the wall and obstacle solids and the dwell boxes of ``problem``; every piece
        keeps ``distance`` (mm, :func:`~ribbonplan.tolerances.sqp_distance`) plus its hull
        error from everything else."""
        self.specs: tuple[RibbonSpec, ...] = problem.ribbons
        self.distance, self.cutoff = distance, cutoff
        self.hull_errors = np.array(
            [hull_error_bound(problem.limits, spec.width, spec.thickness) for spec in self.specs]
        )
        self.reach = distance + 2 * float(self.hull_errors.max()) + cutoff
        self.wall_mesh = problem.extended_implant
        self.wall = problem.wall
        self.obstacles = tuple(solid for shape in problem.obstacles for solid in shape.solids)
        self.obstacle_vertices = tuple(_box_corners(solid) for solid in self.obstacles)
        self.dwell = ConvexPieces(np.stack([dwell_vertices(spec) for spec in self.specs]))
        self._wall_memory, self._corner_memory = _Memory(), _Memory()

    def other_vertices(self, kind: str, iterate: Iterate, found: Contacts) -> np.ndarray | None:
        """(M, V, 3) vertices of the other object of each contact, where it is a polytope
        (ribbon pieces, dwell boxes, box obstacles); NaN rows for others; None for the
        implant wall."""
        if kind == "implant":
            return None
        if kind == "ribbons":
            first = np.concatenate([[0], np.cumsum([len(q) - 1 for q in iterate.poses])[:-1]])
            return self.pieces(iterate).pieces.vertices[
                first[found.other_ribbon] + found.other_piece
            ]
        if kind == "dwell":
            return self.dwell.vertices[found.other_piece]
        table = (
            np.stack([np.full((8, 3), np.nan) if v is None else v for v in self.obstacle_vertices])
            if self.obstacles
            else np.zeros((0, 8, 3))
        )
        return table[found.other_piece]

    def need(self, ribbon: np.ndarray, other: np.ndarray | None = None) -> np.ndarray:
        """(M,) distance to keep (mm) for pieces of ``ribbon`` against fixed geometry, or
        against pieces of ribbons ``other`` (both hull errors count)."""
        need = self.distance + self.hull_errors[ribbon]
        return need if other is None else need + self.hull_errors[other]

    def pieces(self, iterate: Iterate) -> RibbonPieces:
        """The iterate's pieces (cached on it)."""
        if "pieces" not in iterate.cache:
            vertices = tuple(
                piece_vertices(poses, spec.width, spec.thickness)
                if len(poses) > 1
                else np.zeros((0, 8, 3))
                for poses, spec in zip(iterate.poses, self.specs, strict=True)
            )
            owner = np.concatenate([np.full(len(v), r) for r, v in enumerate(vertices)])
            index = np.concatenate([np.arange(len(v)) for v in vertices])
            iterate.cache["pieces"] = RibbonPieces(
                vertices,
                ConvexPieces(np.concatenate(vertices)),
                owner.astype(np.int64),
                index.astype(np.int64),
            )
        return iterate.cache["pieces"]  # type: ignore[return-value]

    def contacts(self, iterate: Iterate, kind: str) -> Contacts:
        """Near contacts of one of :data:`COLLISION_KINDS` at the iterate (cached on it)."""
        key = f"contacts:{kind}"
        if key not in iterate.cache:
            search = {
                "implant": self._implant,
                "obstacles": self._obstacles,
                "dwell": self._dwell,
                "ribbons": self._ribbons,
            }[kind]
            found = search(self.pieces(iterate))
            iterate.cache[key] = found.take(found.distance < found.need + self.cutoff)
        return iterate.cache[key]  # type: ignore[return-value]

    def corner_clearance(self, iterate: Iterate, window: float) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (mm, > 0 inside) of the cross-section corners of every ribbon to
        the extended implant's boundary, and their unit normals (increasing the distance).

        Returns ``(distance (C,), normal (C, 3))`` for the corners of all ribbons' poses,
        ribbon after ribbon, 4 per pose (cached on the iterate). Only corners that may lie
        within ``window`` (mm) of the clearance of a piece they belong to in an implant
        contact are measured (see :class:`_Memory`); the others get +inf and a zero normal.
        """
        key = f"corners:{window}"
        if key in iterate.cache:
            return iterate.cache[key]  # type: ignore[return-value]
        corners = np.concatenate(
            [
                cross_section_corners(poses, spec.width, spec.thickness).reshape(-1, 3)
                for poses, spec in zip(iterate.poses, self.specs, strict=True)
            ]
        )
        first = np.concatenate([[0], np.cumsum([4 * len(q) for q in iterate.poses])[:-1]])
        found = self.contacts(iterate, "implant")
        base = first[found.ribbon] + 4 * found.piece
        asked = np.full(len(corners), -np.inf)  # the largest distance a row would use
        np.maximum.at(asked, base[:, None] + np.arange(8), (found.distance + window)[:, None])
        bound = self._corner_memory.lower_bound(corners[:, None])
        wanted = np.flatnonzero((asked > -np.inf) & ~(bound > asked))
        distance, normal = np.full(len(corners), np.inf), np.zeros((len(corners), 3))
        distance[wanted], normal[wanted] = _point_clearance(
            corners[wanted], self.wall_mesh, self.wall
        )
        self._corner_memory.remember(corners[:, None], distance, wanted)
        iterate.cache[key] = (distance, normal)
        return distance, normal

    def _fixed(
        self, p: RibbonPieces, batch: DistanceBatch, where: np.ndarray | None = None, other=-1
    ) -> Contacts:
        where = np.arange(len(p.owner)) if where is None else where
        none = np.full(len(where), -1, dtype=np.int64)
        other = np.broadcast_to(np.asarray(other, dtype=np.int64), len(where))
        owner = p.owner[where]
        return Contacts.of_batch(owner, p.index[where], none, other, batch, self.need(owner))

    def _implant(self, p: RibbonPieces) -> Contacts:
        """Contacts with the wall; pieces that :class:`_Memory` shows to be inside and farther
        than their need plus the cutoff are not measured (+inf: no contact)."""
        if len(p.owner) == 0:
            return Contacts.concatenate([])
        vertices = p.pieces.vertices
        far = self._wall_memory.lower_bound(vertices) > self.need(p.owner) + self.cutoff
        todo = np.flatnonzero(~far)
        batch = boundary_clearance(p.pieces.subset(todo), self.wall_mesh, self.wall)
        batch = batch.scatter(todo, len(vertices))
        inside = np.where(batch.distance > 0, batch.distance, np.nan)  # else no bound
        self._wall_memory.remember(vertices, inside, todo)
        return self._fixed(p, batch)

    def _obstacles(self, p: RibbonPieces) -> Contacts:
        parts = []
        for index, solid in enumerate(self.obstacles):
            batch = distances_to_solid(p.pieces, solid, self.reach)
            near = np.flatnonzero(np.isfinite(batch.distance))
            parts.append(self._fixed(p, batch.take(near), near, index))
        return Contacts.concatenate(parts)

    def _dwell(self, p: RibbonPieces) -> Contacts:
        if len(p.owner) == 0:
            return Contacts.concatenate([])
        ia, ib, batch = pairwise_distances(p.pieces, self.dwell, self.reach)
        keep = p.owner[ia] != ib
        return self._fixed(p, batch.take(keep), ia[keep], ib[keep])

    def _ribbons(self, p: RibbonPieces) -> Contacts:
        ia, ib, batch = pairwise_distances_between_groups(p.pieces, p.owner, self.reach)
        ra, rb = p.owner[ia], p.owner[ib]
        return Contacts.of_batch(ra, p.index[ia], rb, p.index[ib], batch, self.need(ra, rb))


_POINT = coal.Sphere(1e-9)


def _point_clearance(
    points: np.ndarray, mesh: trimesh.Trimesh, solid: Solid
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (N,) of points (N, 3) to a closed mesh's surface (mm, > 0 inside) and
    unit normals (N, 3) along which it grows (coal distances to a tiny sphere; the sign from
    an inside test)."""
    request = coal.DistanceRequest()
    result = coal.DistanceResult()
    place = coal.Transform3s()
    distance, witness = np.empty(len(points)), np.empty((len(points), 3))
    for i, point in enumerate(points):
        place.setTranslation(point)
        result.clear()
        distance[i] = coal.distance(solid.geometry, solid.transform, _POINT, place, request, result)
        witness[i] = result.getNearestPoint1()
    inside = mesh.contains(points) if len(points) else np.zeros(0, bool)
    offset = points - witness
    length = np.linalg.norm(offset, axis=1, keepdims=True)
    normal = np.where(length > 1e-12, offset / np.maximum(length, 1e-300), 0.0)
    sign = np.where(inside, 1.0, -1.0)
    return sign * length[:, 0], sign[:, None] * normal


def _box_corners(solid: Solid) -> np.ndarray | None:
    """(8, 3) world corners of a box obstacle (mm); None for other shapes."""
    if not isinstance(solid.geometry, coal.Box):
        return None
    half = np.asarray(solid.geometry.halfSide, float)
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
    rotation = np.asarray(solid.transform.getRotation(), float)
    return (signs * half) @ rotation.T + np.asarray(solid.transform.getTranslation(), float)
