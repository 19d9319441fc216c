"""What the RRT may add to a tree: conservative collision checks of swept ribbon pieces.

An edge (one step ``(s, k, w)`` from a pose) sweeps the ribbon's cross-section along an arc.
The planner cuts it into sub-pieces, each the convex hull of two cross-sections
(:func:`edge_subdivision`); the true swept volume lies within a computed *hull error* of those
hulls, so a sub-piece is accepted only when its hull keeps the checker's distance plus its hull
error from everything (the errors of two ribbon pieces add). The checker is built with that
distance resolved (the RRT's is :func:`~ribbonplan.tolerances.rrt_distance` of the clearance,
the margin ladder of :mod:`ribbonplan.tolerances`); it adds no margin of its own. Every check is a
conservative broad phase first (an analytic depth bound inside the implant, AABB gaps,
k-d trees and separating axes), and coal's signed distance only for what survives it.

Containment needs no point-in-mesh test: every sub-piece shares a cross-section with the one
before it, back to the start cross-section (checked once per ribbon), so a chain of pieces
that never touches a surface stays on the side of it where it started (inside the implant,
outside obstacles and other ribbons).

Lengths are millimetres, angles radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

from ribbonplan.geometry.collision import ConvexPieces, piece_convex
from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.geometry.ribbon import (
    cross_section_corners,
    hull_error,
    piece_vertices,
    section_corner_radius,
)
from ribbonplan.geometry.solids import Solid
from ribbonplan.kinematics import propagate
from ribbonplan.problem import Problem
from ribbonplan.tolerances import verifier_floor

__all__ = [
    "MAX_HULL_ERROR",
    "FixedPieces",
    "PieceChecker",
    "PieceSet",
    "edge_subdivision",
    "edge_vertices",
    "entry_fraction",
    "entry_ok",
    "path_pieces",
]

# ----------------------------------------------------------------------------- constants

#: Largest hull error (mm) of one sub-piece: edges are subdivided until their bound is below.
MAX_HULL_ERROR = 0.025
#: Entry plane offset (mm) that the shortened last step reaches.
ENTRY_PLANE_TOLERANCE = 1e-10

_IDENTITY = coal.Transform3s()


# ----------------------------------------------------------------------------- edge geometry


def edge_subdivision(
    steps: np.ndarray, radius: float, max_error: float = MAX_HULL_ERROR
) -> tuple[np.ndarray, np.ndarray]:
    """Sub-piece counts and hull errors (:func:`hull_error`) of edges.

    Args:
        steps: ``(s, k, w)``, shape (E, 3): mm, rad, rad.
        radius: the cross-section's corner radius (mm),
            :func:`~ribbonplan.geometry.ribbon.section_corner_radius`.
        max_error: the largest hull error (mm) allowed per sub-piece.

    Returns:
        ``counts`` (E,) the fewest equal sub-pieces per edge (>= 1) whose hull error is at
        most ``max_error``, and ``errors`` (E,) that error (mm).
    """
    single = hull_error(steps, 1, radius)
    counts = np.maximum(1, np.ceil(np.sqrt(single / max_error) - 1e-12)).astype(int)
    return counts, single / np.square(counts)


def edge_vertices(
    pose: np.ndarray,
    step: np.ndarray,
    count: int,
    width: float,
    thickness: float,
    end: np.ndarray | None = None,
) -> np.ndarray:
    """Vertices (count, 8, 3) of the sub-pieces of one edge (mm).

    Args:
        pose: (4, 4) pose at the start of the edge.
        step: (3,) the edge's ``(s, k, w)``: mm, rad, rad.
        count: number of equal sub-pieces.
        width, thickness: the cross-section (mm).
        end: (4, 4) the pose at the end of the edge if already known (``propagate(pose,
            step)``), else computed.
    """
    step = np.asarray(step, float)
    if end is None:
        end = propagate(pose, step)
    if count == 1:
        poses = np.stack([pose, end])
    else:
        inner = np.arange(1, count)[:, None] / count * step
        poses = np.concatenate([pose[None], propagate(pose, inner), end[None]])
    return piece_vertices(poses, width, thickness)


def path_pieces(
    poses: np.ndarray, steps: np.ndarray, width: float, thickness: float
) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pieces of a whole ribbon path (not its dwell segment).

    Args:
        poses: (T+1, 4, 4) poses of the path, mm.
        steps: (T, 3) its ``(s, k, w)``: mm, rad, rad.
        width, thickness: the cross-section (mm).

    Returns:
        ``vertices`` (P, 8, 3) in mm and ``errors`` (P,) their hull errors (mm).
    """
    if len(steps) == 0:
        return np.zeros((0, 8, 3)), np.zeros(0)
    counts, errors = edge_subdivision(steps, section_corner_radius(width, thickness))
    # Sub-piece r of step t starts at the fraction j / counts[t] of it (j = 0 is poses[t]).
    step_of = np.repeat(np.arange(len(steps)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    fraction = (np.arange(len(step_of)) - first) / counts[step_of]
    starts = propagate(poses[step_of], fraction[:, None] * steps[step_of])
    vertices = piece_vertices(np.concatenate([starts, poses[-1:]]), width, thickness)
    return vertices, np.repeat(errors, counts)


# ----------------------------------------------------------------------------- entry (goal)


def entry_fraction(poses: np.ndarray, steps: np.ndarray, entry: EntryRegion) -> np.ndarray:
    """Fractions ``f`` in (0, 1] of steps that end exactly on the entry plane.

    Each step must start inside (plane offset < 0) and end on or beyond the plane (offset
    >= 0). The offset of ``pose @ exp(f * twist)`` is solved for by Newton's method on ``f``
    (its derivative is ``s * t(f) . normal``), safeguarded by bisection, to
    :data:`ENTRY_PLANE_TOLERANCE` mm.

    Args:
        poses: (n, 4, 4) poses at the start of the steps, mm.
        steps: (n, 3) ``(s, k, w)``: mm, rad, rad.
        entry: the entry region.

    Returns:
        (n,) fractions.
    """
    poses, steps = np.asarray(poses, float), np.asarray(steps, float)
    low, high = np.zeros(len(steps)), np.ones(len(steps))
    fraction = high.copy()
    for _ in range(100):
        ends = propagate(poses, fraction[:, None] * steps)
        offset = entry.plane_offset(ends[:, :3, 3])
        if np.all(np.abs(offset) <= ENTRY_PLANE_TOLERANCE):
            break
        above = offset > 0
        high = np.where(above, fraction, high)
        low = np.where(above, low, fraction)
        slope = steps[:, 0] * (ends[:, :3, 0] @ entry.normal)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = fraction - offset / slope
        inside = (newton > low) & (newton < high) & np.isfinite(newton)
        fraction = np.where(
            np.abs(offset) <= ENTRY_PLANE_TOLERANCE,
            fraction,
            np.where(inside, newton, 0.5 * (low + high)),
        )
    return fraction


def entry_ok(
    pose: np.ndarray, width: float, thickness: float, entry: EntryRegion, margin: float
) -> bool:
    """Whether a last pose (4, 4) on the entry plane obeys the entry rule (FORMATS rule 8).

    Its cross-section's corners, projected on the plane, lie at least ``margin`` mm inside the
    region's edge, and its tangent points out of the implant within ``max_exit_angle``.
    """
    corners = cross_section_corners(pose, width, thickness)
    cosine = float(pose[:3, 0] @ entry.normal)
    return bool(
        entry.inside_margin(corners).min() >= margin
        and cosine > 0
        and entry.exit_angle(pose[:3, 0]) <= entry.max_exit_angle
    )


# ----------------------------------------------------------------------------- broad phase


def _piece_axes(vertices: np.ndarray) -> np.ndarray:
    """(P, 3, 3) unit axes (rows: along, normal, binormal) of pieces (P, 8, 3), approximate.

    Corner order of each rectangle is ``(+b,+n), (-b,+n), (-b,-n), (+b,-n)``. Any unit axes give
    valid separating-axis bounds; these make them tight for thin pieces.
    """
    binormal = vertices[:, 0] - vertices[:, 1]
    normal = vertices[:, 0] - vertices[:, 3]
    along = vertices[:, 4:].mean(axis=1) - vertices[:, :4].mean(axis=1)
    along = np.where(
        np.linalg.norm(along, axis=1, keepdims=True) > 1e-9, along, np.cross(normal, binormal)
    )
    axes = np.stack([along, normal, binormal], axis=1)
    return axes / np.linalg.norm(axes, axis=2, keepdims=True)


def _separation(a: np.ndarray, b: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Lower bound (k,) on the distance of hulls a, b (k, 8, 3) from gaps along axes (k, A, 3)."""
    pa = np.einsum("kvj,kaj->kav", a, axes)
    pb = np.einsum("kvj,kaj->kav", b, axes)
    gap = np.maximum(pb.min(axis=2) - pa.max(axis=2), pa.min(axis=2) - pb.max(axis=2))
    return gap.max(axis=1)


# ----------------------------------------------------------------------------- fixed pieces


@dataclass(frozen=True)
class PieceSet:
    """Fixed pieces with what their broad phase needs (lengths in mm).

    Attributes:
        pieces: the coal pieces (vertices (F, 8, 3), centres, radii, k-d tree).
        errors: (F,) hull error of each piece (0 for boxes).
        axes: (F, 3, 3) unit axes of each piece (for separating-axis bounds).
    """

    pieces: ConvexPieces
    errors: np.ndarray
    axes: np.ndarray

    def __len__(self) -> int:
        return len(self.pieces)

    def candidates(self, vertices: np.ndarray, need: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pairs (new i, fixed j) that may be closer than ``need[i] + errors[j]``.

        Bounding spheres around a k-d tree query (each new piece's reach its own) first, then
        separating axes (both pieces' axes and the line of their centres).

        Args:
            vertices: (m, 8, 3) new pieces, mm.
            need: (m,) their required distance before the fixed pieces' errors, mm.

        Returns:
            (k,) indices into the new and the fixed pieces, sorted by new piece.
        """
        if len(self) == 0:
            empty = np.zeros(0, dtype=int)
            return empty, empty
        pieces = self.pieces
        centers = vertices.mean(axis=1)
        radii = np.linalg.norm(vertices - centers[:, None], axis=2).max(axis=1)
        # Each piece's own reach (a little more, for rounding): the sphere test below keeps
        # the same pairs as with the batch's largest reach, from fewer k-d tree hits.
        reach = need + radii + (pieces.radii.max() + self.errors.max())
        hits = pieces.kdtree.query_ball_point(centers, reach * (1 + 1e-9) + 1e-9)
        i = np.repeat(np.arange(len(vertices)), [len(h) for h in hits])
        j = np.fromiter((x for h in hits for x in h), dtype=int, count=len(i))
        required = need[i] + self.errors[j]
        offset = centers[i] - pieces.centers[j]
        gap = np.linalg.norm(offset, axis=1)
        keep = gap - radii[i] - pieces.radii[j] < required
        i, j, required, offset, gap = i[keep], j[keep], required[keep], offset[keep], gap[keep]
        if len(i):
            direction = offset / np.maximum(gap, 1e-12)[:, None]
            axes = np.concatenate([_piece_axes(vertices)[i], self.axes[j], direction[:, None]], 1)
            keep = _separation(vertices[i], pieces.vertices[j], axes) < required
            i, j = i[keep], j[keep]
        return i, j


class FixedPieces:
    """Pieces that never move: dwell boxes and the swept pieces of solved ribbons.

    Attributes:
        pieces: every fixed piece (vertices (F, 8, 3) in mm).
        errors: (F,) hull error (mm) of each piece (0 for dwell boxes).
        owner: (F,) index of the ribbon each piece belongs to.
    """

    def __init__(self) -> None:
        """An empty set."""
        self.pieces = ConvexPieces(np.zeros((0, 8, 3)))
        self.errors = np.zeros(0)
        self.owner = np.zeros(0, dtype=int)
        self.axes = np.zeros((0, 3, 3))
        self._others: dict[int, PieceSet] = {}

    def __len__(self) -> int:
        return len(self.pieces)

    def add(
        self, vertices: np.ndarray, errors: np.ndarray | float, owner: np.ndarray | int
    ) -> None:
        """Add pieces (n, 8, 3) in mm with hull errors (n,) (mm) belonging to the ribbons
        ``owner`` (n,) (or one ribbon for all)."""
        vertices = np.asarray(vertices, float).reshape(-1, 8, 3)
        self.pieces = ConvexPieces.concatenate([self.pieces, ConvexPieces(vertices)])
        self.errors = np.concatenate([self.errors, np.broadcast_to(errors, len(vertices))])
        self.owner = np.concatenate([self.owner, np.broadcast_to(owner, len(vertices))])
        self.axes = np.concatenate([self.axes, _piece_axes(vertices)])
        self._others.clear()

    def others(self, owner: int) -> PieceSet:
        """The fixed pieces that do not belong to ribbon ``owner`` (cached until an add)."""
        if owner not in self._others:
            keep = self.owner != owner
            self._others[owner] = PieceSet(
                self.pieces.subset(keep), self.errors[keep], self.axes[keep]
            )
        return self._others[owner]


# ----------------------------------------------------------------------------- the checker


class PieceChecker:
    """Clearance checks of new ribbon pieces against everything fixed in a problem.

    Attributes:
        problem: the problem.
        distance: the distance (mm) every new piece keeps, before its hull error, unless a
            check says otherwise.
        fixed: dwell boxes and solved ribbons' pieces.
        coal_calls: number of coal narrow-phase distance calls so far.
    """

    def __init__(self, problem: Problem, distance: float) -> None:
        """Build the broad phases of ``problem``; new pieces keep ``distance`` (mm), resolved
        by the caller from the clearance (the RRT's: :func:`~ribbonplan.tolerances.rrt_distance`),
        plus their hull errors."""
        self.problem = problem
        self.distance = distance
        self.depth = problem.depth_bound
        self.wall = problem.wall
        self.obstacles: tuple[Solid, ...] = tuple(
            solid for shape in problem.obstacles for solid in shape.solids
        )
        self._labels = {
            id(solid.geometry): shape.label for shape in problem.obstacles for solid in shape.solids
        }
        self._obstacle_min = np.array([solid.aabb_min for solid in self.obstacles]).reshape(-1, 3)
        self._obstacle_max = np.array([solid.aabb_max for solid in self.obstacles]).reshape(-1, 3)
        self.fixed = FixedPieces()
        self.coal_calls = 0
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._result = coal.DistanceResult()

    def _distance(
        self, geometry: coal.CollisionGeometry, transform: coal.Transform3s, convex: coal.Convex
    ) -> float:
        self.coal_calls += 1
        self._result.clear()
        return coal.distance(geometry, transform, convex, _IDENTITY, self._request, self._result)

    def free(
        self,
        vertices: np.ndarray,
        errors: np.ndarray,
        owner: int,
        distance: float | None = None,
    ) -> bool:
        """Whether a chain of new pieces keeps its clearance from everything fixed.

        The chain must start at a cross-section already known to be inside the implant and
        clear (see the module docstring).

        Args:
            vertices: (m, 8, 3) the pieces in chain order, mm.
            errors: (m,) their hull errors, mm.
            owner: the index of the ribbon they belong to (its own dwell box is skipped).
            distance: the distance to keep before hull errors (mm); the checker's
                :attr:`distance` if None.
        """
        return self.first_blocked(vertices, errors, owner, distance) == len(vertices)

    def first_blocked(
        self,
        vertices: np.ndarray,
        errors: np.ndarray,
        owner: int,
        distance: float | None = None,
    ) -> int:
        """Index of the first piece of a chain (as in :meth:`free`) that does not keep its
        clearance; ``m`` when every piece does. Pieces after that one are not decided."""
        blocked = self._blocked(vertices, errors, owner, distance, first_only=True)
        hits = np.flatnonzero(blocked)
        return int(hits[0]) if len(hits) else len(vertices)

    def blocked(
        self,
        vertices: np.ndarray,
        errors: np.ndarray,
        owner: int,
        distance: float | None = None,
    ) -> np.ndarray:
        """(m,) whether each piece, a chain of one (it starts at a cross-section known to be
        inside and clear), does not keep its clearance. Arguments as in :meth:`free`."""
        return self._blocked(vertices, errors, owner, distance, first_only=False)

    def first_blocked_ahead(
        self,
        vertices: np.ndarray,
        errors: np.ndarray,
        ahead: np.ndarray,
        after: np.ndarray,
        owner: int,
    ) -> tuple[int, np.ndarray]:
        """:meth:`first_blocked` of a chain and :meth:`blocked` of other pieces, in one broad
        phase and with the checker's distance.

        Args:
            vertices: (m, 8, 3) the chain, mm (as in :meth:`free`).
            errors: (m,) its hull errors, mm.
            ahead: (k, 8, 3) pieces that are chains of one, without hull error, mm.
            after: (k,) piece ``j`` of ``ahead`` is decided only when the chain's first
                ``after[j]`` pieces keep their clearance (it is not blocked otherwise).
            owner: the index of the ribbon they belong to.

        Returns:
            The chain's first blocked piece (``m`` when none is) and (k,) whether each piece
            ahead is blocked.
        """
        count = len(vertices)
        need = np.concatenate([self.distance + errors, np.full(len(ahead), self.distance)])
        pieces = np.concatenate([vertices, ahead])
        first, blocked = count, np.zeros(len(ahead), dtype=bool)
        convexes: dict[int, coal.Convex] = {}
        for i, geometry, transform, required in self._survivors(pieces, need, owner):
            j = i - count
            if (i >= first) if j < 0 else (after[j] > first or blocked[j]):
                continue
            if self._closer(pieces, i, convexes, geometry, transform, required):
                if j < 0:
                    first = i
                else:
                    blocked[j] = True
        return first, blocked

    def _blocked(self, vertices, errors, owner, distance, first_only: bool) -> np.ndarray:
        """(m,) blocked pieces: every broad-phase survivor is decided by coal, in piece order,
        stopping at the first blocked piece when ``first_only``."""
        need = (self.distance if distance is None else distance) + np.asarray(errors, float)
        blocked = np.zeros(len(vertices), dtype=bool)
        convexes: dict[int, coal.Convex] = {}
        for i, geometry, transform, required in self._survivors(vertices, need, owner):
            if blocked[i]:
                continue
            if self._closer(vertices, i, convexes, geometry, transform, required):
                blocked[i] = True
                if first_only:
                    break
        return blocked

    def blocker(self, vertices: np.ndarray, errors: np.ndarray, owner: int) -> str | None:
        """What the first blocked piece of a chain (as in :meth:`free`) comes closer than the
        checker's distance to: an obstacle's label, the implant wall or another ribbon (or
        dwell segment); None when every piece keeps its clearance."""
        need = self.distance + np.asarray(errors, float)
        convexes: dict[int, coal.Convex] = {}
        for i, geometry, transform, required in self._survivors(vertices, need, owner):
            if self._closer(vertices, i, convexes, geometry, transform, required):
                if geometry is self.wall.geometry:
                    return "the implant wall"
                return self._labels.get(id(geometry), "another ribbon or a dwell segment")
        return None

    def _closer(self, vertices, i, convexes, geometry, transform, required) -> bool:
        """Whether piece ``i`` of ``vertices`` is closer than ``required`` (mm) to a broad-phase
        survivor; its coal convex is built once, into ``convexes``."""
        if i not in convexes:
            convexes[i] = piece_convex(vertices[i])
        return self._distance(geometry, transform, convexes[i]) < required

    def _survivors(self, vertices, need, owner) -> list[tuple[int, object, object, float]]:
        """What the broad phases leave for coal, sorted by piece: ``(piece, geometry,
        transform, required distance)`` for obstacles, fixed pieces and the wall, in that
        order within a piece."""
        others = self.fixed.others(owner)
        obstacle_piece, obstacle = self._obstacle_pairs(vertices, need)
        fixed_piece, fixed = others.candidates(vertices, need)
        wall_piece = np.flatnonzero(self.depth.lower_bound(vertices) < need)
        pieces = np.concatenate([obstacle_piece, fixed_piece, wall_piece])
        if not len(pieces):
            return []
        wall = self.wall
        solids = self.obstacles
        items = (
            [
                (solids[o].geometry, solids[o].transform, need[i])
                for i, o in zip(obstacle_piece.tolist(), obstacle.tolist(), strict=True)
            ]
            + [
                (others.pieces.convexes[j], _IDENTITY, need[i] + others.errors[j])
                for i, j in zip(fixed_piece.tolist(), fixed.tolist(), strict=True)
            ]
            + [(wall.geometry, wall.transform, need[i]) for i in wall_piece.tolist()]
        )
        order = np.argsort(pieces, kind="stable").tolist()
        return [(int(pieces[k]), *items[k]) for k in order]

    def _obstacle_pairs(self, vertices, need) -> tuple[np.ndarray, np.ndarray]:
        """Pairs (piece, obstacle solid) whose AABB gap is below the piece's need."""
        if not self.obstacles:
            empty = np.zeros(0, dtype=int)
            return empty, empty
        gap = np.maximum(
            vertices.min(axis=1)[:, None] - self._obstacle_max,
            self._obstacle_min - vertices.max(axis=1)[:, None],
        ).max(axis=2)  # (m, O) lower bounds from the AABBs
        pairs = np.argwhere(gap < need[:, None])
        return pairs[:, 0], pairs[:, 1]

    def start_problem(self, vertices: np.ndarray, owner: int) -> str | None:
        """Why a dwell box (8, 3) in mm cannot start a ribbon, or None when it can.

        It must lie inside the extended implant and keep what the verifier accepts
        (:func:`~ribbonplan.tolerances.verifier_floor` of the clearance) from the wall,
        obstacles and other ribbons, so that a start the verifier would accept is never
        refused.
        """
        box = np.asarray(vertices, float)[None]
        center = box.mean(axis=1)
        if not self.depth.contains(center, self.problem.extended_implant)[0]:
            return "the dwell segment lies outside the implant"
        for shape in self.problem.obstacles:
            if any(solid.is_mesh for solid in shape.solids) and shape.mesh.contains(center)[0]:
                return f"the dwell segment lies inside {shape.label}"
        if not self.free(box, np.zeros(1), owner, verifier_floor(self.problem.clearance)):
            return (
                "the dwell segment or start cross-section is closer than the clearance "
                f"{self.problem.clearance} mm to the implant wall, an obstacle or another ribbon"
            )
        return None
