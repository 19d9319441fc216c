"""Tests for ribbonplan.geometry.collision against analytic and brute-force answers (mm)."""

from __future__ import annotations

from collections.abc import Callable

import coal
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ribbonplan.geometry import collision as col
from ribbonplan.geometry import solids

TOL = 1e-6
SQUARE = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


# --------------------------------------------------------------------------- helpers


def box_vertices(center, half, rotation=None) -> np.ndarray:
    """Vertices (8, 3) of a box in the piece layout: rect0 at -z, rect1 at +z (local)."""
    half = np.asarray(half, dtype=float)
    local = np.vstack(
        [
            np.c_[SQUARE * half[:2], np.full(4, -half[2])],
            np.c_[SQUARE * half[:2], np.full(4, half[2])],
        ]
    )
    r = np.eye(3) if rotation is None else np.asarray(rotation)
    return local @ r.T + np.asarray(center, dtype=float)


def twisted_vertices(center, half_w, half_t, length, twist, rotation=None) -> np.ndarray:
    """Vertices (8, 3) of two w x t rectangles `length` apart, the second turned by `twist`."""
    rect = SQUARE * [half_w, half_t]

    def turned(angle: float, z: float) -> np.ndarray:
        c, s = np.cos(angle), np.sin(angle)
        return np.c_[rect @ np.array([[c, s], [-s, c]]), np.full(4, z)]

    local = np.vstack([turned(0.0, -length / 2), turned(twist, length / 2)])
    r = np.eye(3) if rotation is None else np.asarray(rotation)
    return local @ r.T + np.asarray(center, dtype=float)


def random_pieces(rng: np.random.Generator, n: int, extent: float) -> np.ndarray:
    """Vertices (n, 8, 3) of random boxes and twisted hexahedra in a cube of side extent."""
    out = []
    for k in range(n):
        center = rng.uniform(0, extent, 3)
        rot = Rotation.random(random_state=rng).as_matrix()
        if k % 2:
            out.append(box_vertices(center, rng.uniform(0.2, 1.5, 3), rot))
        else:
            w, t, ln = rng.uniform(0.3, 2.0), rng.uniform(0.2, 1.0), rng.uniform(0.3, 2.0)
            out.append(twisted_vertices(center, w, t, ln, rng.uniform(-1.2, 1.2), rot))
    return np.stack(out)


def sdf_box(p: np.ndarray, center, half, rotation=None) -> np.ndarray:
    """Signed distance (n,) of points (n, 3) to a box, mm."""
    r = np.eye(3) if rotation is None else np.asarray(rotation)
    q = np.abs((np.atleast_2d(p) - center) @ r) - np.asarray(half)
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def sdf_sphere(p: np.ndarray, center, radius) -> np.ndarray:
    return np.linalg.norm(np.atleast_2d(p) - center, axis=1) - radius


def sdf_cylinder(p: np.ndarray, center, axis, radius, height) -> np.ndarray:
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    d = np.atleast_2d(p) - center
    t = d @ a
    radial = np.linalg.norm(d - t[:, None] * a, axis=1)
    q = np.c_[radial - radius, np.abs(t) - height / 2]
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def hull_distance(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Brute force: unsigned distance (n,) of points (n, 3) outside the hull of vertices."""
    hull = trimesh.convex.convex_hull(vertices)
    _, dist, _ = trimesh.proximity.closest_point(hull, np.atleast_2d(points))
    return dist


def inside_hull(points: np.ndarray, vertices: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Whether points (n, 3) lie in the convex hull of vertices (up to tol mm)."""
    hull = trimesh.convex.convex_hull(vertices)
    heights = np.atleast_2d(points) @ hull.face_normals.T - np.einsum(
        "fk,fk->f", hull.face_normals, hull.triangles[:, 0]
    )
    return heights.max(axis=1) <= tol


def coal_distance(a: coal.Convex, b: coal.Convex) -> float:
    """Plain coal signed distance, other (b) first as in the module."""
    result = coal.DistanceResult()
    identity = coal.Transform3s()
    return coal.distance(b, identity, a, identity, coal.DistanceRequest(), result)


@pytest.fixture
def count_calls(monkeypatch) -> Callable[[], int]:
    """Count coal.distance calls made through the module."""
    calls = [0]
    real = coal.distance

    def counting(*args):
        calls[0] += 1
        return real(*args)

    monkeypatch.setattr(col.coal, "distance", counting)
    return lambda: calls[0]


def check_witnesses(batch: col.DistanceBatch) -> None:
    """point_on_piece - point_on_other == distance * normal, unit normals."""
    np.testing.assert_allclose(np.linalg.norm(batch.normal, axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(
        batch.point_on_piece - batch.point_on_other,
        batch.distance[:, None] * batch.normal,
        atol=1e-6,
    )


# --------------------------------------------------------------------------- pieces


def test_hex_triangulation_is_a_closed_surface_over_all_vertices():
    edges = np.sort(col.HEX_TRIANGLES[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)
    assert set(col.HEX_TRIANGLES.ravel()) == set(range(8))


def test_piece_attributes():
    v = np.stack([box_vertices([1, 2, 3], [0.5, 1, 2]), twisted_vertices([0, 0, 0], 2, 1, 3, 0.7)])
    pieces = col.ConvexPieces(v)
    assert len(pieces) == 2
    np.testing.assert_allclose(pieces.centers, v.mean(axis=1))
    np.testing.assert_allclose(pieces.radii[0], np.sqrt(0.25 + 1 + 4))
    np.testing.assert_allclose(pieces.aabb_min, v.min(axis=1))
    np.testing.assert_allclose(pieces.aabb_max, v.max(axis=1))
    for convex, verts in zip(pieces.convexes, v, strict=True):
        np.testing.assert_array_equal(np.asarray(convex.points()), verts)
        np.testing.assert_allclose(np.asarray(convex.center), verts.mean(axis=0))
        assert convex.num_polygons == 12
    with pytest.raises(ValueError):
        col.ConvexPieces(np.zeros((2, 4, 3)))
    assert len(col.ConvexPieces(np.empty((0, 8, 3)))) == 0


def test_subset_and_concatenate_reuse_coal_objects():
    pieces = col.ConvexPieces(random_pieces(np.random.default_rng(3), 6, 10))
    sub = pieces.subset([4, 1])
    assert sub.convexes[0] is pieces.convexes[4]
    np.testing.assert_array_equal(sub.vertices, pieces.vertices[[4, 1]])
    both = col.ConvexPieces.concatenate([sub, pieces])
    assert len(both) == 8 and both.convexes[2] is pieces.convexes[0]
    np.testing.assert_array_equal(both.radii[2:], pieces.radii)


def test_clone_build_agrees_with_constructor():
    v = random_pieces(np.random.default_rng(5), 20, 6)
    fast = col.ConvexPieces(v)
    others = [col._hexahedron(x) for x in v[::-1]]
    for piece, other, verts, other_verts in zip(fast.convexes, others, v, v[::-1], strict=True):
        slow = col._hexahedron(verts)
        assert coal_distance(piece, other) == pytest.approx(coal_distance(slow, other), abs=1e-12)
        np.testing.assert_array_equal(np.asarray(other.points()), other_verts)


# --------------------------------------------------------------------------- twisted hexahedra


def test_fixed_triangulation_of_a_twisted_piece_is_not_its_hull():
    """Twisted one way, the fixed triangulation has reflex edges; support must not care."""
    convex = [
        trimesh.Trimesh(twisted_vertices([0, 0, 0], 2, 0.5, 1.5, t), col.HEX_TRIANGLES).is_convex
        for t in (0.8, -0.8)
    ]
    assert sorted(convex) == [False, True]


@pytest.mark.parametrize("twist", [0.8, -0.8, 1.5])
def test_twisted_piece_support_is_the_true_hull(twist):
    rng = np.random.default_rng(11)
    rot = Rotation.random(random_state=rng).as_matrix()
    verts = twisted_vertices([0, 0, 0], 2.0, 0.5, 1.5, twist, rot)
    pieces = col.ConvexPieces(verts[None])

    centers = rng.normal(size=(40, 3)) * 2.0
    inside = inside_hull(centers, verts)
    signed = np.where(inside, -1, 1) * hull_distance(centers, verts)
    assert inside.any() and (~inside).any()
    radius = 0.2
    for center, exp in zip(centers, signed - radius, strict=True):
        batch = col.distances_to_solid(pieces, solids.sphere_solid(center, radius))
        assert batch.distance[0] == pytest.approx(exp, abs=1e-5)
        assert inside_hull(batch.point_on_piece, verts).all()
        check_witnesses(batch)

    hull_piece = solids.convex_solid(verts).geometry  # coal built without qhull: hull from scipy
    others = col.ConvexPieces(random_pieces(rng, 30, 6) - 3.0)
    for convex in others.convexes:
        assert coal_distance(convex, pieces.convexes[0]) == pytest.approx(
            coal_distance(convex, hull_piece), abs=1e-5
        )


# --------------------------------------------------------------------------- obstacles

UNIT = np.stack([box_vertices([0, 0, 0], [0.5, 0.5, 0.5])])
ROT45 = Rotation.from_euler("z", 45, degrees=True).as_matrix()


def _obstacles(gap: float):
    """(solid, sdf) pairs whose analytic distance to the unit cube at the origin is gap."""
    r, h = 1.0, 0.8
    x_sphere = 0.5 + r + gap
    x_box = 0.5 + h * np.sqrt(2) + gap
    x_cap = 0.5 + 2.0 + gap
    return [
        (solids.sphere_solid([x_sphere, 0, 0], r), lambda p: sdf_sphere(p, [x_sphere, 0, 0], r)),
        (
            solids.box_solid([0.5 + h + gap, 0.1, 0], [2 * h] * 3),
            lambda p: sdf_box(p, [0.5 + h + gap, 0.1, 0], [h] * 3),
        ),
        (
            solids.box_solid([x_box, 0, 0], [2 * h, 2 * h, 4], ROT45),
            lambda p: sdf_box(p, [x_box, 0, 0], [h, h, 2], ROT45),
        ),
        (
            solids.cylinder_solid([0.5 + r + gap, 0, 0], [0, 1, 0], r, 4.0),
            lambda p: sdf_cylinder(p, [0.5 + r + gap, 0, 0], [0, 1, 0], r, 4.0),
        ),
        (
            solids.cylinder_solid([x_cap, 0, 0], [1, 0, 0], 0.3, 4.0),
            lambda p: sdf_cylinder(p, [x_cap, 0, 0], [1, 0, 0], 0.3, 4.0),
        ),
    ]


@pytest.mark.parametrize("gap", [1.25, 0.0, -0.2])
@pytest.mark.parametrize("which", range(5))
def test_distance_to_primitive_solids(gap, which):
    solid, sdf = _obstacles(gap)[which]
    batch = col.distances_to_solid(col.ConvexPieces(UNIT), solid)
    assert batch.distance[0] == pytest.approx(gap, abs=1e-5)
    np.testing.assert_allclose(batch.normal[0], [-1, 0, 0], atol=1e-5)
    check_witnesses(batch)
    assert sdf(batch.point_on_other)[0] == pytest.approx(0.0, abs=1e-5)
    assert sdf_box(batch.point_on_piece, [0, 0, 0], [0.5] * 3)[0] == pytest.approx(0.0, abs=1e-5)
    if gap > 0:
        assert batch.point_on_piece[0, 0] == pytest.approx(0.5, abs=1e-6)


def test_rotated_piece_against_sphere():
    rot = Rotation.from_euler("xyz", [0.3, -0.5, 1.1]).as_matrix()
    verts = box_vertices([1, 2, 3], [0.5, 1.0, 1.5], rot)
    center, radius = np.array([4.0, 5.0, 2.0]), 0.7
    batch = col.distances_to_solid(
        col.ConvexPieces(verts[None]), solids.sphere_solid(center, radius)
    )
    expected = sdf_box(center, [1, 2, 3], [0.5, 1.0, 1.5], rot)[0] - radius
    assert batch.distance[0] == pytest.approx(expected, abs=1e-6)
    check_witnesses(batch)


def test_solid_aabbs_enclose_the_shapes():
    axis = np.array([1.0, -2.0, 0.5])
    cyl = solids.cylinder_solid([1, 2, 3], axis, 2.0, 7.0)
    mesh = trimesh.creation.cylinder(2.0, 7.0, sections=256)
    mesh.apply_transform(
        trimesh.transformations.translation_matrix([1, 2, 3])
        @ np.r_[np.c_[solids.frame_with_z(axis), np.zeros(3)], [[0, 0, 0, 1]]]
    )
    np.testing.assert_allclose(cyl.aabb_min, mesh.bounds[0], atol=1e-3)
    np.testing.assert_allclose(cyl.aabb_max, mesh.bounds[1], atol=1e-3)
    rot = Rotation.from_euler("xyz", [0.2, 0.4, -0.9]).as_matrix()
    box = solids.box_solid([0, 1, 2], [1, 2, 3], rot)
    corners = box_vertices([0, 1, 2], [0.5, 1, 1.5], rot)
    np.testing.assert_allclose(box.aabb_min, corners.min(axis=0))
    np.testing.assert_allclose(box.aabb_max, corners.max(axis=0))
    with pytest.raises(ValueError):
        solids.box_solid([0, 0, 0], [1, 1, 1], np.diag([1.0, 2.0, 1.0]))
    np.testing.assert_allclose(solids.frame_with_z(axis)[:, 2], axis / np.linalg.norm(axis))


def test_cutoff_skips_far_pieces(count_calls):
    xs = np.array([1.2, 2.0, 5.0, 30.0])  # piece centres; sphere of radius 1 at the origin
    pieces = col.ConvexPieces(np.stack([box_vertices([x, 0, 0], [0.1] * 3) for x in xs]))
    batch = col.distances_to_solid(pieces, solids.sphere_solid([0, 0, 0], 1.0), cutoff=2.0)
    expected = xs - 0.1 - 1.0
    np.testing.assert_allclose(batch.distance[:2], expected[:2], atol=1e-6)
    assert np.all(np.isinf(batch.distance[2:])) and np.all(batch.distance[2:] > 0)
    assert np.isnan(batch.normal[2:]).all() and np.isnan(batch.point_on_piece[2:]).all()
    assert count_calls() == 2
    full = col.distances_to_solid(pieces, solids.sphere_solid([0, 0, 0], 1.0))
    np.testing.assert_allclose(full.distance, expected, atol=1e-6)


def test_cutoff_keeps_deep_penetration():
    """A piece deep inside a large solid penetrates by more than its radius: not skipped."""
    pieces = col.ConvexPieces(box_vertices([0.5, 0, 0], [0.5] * 3)[None])
    batch = col.distances_to_solid(pieces, solids.box_solid([0, 0, 0], [20, 20, 20]), cutoff=-2.0)
    assert batch.distance[0] == pytest.approx(-9.5 - 0.5)


# --------------------------------------------------------------------------- boundary

IMPLANT_LO = np.array([-30.0, -30.0, 0.0])
IMPLANT_HI = np.array([30.0, 30.0, 100.0])


@pytest.fixture(scope="module")
def implant() -> tuple[trimesh.Trimesh, solids.Solid]:
    mesh = trimesh.creation.box(extents=IMPLANT_HI - IMPLANT_LO)
    mesh.apply_translation((IMPLANT_LO + IMPLANT_HI) / 2)
    return mesh, solids.mesh_solid(mesh)


def test_box_pieces_inside_box_implant(implant):
    mesh, solid = implant
    rng = np.random.default_rng(2)
    verts = np.stack(
        [
            box_vertices(
                rng.uniform(IMPLANT_LO + 5, IMPLANT_HI - 5),
                rng.uniform(0.5, 3, 3),
                Rotation.random(random_state=rng).as_matrix(),
            )
            for _ in range(25)
        ]
    )
    batch = col.boundary_clearance(col.ConvexPieces(verts), mesh, solid)
    to_faces = np.concatenate([verts - IMPLANT_LO, IMPLANT_HI - verts], axis=2)  # (P, 8, 6)
    flat = to_faces.reshape(len(verts), -1)
    np.testing.assert_allclose(batch.distance, flat.min(axis=1), atol=1e-6)
    face = flat.argmin(axis=1) % 6
    inward = np.vstack([np.eye(3), -np.eye(3)])[face]
    np.testing.assert_allclose(batch.normal, inward, atol=1e-6)
    check_witnesses(batch)
    half = (IMPLANT_HI - IMPLANT_LO) / 2
    np.testing.assert_allclose(sdf_box(batch.point_on_other, IMPLANT_LO + half, half), 0, atol=1e-6)
    for p, v in zip(batch.point_on_piece, verts, strict=True):
        assert inside_hull(p, v).all()


def test_boundary_crossing_and_outside_pieces(implant):
    mesh, solid = implant
    rot = Rotation.from_euler("xyz", [0.2, -0.3, 0.4]).as_matrix()
    xs = np.array([28.0, 29.8, 30.4, 31.0, 36.0])
    verts = np.stack([box_vertices([x, 3.0, 40.0], [1.0, 1.5, 2.0], rot) for x in xs])
    batch = col.boundary_clearance(col.ConvexPieces(verts), mesh, solid)
    reach = verts[:, :, 0].max(axis=1) - 30.0  # how far each piece pokes past x = 30
    expected = np.where(reach < 0, -reach, -np.maximum(reach, 0))
    np.testing.assert_allclose(batch.distance, expected, atol=1e-6)
    assert batch.distance[0] > 0 and np.all(batch.distance[1:] < 0)
    np.testing.assert_allclose(batch.normal, np.tile([-1.0, 0, 0], (5, 1)), atol=1e-6)
    check_witnesses(batch)


def test_mesh_obstacle_is_a_surface(implant):
    """coal measures a BVH per triangle: a piece inside a closed mesh has a positive distance."""
    mesh, solid = implant
    pieces = col.ConvexPieces(box_vertices([0, 0, 50], [1, 1, 1])[None])
    assert col.distances_to_solid(pieces, solid).distance[0] == pytest.approx(29.0)
    assert col.boundary_clearance(pieces, mesh, solid).distance[0] == pytest.approx(29.0)


# --------------------------------------------------------------------------- pairs


def brute_force_pairs(a: col.ConvexPieces, b: col.ConvexPieces) -> np.ndarray:
    """All-pairs signed distance matrix (Pa, Pb)."""
    return np.array([[coal_distance(x, y) for y in b.convexes] for x in a.convexes])


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("cutoff", [0.0, 0.7, 3.0])
def test_pairwise_matches_brute_force(seed, cutoff):
    rng = np.random.default_rng(seed)
    a = col.ConvexPieces(random_pieces(rng, 40, 14))
    b = col.ConvexPieces(random_pieces(rng, 30, 14))
    full = brute_force_pairs(a, b)
    ia, ib, batch = col.pairwise_distances(a, b, cutoff)
    ea, eb = np.nonzero(full < cutoff)
    np.testing.assert_array_equal(ia, ea)
    np.testing.assert_array_equal(ib, eb)
    np.testing.assert_allclose(batch.distance, full[ea, eb], atol=1e-9)
    check_witnesses(batch)

    best = col.min_distance_between(a, b)
    assert best.distance[0] == pytest.approx(full.min(), abs=1e-9)
    check_witnesses(best)


@pytest.mark.parametrize("cutoff", [0.0, 1.5])
def test_pairs_between_groups_are_the_pairwise_distances_of_each_two_groups(cutoff):
    pieces = col.ConvexPieces(random_pieces(np.random.default_rng(5), 60, 14))
    group = np.repeat([0, 1, 2, 3], [20, 5, 25, 10])
    ia, ib, batch = col.pairwise_distances_between_groups(pieces, group, cutoff)
    expected = []
    for a in range(4):
        for b in range(a + 1, 4):
            first, second = np.flatnonzero(group == a), np.flatnonzero(group == b)
            ja, jb, part = col.pairwise_distances(
                pieces.subset(first), pieces.subset(second), cutoff
            )
            expected.append((first[ja], second[jb], part.distance, part.normal))
    got = (ia, ib, batch.distance, batch.normal)
    for found, wanted in zip(got, zip(*expected, strict=True), strict=True):
        np.testing.assert_array_equal(found, np.concatenate(wanted))
    check_witnesses(batch)


def test_min_distance_between_many_candidates(count_calls):
    rng = np.random.default_rng(4)
    a = col.ConvexPieces(random_pieces(rng, 150, 40))
    b = col.ConvexPieces(random_pieces(rng, 150, 40) + np.array([0.0, 0.0, 3.0]))
    best = col.min_distance_between(a, b)
    calls = count_calls()
    assert calls < 150 * 150 / 10
    assert best.distance[0] == pytest.approx(brute_force_pairs(a, b).min(), abs=1e-9)


def test_pairwise_with_itself_includes_self_pairs():
    pieces = col.ConvexPieces(random_pieces(np.random.default_rng(8), 10, 30))
    ia, ib, batch = col.pairwise_distances(pieces, pieces, 0.0)
    assert set(zip(ia, ib, strict=True)) >= {(i, i) for i in range(10)}
    assert np.all(batch.distance < 0)


def _row(y: float, n: int) -> col.ConvexPieces:
    """n pieces 2 x 2.5 x 7.5 mm along x (consecutive ones touch), centred at height y."""
    return col.ConvexPieces(
        np.stack([box_vertices([2.0 * k, y, 0], [1.0, 1.25, 3.75]) for k in range(n)])
    )


def test_far_rows_need_no_narrow_phase(count_calls):
    a, b = _row(0.0, 300), _row(50.0, 300)
    ia, ib, batch = col.pairwise_distances(a, b, 1.0)
    assert count_calls() == 0
    assert len(ia) == len(ib) == len(batch) == 0


def test_near_rows_cost_scales_with_neighbours(count_calls):
    a, b = _row(0.0, 300), _row(3.5, 300)  # 1 mm gap between the rows
    ia, ib, batch = col.pairwise_distances(a, b, 1.5)
    assert count_calls() < 4 * 300  # not 300 * 300
    assert np.all(np.abs(ia - ib) <= 1) and len(ia) == 3 * 300 - 2
    np.testing.assert_allclose(batch.distance, 1.0, atol=1e-6)
    np.testing.assert_allclose(batch.normal, np.tile([0, -1.0, 0], (len(ia), 1)), atol=1e-6)
    assert col.min_distance_between(a, b).distance[0] == pytest.approx(1.0, abs=1e-6)


def test_min_distance_between_empty():
    empty = col.ConvexPieces(np.empty((0, 8, 3)))
    assert col.min_distance_between(empty, _row(0.0, 3)).distance[0] == np.inf
    ia, ib, batch = col.pairwise_distances(empty, _row(0.0, 3), 1.0)
    assert len(ia) == len(ib) == len(batch) == 0


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    offset=st.tuples(*[st.floats(-4, 4)] * 3),
)
def test_broad_phase_bounds_never_exceed_the_distance(seed, offset):
    rng = np.random.default_rng(seed)
    a = col.ConvexPieces(random_pieces(rng, 2, 1))
    b = col.ConvexPieces(random_pieces(rng, 2, 1) + np.asarray(offset))
    ia, ib = np.array([0, 1, 0, 1]), np.array([0, 0, 1, 1])
    dc = np.linalg.norm(a.centers[ia] - b.centers[ib], axis=1)
    lower = col._pair_lower_bound(a, b, ia, ib, dc)
    exact = brute_force_pairs(a, b)[ia, ib]
    assert np.all(lower <= exact + 1e-9)
