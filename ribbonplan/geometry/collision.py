"""Batched signed-distance queries between ribbon pieces and the world, backed by coal.

All lengths are millimetres. A *ribbon piece* is the convex hull of 8 vertices laid out as
``[rect0 c0..c3, rect1 c0..c3]`` (two consecutive cross-section rectangles whose corners are in
the same cyclic order), or a box with its 8 corners in the same layout. Sign convention
everywhere: a signed distance > 0 is clearance, < 0 is penetration.

Every query runs a vectorised broad phase (bounding spheres, AABBs, k-d trees) first and calls
``coal.distance`` only on the items that survive it; the only Python loops are the ones around
those coal calls.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from itertools import repeat

import coal
import numpy as np
import trimesh
from scipy.spatial import cKDTree

from ribbonplan.geometry.solids import Solid, coal_points, coal_triangles

__all__ = [
    "ConvexPieces",
    "DistanceBatch",
    "boundary_clearance",
    "distances_to_solid",
    "min_distance_between",
    "pairwise_distances",
    "pairwise_distances_between_groups",
    "piece_convex",
]

# Fixed triangulation of the hexahedron [rect0 c0..c3, rect1 c0..c3]: two triangles per quad.
# It only gives coal a vertex adjacency; for 8 vertices coal's support function scans all
# vertices, so GJK/EPA see the true convex hull even when the hexahedron is twisted. Each
# triangle is a string of three vertex indices: the two rectangles (0-3, 4-7), then the sides.
HEX_TRIANGLES = np.fromiter(
    map(int, "021 032 456 467 015 054 126 165 237 276 304 347".replace(" ", "")), np.int64
).reshape(-1, 3)

_IDENTITY = coal.Transform3s()
_MIN_CHUNK = 64  # candidate pairs per coal batch in min_distance_between


# --------------------------------------------------------------------------- pieces' convexes


_HEX_TRIANGLE_VEC = coal_triangles(HEX_TRIANGLES)


def _hexahedron(vertices: np.ndarray) -> coal.Convex:
    """Build a coal.Convex from 8 vertices (8, 3) in mm with the fixed hex triangulation."""
    return coal.Convex(coal_points(vertices), _HEX_TRIANGLE_VEC)


def _unit_cube_vertices() -> np.ndarray:
    """Vertices (8, 3) of the unit cube in the piece layout, in mm."""
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    return np.vstack([np.c_[square, np.zeros(4)], np.c_[square, np.ones(4)]])


def _clone_build_works() -> bool:
    """Whether cloning a template Convex and writing its point buffer yields independent pieces.

    coal 3 exposes ``Convex.points()`` and ``Convex.center`` as writable views of the C++
    buffers and ``clone()`` deep-copies them, which is faster than the constructor. Checked
    once at import so that a coal build behaving differently falls back to the constructor.
    """
    template = _hexahedron(_unit_cube_vertices())
    target = _unit_cube_vertices() * 2.0 + 1.0
    clone = template.clone()
    clone.points()[:] = target
    clone.center[:] = target.mean(axis=0)
    return (
        np.array_equal(np.asarray(clone.points()), target)
        and np.array_equal(np.asarray(template.points()), _unit_cube_vertices())
        and np.allclose(np.asarray(clone.center), target.mean(axis=0))
    )


_TEMPLATE = _hexahedron(_unit_cube_vertices())
_CLONE_BUILD = _clone_build_works()


def _build_convexes(vertices: np.ndarray, centers: np.ndarray) -> list[coal.Convex]:
    """One coal.Convex per piece from vertices (P, 8, 3) and their centres (P, 3), in mm."""
    if not _CLONE_BUILD:
        return [_hexahedron(v) for v in vertices]
    out = []
    clone = _TEMPLATE.clone
    for v, c in zip(vertices, centers, strict=True):
        convex = clone()
        convex.points()[:] = v
        convex.center[:] = c
        out.append(convex)
    return out


def piece_convex(vertices: np.ndarray) -> coal.Convex:
    """One coal.Convex of a ribbon piece from its vertices (8, 3) in mm (piece layout)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    return _build_convexes(vertices[None], vertices.mean(axis=0)[None])[0]


def _distance_request() -> coal.DistanceRequest:
    """A DistanceRequest asking coal for signed distances (EPA on penetration)."""
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    return request


# --------------------------------------------------------------------------- pieces


class ConvexPieces:
    """A batch of P convex ribbon pieces (lengths in mm).

    Attributes:
        vertices: (P, 8, 3) piece vertices in world coordinates, layout
            ``[rect0 c0..c3, rect1 c0..c3]``.
        convexes: P coal.Convex, one per piece, placed by the identity ``transform``.
        transform: the identity coal.Transform3s shared by all pieces.
        centers: (P, 3) vertex centroids (inside each piece).
        radii: (P,) bounding-sphere radii about ``centers``.
        aabb_min, aabb_max: (P, 3) world AABBs.
    """

    def __init__(self, vertices: np.ndarray) -> None:
        """Build the pieces from vertices (P, 8, 3) in mm (P may be 0)."""
        v = np.array(vertices, dtype=np.float64)
        if v.ndim != 3 or v.shape[1:] != (8, 3):
            raise ValueError(f"vertices must have shape (P, 8, 3), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("vertices must be finite")
        centers = v.mean(axis=1)
        self._set(v, _build_convexes(v, centers), centers)

    def _set(self, vertices: np.ndarray, convexes: list[coal.Convex], centers: np.ndarray) -> None:
        self.vertices = vertices
        self.convexes = convexes
        self.transform = _IDENTITY
        self.centers = centers
        self.radii = np.linalg.norm(vertices - centers[:, None, :], axis=2).max(axis=1, initial=0)
        self.aabb_min = vertices.min(axis=1, initial=np.inf)
        self.aabb_max = vertices.max(axis=1, initial=-np.inf)
        for array in (self.vertices, self.centers, self.radii, self.aabb_min, self.aabb_max):
            array.flags.writeable = False

    def __len__(self) -> int:
        return len(self.convexes)

    def subset(self, index: np.ndarray | Sequence[int]) -> ConvexPieces:
        """The pieces (vertices in mm) at index (k,) (ints or a boolean mask), reusing their coal
        objects."""
        idx = np.arange(len(self))[np.asarray(index)]
        return ConvexPieces._from_parts(
            self.vertices[idx], [self.convexes[i] for i in idx], self.centers[idx]
        )

    @staticmethod
    def concatenate(parts: Sequence[ConvexPieces]) -> ConvexPieces:
        """All pieces (vertices in mm) of parts, in order, reusing their coal objects."""
        if not parts:
            return ConvexPieces(np.empty((0, 8, 3)))
        return ConvexPieces._from_parts(
            np.concatenate([p.vertices for p in parts]),
            [c for p in parts for c in p.convexes],
            np.concatenate([p.centers for p in parts]),
        )

    @staticmethod
    def _from_parts(
        vertices: np.ndarray, convexes: list[coal.Convex], centers: np.ndarray
    ) -> ConvexPieces:
        pieces = object.__new__(ConvexPieces)
        pieces._set(np.array(vertices), convexes, np.array(centers))
        return pieces

    @cached_property
    def kdtree(self) -> cKDTree:
        """k-d tree over ``centers`` (mm), built on first use."""
        return cKDTree(self.centers)


# --------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class DistanceBatch:
    """Signed distances of M items (lengths in mm).

    Attributes:
        distance: (M,) signed distance, > 0 clearance, < 0 penetration; +inf if skipped by the
            broad phase (certainly farther than the cutoff).
        normal: (M, 3) unit vector from the other object towards the piece: moving the piece
            along it increases the distance. NaN if skipped.
        point_on_piece: (M, 3) witness point on the piece, NaN if skipped.
        point_on_other: (M, 3) witness point on the other object, NaN if skipped.
            ``point_on_piece - point_on_other == distance * normal``.
    """

    distance: np.ndarray
    normal: np.ndarray
    point_on_piece: np.ndarray
    point_on_other: np.ndarray

    def __len__(self) -> int:
        return len(self.distance)

    @staticmethod
    def skipped(m: int) -> DistanceBatch:
        """A batch (M = m) of skipped items: distance +inf mm, normal and points NaN."""
        nan = np.full((m, 3), np.nan)
        return DistanceBatch(np.full(m, np.inf), nan, nan.copy(), nan.copy())

    def take(self, index: np.ndarray) -> DistanceBatch:
        """The items (distances and points in mm) at index (k,) (ints or a boolean mask)."""
        return DistanceBatch(
            self.distance[index],
            self.normal[index],
            self.point_on_piece[index],
            self.point_on_other[index],
        )

    def scatter(self, index: np.ndarray, m: int) -> DistanceBatch:
        """A batch of m items (mm) holding these at index (len(self),); the rest are skipped."""
        out = DistanceBatch.skipped(m)
        out.distance[index] = self.distance
        out.normal[index] = self.normal
        out.point_on_piece[index] = self.point_on_piece
        out.point_on_other[index] = self.point_on_other
        return out


class _NarrowPhase:
    """coal signed distance for (other, piece) pairs, reusing one request/result pair.

    The other object is coal's first object and the piece (identity transform) its second,
    so coal's normal (from object 1 to object 2) already points from the other object towards
    the piece, and ``getNearestPoint2() - getNearestPoint1() == distance * normal``.
    """

    def __init__(self) -> None:
        self.request = _distance_request()
        self.result = coal.DistanceResult()

    def run(
        self,
        others: Iterable[coal.CollisionGeometry],
        other_transforms: Iterable[coal.Transform3s],
        pieces: Iterable[coal.Convex],
        m: int,
    ) -> tuple[DistanceBatch, np.ndarray]:
        """Distances of m pairs: the batch (M = m) and (m,) the primitive index on the other
        object (the triangle of a BVH, -1 for a shape)."""
        distance = np.empty(m)
        normal = np.empty((m, 3))
        on_piece = np.empty((m, 3))
        on_other = np.empty((m, 3))
        primitive = np.empty(m, dtype=np.int64)
        request, result, coal_distance = self.request, self.result, coal.distance
        k = -1
        for k, (other, tf, piece) in enumerate(zip(others, other_transforms, pieces, strict=False)):
            result.clear()
            distance[k] = coal_distance(other, tf, piece, _IDENTITY, request, result)
            normal[k] = result.normal
            on_other[k] = result.getNearestPoint1()
            on_piece[k] = result.getNearestPoint2()
            primitive[k] = result.b1
        if k != m - 1:
            raise ValueError(f"expected {m} pairs, got {k + 1}")
        return DistanceBatch(distance, normal, on_piece, on_other), primitive

    def pairs(
        self, a: ConvexPieces, b: ConvexPieces, ia: np.ndarray, ib: np.ndarray
    ) -> DistanceBatch:
        """Distances of pairs (a[ia], b[ib]) (n,); normals point from b towards a."""
        batch, _ = self.run(
            (b.convexes[j] for j in ib), repeat(_IDENTITY), (a.convexes[i] for i in ia), len(ia)
        )
        return batch


# --------------------------------------------------------------------------- broad phase


def _aabb_bound(
    amin: np.ndarray, amax: np.ndarray, bmin: np.ndarray, bmax: np.ndarray
) -> np.ndarray:
    """Lower bound (n,) on the signed distance between the contents of AABBs (n, 3) or (3,), mm.

    Disjoint boxes: their Euclidean gap. Overlapping boxes: minus the shortest axis-aligned
    translation that separates them (which also separates their contents).
    """
    gap = np.maximum(amin - bmax, bmin - amax)  # < 0: minus the separating shift on that axis
    separated = np.linalg.norm(np.maximum(gap, 0.0), axis=-1)
    return np.where(np.all(gap < 0, axis=-1), gap.max(axis=-1), separated)


def _lower_bound_to_box(pieces: ConvexPieces, bmin: np.ndarray, bmax: np.ndarray) -> np.ndarray:
    """Lower bound (P,) on each piece's signed distance to anything inside AABB [bmin, bmax].

    The bounding sphere gives distance(centre, box) - radius, valid only when the centre is
    outside the box (a piece deep inside a large solid can penetrate by more than its radius).
    """
    centre_gap = np.linalg.norm(
        np.maximum(np.maximum(pieces.centers - bmax, bmin - pieces.centers), 0), axis=1
    )
    sphere = np.where(centre_gap > 0, centre_gap - pieces.radii, -np.inf)
    return np.maximum(sphere, _aabb_bound(pieces.aabb_min, pieces.aabb_max, bmin, bmax))


def _pair_lower_bound(
    a: ConvexPieces, b: ConvexPieces, ia: np.ndarray, ib: np.ndarray, dc: np.ndarray
) -> np.ndarray:
    """Lower bound (n,) on the signed distance of pairs (ia, ib) with centre distances dc."""
    sphere = dc - a.radii[ia] - b.radii[ib]
    box = _aabb_bound(a.aabb_min[ia], a.aabb_max[ia], b.aabb_min[ib], b.aabb_max[ib])
    return np.maximum(sphere, box)


def _pairs_within(
    a: ConvexPieces, b: ConvexPieces, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All pairs (ia, ib) (n,) whose centres are at most radius mm apart, and that distance."""
    if np.isinf(radius):
        ia, ib = (g.ravel() for g in np.indices((len(a), len(b))))
        return ia, ib, np.linalg.norm(a.centers[ia] - b.centers[ib], axis=1)
    hits = a.kdtree.sparse_distance_matrix(b.kdtree, max(radius, 0.0), output_type="ndarray")
    return hits["i"], hits["j"], hits["v"]


def _candidate_pairs(
    a: ConvexPieces, b: ConvexPieces, bound: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (ia, ib) (n,) whose signed distance may be < bound, sorted, with lower bounds."""
    if len(a) == 0 or len(b) == 0:
        empty = np.empty(0, dtype=np.int64)
        return empty, empty, np.empty(0)
    ia, ib, dc = _pairs_within(a, b, bound + a.radii.max() + b.radii.max())
    lower = _pair_lower_bound(a, b, ia, ib, dc)
    keep = lower < bound
    ia, ib, lower = ia[keep], ib[keep], lower[keep]
    order = np.lexsort((ib, ia))
    return ia[order], ib[order], lower[order]


# --------------------------------------------------------------------------- queries


def distances_to_solid(pieces: ConvexPieces, solid: Solid, cutoff: float = np.inf) -> DistanceBatch:
    """Signed distance (mm) of every piece to a solid (M = P).

    Pieces whose bounding sphere or AABB is farther than cutoff mm from the solid's AABB are
    skipped (+inf, NaN); the others get coal's exact signed distance (which may still exceed
    cutoff). The normal points from the solid towards the piece. For a mesh solid the distance
    is to its surface (see :class:`Solid`).
    """
    todo = np.flatnonzero(_lower_bound_to_box(pieces, solid.aabb_min, solid.aabb_max) <= cutoff)
    batch, _ = _NarrowPhase().run(
        repeat(solid.geometry),
        repeat(solid.transform),
        (pieces.convexes[i] for i in todo),
        len(todo),
    )
    return batch.scatter(todo, len(pieces))


def _protrusion(
    vertices: np.ndarray, plane_point: np.ndarray, outward: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """How far pieces reach past planes, mm.

    Args:
        vertices: (n, 8, 3) piece vertices.
        plane_point: (n, 3) a point on each plane.
        outward: (n, 3) unit plane normals.

    Returns:
        (n,) the largest signed height of a vertex above its plane, and (n, 3) that vertex.
    """
    height = np.einsum("nvk,nk->nv", vertices - plane_point[:, None, :], outward)
    best = height.argmax(axis=1)
    rows = np.arange(len(vertices))
    return height[rows, best], vertices[rows, best]


def _outside_clearance(
    vertices: np.ndarray, plane_point: np.ndarray, outward: np.ndarray
) -> DistanceBatch:
    """Negative clearance (n,) = -(protrusion past the planes), normal = -outward (inwards)."""
    depth, tip = _protrusion(vertices, plane_point, outward)
    return DistanceBatch(-depth, -outward, tip, tip - depth[:, None] * outward)


def boundary_clearance(
    pieces: ConvexPieces, boundary_mesh: trimesh.Trimesh, boundary_solid: Solid
) -> DistanceBatch:
    """Clearance (mm) of pieces that should lie INSIDE a closed, outward-oriented mesh.

    ``boundary_solid`` must be ``mesh_solid(boundary_mesh)`` (same triangles, same order).

    * Piece not touching the wall and inside (centre test with trimesh/embree): the exact
      distance from the piece to the wall, > 0; the normal points away from the wall into the
      interior.
    * Piece crossing or touching the wall (coal distance <= 0): ``-h``, where h >= 0 is how far
      the piece reaches past the plane of the wall triangle it penetrates most (coal's
      per-triangle signed distance picks the triangle). For a flat wall h is exactly the
      protrusion, i.e. how far the piece must move inwards along the normal to be inside; near
      wall edges and corners it is that plane's value, not a true penetration depth. The normal
      is that triangle's inward normal.
    * Piece entirely outside at distance d: ``-h`` with h >= d how far the piece reaches past
      the plane through the nearest wall point, normal to the closest-point direction; the
      normal points back towards the wall.

    In every case ``point_on_piece - point_on_other == distance * normal`` and moving the piece
    along the normal increases the clearance. Returns M = P.
    """
    if not boundary_solid.is_mesh:
        raise ValueError("boundary_solid must be a mesh solid built from boundary_mesh")
    raw, triangle = _NarrowPhase().run(
        repeat(boundary_solid.geometry),
        repeat(boundary_solid.transform),
        pieces.convexes,
        len(pieces),
    )
    out = DistanceBatch.skipped(len(pieces))
    crossing = raw.distance <= 0
    clear = np.flatnonzero(~crossing)
    inside = np.zeros(len(pieces), dtype=bool)
    if len(clear):
        inside[clear] = boundary_mesh.contains(pieces.centers[clear])
    _fill(out, inside, raw.take(inside))
    _fill(out, crossing, _crossing_clearance(pieces, boundary_mesh, crossing, triangle))
    outside = ~crossing & ~inside
    _fill(
        out,
        outside,
        _outside_clearance(
            pieces.vertices[outside], raw.point_on_other[outside], raw.normal[outside]
        ),
    )
    return out


def _crossing_clearance(
    pieces: ConvexPieces, mesh: trimesh.Trimesh, mask: np.ndarray, triangle: np.ndarray
) -> DistanceBatch:
    """Clearance of the pieces in mask (P,) against the planes of their triangles (P,)."""
    tri = triangle[mask]
    return _outside_clearance(
        pieces.vertices[mask], mesh.vertices[mesh.faces[tri, 0]], mesh.face_normals[tri]
    )


def _fill(out: DistanceBatch, mask: np.ndarray, part: DistanceBatch) -> None:
    """Write part (mask.sum(),) into out at mask (M,)."""
    out.distance[mask] = part.distance
    out.normal[mask] = part.normal
    out.point_on_piece[mask] = part.point_on_piece
    out.point_on_other[mask] = part.point_on_other


def pairwise_distances(
    pieces_a: ConvexPieces, pieces_b: ConvexPieces, cutoff: float
) -> tuple[np.ndarray, np.ndarray, DistanceBatch]:
    """Every pair (a[i], b[j]) whose signed distance is < cutoff mm.

    Broad phase: a k-d tree on the piece centres with radius cutoff + max radius a + max
    radius b, then the exact bounding-sphere and AABB bounds; coal runs only on the surviving
    pairs. Pieces of one ribbon against itself also report i == j and neighbours (which
    touch); filter those as needed.

    Returns:
        index_a (K,), index_b (K,) sorted lexicographically, and a DistanceBatch (M = K) whose
        "piece" is a[index_a] and "other" b[index_b] (normals point from b towards a).
    """
    ia, ib, _ = _candidate_pairs(pieces_a, pieces_b, cutoff)
    batch = _NarrowPhase().pairs(pieces_a, pieces_b, ia, ib)
    keep = batch.distance < cutoff
    return ia[keep], ib[keep], batch.take(keep)


def pairwise_distances_between_groups(
    pieces: ConvexPieces, group: np.ndarray, cutoff: float
) -> tuple[np.ndarray, np.ndarray, DistanceBatch]:
    """Every pair (pieces[i], pieces[j]) with ``group[i] < group[j]`` whose signed distance is
    < cutoff mm: :func:`pairwise_distances` of each two groups, in one broad phase.

    Args:
        pieces: P pieces.
        group: (P,) integer group of each piece (a ribbon).
        cutoff: the largest distance reported (mm).

    Returns:
        index_i (K,), index_j (K,) into ``pieces``, sorted by (group i, group j, i, j), and a
        DistanceBatch (M = K) whose "piece" is pieces[index_i] and "other" pieces[index_j]
        (normals point from j towards i).
    """
    ia, ib, _ = _candidate_pairs(pieces, pieces, cutoff)
    apart = group[ia] < group[ib]
    ia, ib = ia[apart], ib[apart]
    order = np.lexsort((ib, ia, group[ib], group[ia]))
    ia, ib = ia[order], ib[order]
    batch = _NarrowPhase().pairs(pieces, pieces, ia, ib)
    keep = batch.distance < cutoff
    return ia[keep], ib[keep], batch.take(keep)


def min_distance_between(pieces_a: ConvexPieces, pieces_b: ConvexPieces) -> DistanceBatch:
    """The least signed distance (mm) between any piece of a and any piece of b (M = 1).

    Exact: an upper bound comes from the pair with the nearest centres (and the smallest
    sphere bound); only pairs whose lower bound is below the running minimum go to coal, in
    increasing order of that bound (in chunks of ``_MIN_CHUNK``). "piece" is in a, "other" in
    b. Empty inputs give +inf.
    """
    if len(pieces_a) == 0 or len(pieces_b) == 0:
        return DistanceBatch.skipped(1)
    narrow = _NarrowPhase()
    best = _nearest_centre_pair(pieces_a, pieces_b, narrow)
    ia, ib, lower = _candidate_pairs(pieces_a, pieces_b, float(best.distance[0]))
    order = np.argsort(lower, kind="stable")
    for start in range(0, len(order), _MIN_CHUNK):
        chunk = order[start : start + _MIN_CHUNK]
        chunk = chunk[lower[chunk] < best.distance[0]]
        if len(chunk) == 0:
            break
        trial = narrow.pairs(pieces_a, pieces_b, ia[chunk], ib[chunk])
        k = int(np.argmin(trial.distance))
        if trial.distance[k] < best.distance[0]:
            best = trial.take(np.array([k]))
    return best


def _nearest_centre_pair(a: ConvexPieces, b: ConvexPieces, narrow: _NarrowPhase) -> DistanceBatch:
    """Exact distance (M = 1) of a promising pair: each a's nearest b centre, best sphere bound."""
    dc, nearest = b.kdtree.query(a.centers)
    i = int(np.argmin(dc - a.radii - b.radii[nearest]))
    return narrow.pairs(a, b, np.array([i]), np.array([nearest[i]]))


# --------------------------------------------------------------------------- whole solids

#: Most triangle pairs one :func:`near_contacts` call reports.
MAX_CONTACTS = 200_000


def solid_distance(first: Solid, second: Solid) -> float:
    """Least distance (mm) between two solids; for BVH meshes the surfaces' distance, 0 when
    they meet (coal measures meshes triangle by triangle), negative when primitives overlap."""
    result = coal.DistanceResult()
    return float(
        coal.distance(
            first.geometry,
            first.transform,
            second.geometry,
            second.transform,
            _distance_request(),
            result,
        )
    )


def near_contacts(
    first: Solid, second: Solid, margin: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every pair of primitives of two solids closer than ``margin`` mm (coal's collide with a
    security margin, its BVHs doing the broad phase).

    Returns:
        (faces_first (n,), faces_second (n,), distance (n,)): triangle indices of BVH meshes
        (-1 for a primitive shape) and the pair's signed distance in mm.
    """
    request = coal.CollisionRequest(coal.CollisionRequestFlag.CONTACT, MAX_CONTACTS)
    request.security_margin = margin
    result = coal.CollisionResult()
    coal.collide(
        first.geometry, first.transform, second.geometry, second.transform, request, result
    )
    contacts = result.getContacts()
    faces_first = np.fromiter((c.b1 for c in contacts), dtype=np.int64, count=len(contacts))
    faces_second = np.fromiter((c.b2 for c in contacts), dtype=np.int64, count=len(contacts))
    # With a security margin coal reports each pair's signed distance in penetration_depth.
    distance = np.fromiter(
        (c.penetration_depth for c in contacts), dtype=float, count=len(contacts)
    )
    return faces_first, faces_second, distance
