"""Which points of a regular grid lie inside a closed mesh, exactly as trimesh's ray test
``mesh.contains`` decides them, without testing every point of the mesh's bounding box.

Each z column of the grid ``spacing * (i, j, k)`` is filled between pairs of its crossings with
the mesh, found by exact 2D orientation tests, and only the few points within a few micrometres
of the surface (where a float32 ray test and the exact geometry may disagree) go through
trimesh's ray test (:func:`ray_contains`). Tumour points (:mod:`ribbonplan.evaluation.coverage`),
organ points (:mod:`ribbonplan.evaluation.dose`) and the synthetic CT of
:mod:`ribbonplan.exporters.dicom` use it. Lengths are millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

#: Grid points closer than this to a tumour's surface, relative to its mesh's size plus its
#: distance from the origin, are classified by trimesh's ray test ``mesh.contains`` (whose
#: float32 arithmetic decides them); about 2 um for a 9 mm sphere 100 mm from the origin.
NEAR_SURFACE = 2.0**-16
#: Directions of :func:`ray_contains` (trimesh normalises them): trimesh's default direction
#: of ``contains``, then fixed replacements for its random second try.
RAY_DIRECTIONS = (
    np.array([0.4395064455, 0.617598629942, 0.652231566745]),
    np.array([-0.5883, 0.2315, 0.7748]),
    np.array([0.7071, -0.6052, 0.3657]),
)
#: Relative error bound of the float64 orientation test (Shewchuk's ccwerrboundA, rounded up);
#: closer calls are decided exactly (:func:`_exact_orientation`).
_ORIENT_ERROR = 1e-15
#: Relative slack when rounding a coordinate range to grid indices (the range only grows).
_INDEX_SLACK = 1e-9


@dataclass(frozen=True)
class GridBox:
    """The grid points ``spacing * (low + index)``, ``0 <= index < shape``, around one mesh.

    Attributes:
        spacing: grid spacing (mm).
        low: (3,) integer grid coordinates of the box's first point.
        shape: (3,) number of grid points along x, y, z.
    """

    spacing: float
    low: np.ndarray
    shape: np.ndarray

    @classmethod
    def around(cls, bounds: np.ndarray, spacing: float) -> GridBox:
        """The grid points within ``bounds`` (2, 3) (mm), the range of the brute-force test."""
        low = np.ceil(bounds[0] / spacing)
        high = np.floor(bounds[1] / spacing)
        if np.any(np.abs([low, high]) > 2.0**62):  # past int64: refused by the work limit
            return cls(spacing, np.zeros(3, np.int64), np.full(3, 2**62, np.int64))
        low, high = low.astype(np.int64), high.astype(np.int64)
        return cls(spacing, low, np.maximum(high - low + 1, 0))

    @property
    def size(self) -> float:
        """Number of grid points in the box (a float: it is counted before it is made)."""
        return float(np.prod(self.shape.astype(float)))

    def coordinate(self, axis: int, index: np.ndarray) -> np.ndarray:
        """Coordinates (mm) along ``axis`` of local indices ``index``."""
        return (index + self.low[axis]) * self.spacing

    def points(self, flat: np.ndarray) -> np.ndarray:
        """(n, 3) coordinates (mm) of the points with flat (C order) local indices ``flat``."""
        index = np.stack(np.unravel_index(flat, tuple(self.shape)), axis=1)
        return (index + self.low) * self.spacing

    def index_range(
        self, axis: int, low: np.ndarray, high: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """First and last local indices along ``axis`` of the grid points with coordinates in
        ``[low, high]`` (mm), clipped to the box; may include one more point at either end."""
        first = low / self.spacing
        last = high / self.spacing
        first = np.ceil(first - _INDEX_SLACK * (1 + np.abs(first))) - self.low[axis]
        last = np.floor(last + _INDEX_SLACK * (1 + np.abs(last))) - self.low[axis]
        first = np.maximum(np.nan_to_num(first, nan=0.0), 0)
        last = np.minimum(np.nan_to_num(last, nan=-1.0), self.shape[axis] - 1)
        return first.astype(np.int64), last.astype(np.int64)


def tumour_runs(mesh: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """(R, 4) runs ``(i, j, k_first, k_last)`` of grid points inside a closed mesh.

    The points are those of the brute-force test ``mesh.contains`` on every grid point of
    the mesh's bounding box: every z column is filled between pairs of its crossings with the
    surface (exact parity, :func:`column_crossings`), then :func:`ray_contains` decides the
    points near the surface (:func:`_near_surface`) and those of any column whose crossings
    do not pair up (none for a closed mesh).
    """
    box = GridBox.around(mesh.bounds, spacing)
    if np.any(box.shape == 0):
        return np.zeros((0, 4), dtype=np.int64)
    inside = np.zeros(tuple(box.shape), dtype=bool)
    column, z, odd = column_crossings(mesh, box)
    inside.flat[_parity_fill(column, z, box)] = True
    tolerance = NEAR_SURFACE * (float(np.abs(mesh.bounds).max()) + float(mesh.scale))
    check = np.union1d(_near_surface(mesh, box, tolerance), _column_points(odd, box))
    if len(check):
        inside.flat[check] = ray_contains(mesh, box.points(check))
    return _runs(inside, box)


def ray_contains(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """(n,) whether points (n, 3) (mm) are inside ``mesh`` by trimesh's ray test, made
    deterministic.

    This is ``mesh.contains`` (a point is inside when the rays from it along a direction and
    its opposite both cross the surface an odd number of times; outside when both cross it an
    even number of times or either misses the mesh), except that where the two rays disagree
    and both hit, it tries the fixed directions of :data:`RAY_DIRECTIONS` in turn instead of one
    random direction; a point no direction decides (on the surface) is outside. Points not
    strictly inside the mesh's bounding box are outside.
    """
    points = np.asarray(points, dtype=float)
    inside = np.zeros(len(points), dtype=bool)
    undecided = np.flatnonzero(trimesh.bounds.contains(mesh.bounds, points))
    for direction in RAY_DIRECTIONS:
        if len(undecided) == 0:
            break
        decided, odd = _ray_parity(mesh, points[undecided], direction)
        inside[undecided[decided]] = odd[decided]
        undecided = undecided[~decided]
    return inside


def _ray_parity(
    mesh: trimesh.Trimesh, points: np.ndarray, direction: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Both-way ray parity of points (n, 3) (mm) along ``direction`` (3,): (n,) whether it
    decides each point, and (n,) whether the decided point is inside."""
    count = len(points)
    rays = np.tile(direction, (count, 1))
    _, ray, _ = mesh.ray.intersects_location(
        np.vstack([points, points]), np.vstack([rays, -rays]), multiple_hits=True
    )
    hits = np.bincount(ray, minlength=2 * count).reshape(2, count)
    odd = hits % 2 == 1
    agree = odd[0] == odd[1]
    return agree | (hits == 0).any(axis=0), agree & odd[0]


def _triangle_bounds(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m, 3) lower and upper corners (mm) of the bounding boxes of triangles (m, 3, 3)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    return np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)


def ragged_range(first: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every ``(n, v)`` with ``first[n] <= v <= last[n]``, as the arrays ``n`` and ``v``."""
    count = np.maximum(last - first + 1, 0)
    item = np.repeat(np.arange(len(count)), count)
    offset = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    return item, first[item] + offset


def _ragged_pairs(
    u_range: tuple[np.ndarray, np.ndarray], w_range: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every ``(n, u, w)`` with ``u`` in ``u_range[n]`` and ``w`` in ``w_range[n]``
    (inclusive), as three arrays."""
    width = np.maximum(w_range[1] - w_range[0] + 1, 0)
    rows = np.where(width > 0, u_range[1], u_range[0] - 1)
    item, u = ragged_range(u_range[0], rows)
    row, w = ragged_range(w_range[0][item], w_range[1][item])
    return item[row], u[row], w


def column_crossings(
    mesh: trimesh.Trimesh, box: GridBox
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the grid's z columns cross the mesh surface.

    A column crosses a triangle when its (x, y) lies inside the triangle's projection, by
    orientation tests that are exact (float64 with an error bound, exact arithmetic when
    too close to call) with ties broken by simulation of simplicity (the column moved by
    (e, e^2), e -> 0). Each triangle edge is tested in one fixed direction, so that the two
    triangles of an edge agree and every column crosses a closed surface an even number of
    times.

    Returns:
        column: (C,) flat local (x, y) index of each crossing's column, ascending;
        z: (C,) crossing heights (mm), ascending within each column;
        odd: flat indices of the columns with an odd number of crossings (left out above).
    """
    triangles, faces = mesh.triangles, mesh.faces
    low, high = _triangle_bounds(triangles)
    item, ci, cj = _ragged_pairs(
        box.index_range(0, low[:, 0], high[:, 0]), box.index_range(1, low[:, 1], high[:, 1])
    )
    at = np.stack([box.coordinate(0, ci), box.coordinate(1, cj)], axis=1)
    xy = np.asarray(mesh.vertices[:, :2], dtype=float)
    value, side = zip(
        *(_edge_side(xy, faces[item, e], faces[item, (e + 1) % 3], at) for e in range(3)),
        strict=True,
    )
    hit = (side[0] != 0) & (side[0] == side[1]) & (side[1] == side[2])
    # value[e] is twice the area opposite vertex e + 2: barycentric weights of vertices 2, 0, 1.
    weights = np.stack([value[1], value[2], value[0]], axis=1)[hit]
    heights = triangles[item[hit], :, 2]
    z = np.sum(weights * heights, axis=1) / np.sum(weights, axis=1)
    z = np.clip(z, heights.min(axis=1), heights.max(axis=1))
    column = ci[hit] * box.shape[1] + cj[hit]
    order = np.lexsort((z, column))
    column, z = column[order], z[order]
    odd = np.flatnonzero(np.bincount(column, minlength=box.shape[0] * box.shape[1]) % 2)
    keep = ~np.isin(column, odd)
    return column[keep], z[keep], odd


def _edge_side(
    xy: np.ndarray, start: np.ndarray, end: np.ndarray, at: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Orientation of points ``at`` (n, 2) (mm) against directed edges ``start -> end``
    (vertex indices into ``xy`` (V, 2)).

    Returns:
        value: (n,) ``cross(end - start, at - start)`` in float64 (mm^2);
        side: (n,) its exact sign (+1 left, -1 right), 0 only for an edge of zero length.
            Each edge is evaluated from its lower-numbered vertex, so that both directions give
            opposite results bit for bit; a point on the edge's line counts as moved by
            (e, e^2), e -> 0.
    """
    first, second = np.minimum(start, end), np.maximum(start, end)
    flip = np.where(start > end, -1.0, 1.0)
    origin, direction = xy[first], xy[second] - xy[first]
    left = direction[:, 0] * (at[:, 1] - origin[:, 1])
    right = direction[:, 1] * (at[:, 0] - origin[:, 0])
    value = left - right
    side = np.sign(value)
    unsure = np.flatnonzero(np.abs(value) <= _ORIENT_ERROR * (np.abs(left) + np.abs(right)))
    if len(unsure):
        side[unsure] = _exact_orientation(xy[first[unsure]], xy[second[unsure]], at[unsure])
    tie = side == 0
    side[tie] = np.where(
        direction[tie, 1] != 0, -np.sign(direction[tie, 1]), np.sign(direction[tie, 0])
    )
    return value * flip, side * flip


def _exact_orientation(origin: np.ndarray, end: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(n,) exact signs (+1, 0, -1) of ``cross(end - origin, at - origin)`` for finite float
    points (n, 2) (mm): in float64 where no step of it rounds (:func:`_float_orientation`),
    else in integer arithmetic (:func:`_integer_orientation`)."""
    side, exact = _float_orientation(origin, end, at)
    rest = ~exact
    if rest.any():
        side[rest] = _integer_orientation(origin[rest], end[rest], at[rest])
    return side


def _float_orientation(
    origin: np.ndarray, end: np.ndarray, at: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Float64 ``cross(end - origin, at - origin)`` of points (n, 2) (mm): (n,) its sign, and
    (n,) whether that sign is exact because its four differences and two products do not
    round (their error terms, by Knuth's TwoSum and Dekker's TwoProduct, are zero). The
    differences must be zero or within ``2**-480 .. 2**480`` in size, so that no error term
    overflows or underflows; a final subtraction of exact products keeps its exact sign."""
    minuend = np.concatenate([end, at], axis=1)
    subtrahend = np.concatenate([origin, origin], axis=1)
    delta = minuend - subtrahend
    size = np.abs(delta)
    fits = (delta == 0) | ((size >= 2.0**-480) & (size <= 2.0**480))
    exact = np.all(fits & (_sum_error(minuend, -subtrahend) == 0), axis=1)
    dx, dy, px, py = delta[exact].T
    exact[exact] = (_product_error(dx, py) == 0) & (_product_error(dy, px) == 0)
    dx, dy, px, py = delta.T
    return np.sign(dx * py - dy * px), exact


def _sum_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rounding error ``a + b - fl(a + b)`` of float64 sums, exactly (Knuth's TwoSum; NaN on
    overflow)."""
    total = a + b
    b_part = total - a
    a_part = total - b_part
    return (a - a_part) + (b - b_part)


def _product_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rounding error ``a * b - fl(a * b)`` of float64 products, exactly for factors zero or
    within ``2**-480 .. 2**480`` in size (Dekker's TwoProduct with Veltkamp's splitting)."""
    a_high, a_low = _split(a)
    b_high, b_low = _split(b)
    product = a * b
    return ((a_high * b_high - product) + a_high * b_low + a_low * b_high) + a_low * b_low


def _split(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Float64 values split exactly into high and low halves of 26 significant bits each."""
    scaled = 134217729.0 * a  # 2**27 + 1
    high = scaled - (scaled - a)
    return high, a - high


def _integer_orientation(origin: np.ndarray, end: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(n,) exact signs (+1, 0, -1) of ``cross(end - origin, at - origin)`` for finite float
    points (n, 2) (mm).

    Each row's six coordinates are written exactly as integers times a common power of two
    (``mantissa * 2**(exponent - least exponent)``, Python integers in an object array), so
    the determinant is evaluated without rounding for the whole batch at once.
    """
    values = np.concatenate([origin, end, at], axis=1)
    mantissa, exponent = np.frexp(values)
    integer = (mantissa * 2.0**53).astype(np.int64).astype(object)
    shift = (exponent - exponent.min(axis=1, keepdims=True)).astype(object)
    ox, oy, ex, ey, ax, ay = (integer << shift).T
    value = (ex - ox) * (ay - oy) - (ey - oy) * (ax - ox)
    return (value > 0).astype(float) - (value < 0).astype(float)


def _parity_fill(column: np.ndarray, z: np.ndarray, box: GridBox) -> np.ndarray:
    """Flat local indices of the grid points between crossings ``2m`` and ``2m + 1`` of their
    column (``column``, ``z`` as from :func:`column_crossings`)."""
    enter, leave = z[0::2] / box.spacing, z[1::2] / box.spacing
    first = np.maximum(np.ceil(enter) - box.low[2], 0).astype(np.int64)
    last = np.minimum(np.floor(leave) - box.low[2], box.shape[2] - 1).astype(np.int64)
    item, k = ragged_range(first, last)
    return column[0::2][item] * box.shape[2] + k


def _column_points(columns: np.ndarray, box: GridBox) -> np.ndarray:
    """Flat local indices of every grid point of the given flat (x, y) columns."""
    item, k = ragged_range(
        np.zeros(len(columns), dtype=np.int64), np.full(len(columns), box.shape[2] - 1)
    )
    return columns[item] * box.shape[2] + k


def _near_surface(mesh: trimesh.Trimesh, box: GridBox, tolerance: float) -> np.ndarray:
    """Flat local indices (sorted, unique) of a superset of the grid points within
    ``tolerance`` (mm) of the mesh surface: those within it of a triangle's plane and of its
    bounding box, found along each triangle's dominant normal axis (at most about one point
    per grid line when the tolerance is below the spacing)."""
    triangles = mesh.triangles
    normal = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    size = np.sqrt(np.einsum("ij,ij->i", normal, normal))
    low, high = _triangle_bounds(triangles)
    flat = size <= 1e-12 * np.max(high - low, axis=1) ** 2  # degenerate: whole bounding box
    dominant = np.argmax(np.abs(normal), axis=1)
    low, high = low - tolerance, high + tolerance
    found = [np.zeros(0, dtype=np.int64)]
    for axis in range(3):
        u, w = (axis + 1) % 3, (axis + 2) % 3
        selected = np.flatnonzero(dominant == axis)
        item, cu, cw = _ragged_pairs(
            box.index_range(u, low[selected, u], high[selected, u]),
            box.index_range(w, low[selected, w], high[selected, w]),
        )
        tri = selected[item]
        n, corner = normal[tri], triangles[tri, 0]
        along = np.where(flat[tri], 1.0, n[:, axis])
        offset = n[:, u] * (box.coordinate(u, cu) - corner[:, u])
        offset += n[:, w] * (box.coordinate(w, cw) - corner[:, w])
        centre = corner[:, axis] - offset / along
        half = np.where(flat[tri], np.inf, tolerance * size[tri] / np.abs(along))
        first, last = box.index_range(
            axis,
            np.maximum(centre - half, low[tri, axis]),
            np.minimum(centre + half, high[tri, axis]),
        )
        row, k = ragged_range(first, last)
        index = np.empty((len(k), 3), dtype=np.int64)
        index[:, axis], index[:, u], index[:, w] = k, cu[row], cw[row]
        found.append(np.ravel_multi_index(tuple(index.T), tuple(box.shape)))
    return np.unique(np.concatenate(found))


def _runs(inside: np.ndarray, box: GridBox) -> np.ndarray:
    """(R, 4) runs ``(i, j, k_first, k_last)`` (global grid indices) of ``True`` along z."""
    step = np.diff(inside.view(np.int8), axis=2, prepend=0, append=0)
    i, j, first = np.nonzero(step == 1)
    last = np.nonzero(step == -1)[2] - 1
    return np.stack([i, j, first, last], axis=1) + box.low[[0, 1, 2, 2]]


def run_points(runs: np.ndarray) -> np.ndarray:
    """(N, 3) integer grid points of the union of runs (R, 4), sorted, without duplicates."""
    if len(runs) == 0:
        return np.zeros((0, 3))
    origin = runs[:, [0, 1, 2]].min(axis=0)
    rows = int(runs[:, 1].max() - origin[1] + 1)
    height = int(runs[:, 3].max() - origin[2] + 2)  # > any run, so runs never join columns
    column = (runs[:, 0] - origin[0]) * rows + (runs[:, 1] - origin[1])
    start = column * height + (runs[:, 2] - origin[2])
    stop = column * height + (runs[:, 3] - origin[2])
    order = np.argsort(start, kind="stable")
    start, reach = start[order], np.maximum.accumulate(stop[order])
    begins = np.ones(len(start), dtype=bool)
    begins[1:] = start[1:] > reach[:-1] + 1
    ends = np.append(begins[1:], True)
    _, flat = ragged_range(start[begins], reach[ends])
    column, k = np.divmod(flat, height)
    i, j = np.divmod(column, rows)
    return np.stack([i, j, k], axis=1) + origin


def grid_points_inside(mesh: trimesh.Trimesh, spacing: float, offset: float = 0.0) -> np.ndarray:
    """(N, 3) points ``spacing * ((i, j, k) + offset)`` (mm) inside the closed ``mesh``, as
    :func:`tumour_runs` decides them, sorted and without duplicates; ``offset`` 0.5 gives
    the centres of the grid's cells (a face on a grid plane then halves no cell layer)."""
    shift = spacing * offset
    moved = mesh.copy() if shift else mesh
    if shift:
        moved.apply_translation([-shift] * 3)
    return run_points(tumour_runs(moved, spacing)) * spacing + shift


def grid_box_size(mesh: trimesh.Trimesh, spacing: float) -> float:
    """Grid points of spacing ``spacing`` (mm) in the bounding box of ``mesh``: the work of
    :func:`grid_points_inside` (a float: it is counted before it is made)."""
    return GridBox.around(mesh.bounds, spacing).size


def inside_mask(
    mesh: trimesh.Trimesh, spacing: float, low: np.ndarray, shape: tuple[int, int, int]
) -> np.ndarray:
    """(nx, ny, nz) bool: whether each grid point ``spacing * (low + (i, j, k))`` (mm; ``low``
    (3,) integer grid coordinates of the first point) lies inside the closed ``mesh``, as
    :func:`tumour_runs` (and so ``mesh.contains``) decides; points of the mesh outside the
    box are left out."""
    mask = np.zeros(shape, dtype=bool)
    mark_inside(mask, mesh, spacing, low)
    return mask


def mark_inside(mask: np.ndarray, mesh: trimesh.Trimesh, spacing: float, low: np.ndarray) -> None:
    """Set True in ``mask`` (nx, ny, nz) bool the grid points inside ``mesh`` (as
    :func:`inside_mask`, on the grid of ``spacing`` mm from ``low``): the union of several
    meshes' masks without one full grid per mesh."""
    shape = mask.shape
    runs = tumour_runs(mesh, spacing) - np.asarray(low, dtype=np.int64)[[0, 1, 2, 2]]
    i, j = runs[:, 0], runs[:, 1]
    keep = (i >= 0) & (i < shape[0]) & (j >= 0) & (j < shape[1])
    first = np.maximum(runs[keep, 2], 0)
    last = np.minimum(runs[keep, 3], shape[2] - 1)
    item, k = ragged_range(first, last)
    mask[i[keep][item], j[keep][item], k] = True
