"""Planar contours of closed meshes on axial slices: the ROI contours of the structure set.

A slice at height ``h`` (mm) cuts every triangle whose z range spans it; each cut triangle
gives one segment, and the segments of a slice are chained into closed loops at their shared
end points. The cut is made :data:`LIFT` mm above the slice so that no vertex or face of a mesh
(whose coordinates are often multiples of the voxel size) lies in the plane; the contour is
reported at the slice's own height. A slice that only touches the mesh, in a face lying in its
plane (a box's top at a multiple of the voxel size), has no contour: a cut :data:`LIFT` mm
below it must find the mesh too. So a contour is where the synthetic CT's voxels are, which
count points on the surface as outside.

All slices of a mesh are cut at once with numpy: the segments of every (triangle, slice) pair,
their end points merged by sorting, and the loops found by pointer jumping (:func:`_cycles`)
when every point ends exactly two segments, as on a closed mesh's section; any other graph is
walked point by point (:func:`_chain`).
"""

from __future__ import annotations

import numpy as np
import trimesh

from ribbonplan.geometry.inside import ragged_range

#: How far above the slice (mm) the plane cuts the mesh.
LIFT = 1e-4
#: End points of segments closer than this (mm) are the same point of a loop.
JOIN = 1e-6


def section_loops(mesh: trimesh.Trimesh, heights: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """The closed loops where the planes ``z = heights[k]`` (mm, ascending) cut ``mesh``.

    Returns:
        ``(k, xy)`` per loop: the slice index and the loop's (m, 2) x, y points (mm), m >= 3,
        without repeating the first point; the loops in the order of their first point, the
        smallest of the loop's (by slice, x, y).
    """
    heights = np.asarray(heights, dtype=float)
    triangles = np.asarray(mesh.triangles, dtype=float)
    slice_index, segments = _cut_segments(triangles, heights + LIFT)
    keep = _spanned(triangles[:, :, 2], heights - LIFT)[slice_index]
    slice_index, segments = slice_index[keep], segments[keep]
    point_slice, xy = np.repeat(slice_index, 2), segments.reshape(-1, 2)
    node, first = _merge_points(point_slice, xy)
    ends = node.reshape(-1, 2)
    order, lengths = _loops(ends[ends[:, 0] != ends[:, 1]], len(first))
    if len(lengths) == 0:
        return []
    starts = np.cumsum(lengths) - lengths
    points = xy[first][order]
    corner = _corners(points, lengths)
    kept = np.add.reduceat(corner.astype(np.int64), starts)
    loops = np.split(points[corner], np.cumsum(kept)[:-1])
    loop_slice = point_slice[first][order[starts]]
    return [(int(k), p) for k, p in zip(loop_slice, loops, strict=True) if len(p) >= 3]


def _cut_segments(triangles: np.ndarray, levels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P,) slice index and (P, 2, 2) x, y end points (mm) of the cut of every triangle of
    ``triangles`` (T, 3, 3) (mm) by every plane ``z = levels[k]`` (mm, ascending) crossing it,
    each segment from the cut of the triangle's first crossing edge (0-1, 1-2, 2-0)."""
    item, k = _crossings(triangles[:, :, 2], levels)
    if len(item) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2, 2))
    tri, level = triangles[item], levels[k]
    a, b = tri, np.roll(tri, -1, axis=1)  # edges 0-1, 1-2, 2-0
    above_a, above_b = a[:, :, 2] > level[:, None], b[:, :, 2] > level[:, None]
    crossing = above_a != above_b  # exactly two edges of each cut triangle
    fraction = (level[:, None] - a[:, :, 2]) / np.where(crossing, b[:, :, 2] - a[:, :, 2], 1.0)
    cut = a[:, :, :2] + fraction[:, :, None] * (b[:, :, :2] - a[:, :, :2])
    edges = np.nonzero(crossing)[1].reshape(-1, 2)
    rows = np.arange(len(item))[:, None]
    return k, cut[rows, edges]


def _crossings(z: np.ndarray, levels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (triangle, plane) pair where the plane ``z = levels[k]`` (mm, ascending) lies
    strictly inside the z range of the triangle with vertex heights ``z`` (T, 3) (mm), as the
    arrays of triangle and plane indices."""
    first, last = _level_range(z, levels)
    return ragged_range(first, last)


def _level_range(z: np.ndarray, levels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T,) the first and last index of the planes ``z = levels[k]`` (mm, ascending) strictly
    inside the z range of each triangle (vertex heights ``z`` (T, 3), mm); first > last when
    there is none."""
    first = np.searchsorted(levels, z.min(axis=1), side="right")
    last = np.searchsorted(levels, z.max(axis=1), side="left") - 1
    return first, last


def _spanned(z: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """(K,) whether the plane ``z = levels[k]`` (mm, ascending) lies strictly inside the z
    range of some triangle (vertex heights ``z`` (T, 3), mm)."""
    first, last = _level_range(z, levels)
    some = first <= last
    count = len(levels) + 1
    change = np.bincount(first[some], minlength=count) - np.bincount(
        last[some] + 1, minlength=count
    )
    return np.cumsum(change)[:-1] > 0


def _merge_points(slices: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct points among ``xy`` (n, 2) (mm) on the slices ``slices`` (n,): points of
    one slice within :data:`JOIN` mm (on its grid) are one. Returns (n,) each point's node
    and (N,) the index of each node's first point, the nodes sorted by slice, x, y."""
    grid = np.round(xy / JOIN).astype(np.int64)
    order = np.lexsort((grid[:, 1], grid[:, 0], slices))
    keys = np.column_stack([slices, grid])[order]
    new = np.ones(len(order), dtype=bool)
    new[1:] = np.any(keys[1:] != keys[:-1], axis=1)
    node = np.empty(len(order), dtype=np.int64)
    node[order] = np.cumsum(new) - 1
    return node, order[new]


def _corners(xy: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Which points of the closed loops ``xy`` (sum(lengths), 2) (mm, the loops one after the
    other, ``lengths`` (L,) points each) are not within :data:`JOIN` mm of the line through
    their neighbours (a mesh's quads cut in two give collinear pairs)."""
    begin = np.repeat(np.cumsum(lengths) - lengths, lengths)
    size = np.repeat(lengths, lengths)
    offset = np.arange(len(xy)) - begin
    before, after = xy[begin + (offset - 1) % size], xy[begin + (offset + 1) % size]
    chord = after - before
    cross = chord[:, 0] * (xy[:, 1] - before[:, 1]) - chord[:, 1] * (xy[:, 0] - before[:, 0])
    length = np.linalg.norm(chord, axis=1)
    return np.abs(cross) > JOIN * np.maximum(length, JOIN)


def _loops(ends: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The loops of the graph with edges ``ends`` (E, 2) on ``count`` nodes as in
    :func:`_chain`: their nodes one loop after the other and (L,) each loop's length."""
    cycles = _cycles(ends, count)
    if cycles is not None:
        return cycles
    loops = _chain(ends, count)
    nodes = np.array([n for loop in loops for n in loop], dtype=np.int64)
    return nodes, np.array([len(loop) for loop in loops], dtype=np.int64)


def _cycles(ends: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The loops :func:`_chain` finds when every node has no edge or two (the graph is
    cycles): ``None`` otherwise.

    Each edge ``e`` of ``ends`` (E, 2) gives two darts, ``2e`` from ``ends[e, 0]`` to
    ``ends[e, 1]`` and ``2e + 1`` back; a dart's successor leaves its end by the node's other
    edge, so every cycle is two cycles of darts, one per direction. :func:`_chain` starts a
    loop at its smallest node and leaves it by that node's first edge: that dart comes first
    in the darts sorted by node (stable), and its cycle of darts is the loop in order.

    Returns:
        The nodes of every loop, one loop after the other, in the order of their first
        (smallest) node, and (L,) each loop's length.
    """
    degree = np.bincount(ends.ravel(), minlength=count)
    if np.any((degree != 0) & (degree != 2)):
        return None
    source, target = ends.ravel(), ends[:, ::-1].ravel()
    darts = np.arange(len(source))
    order = np.argsort(source, kind="stable")  # each node's darts, first edge first
    start = np.cumsum(degree) - degree
    leave = order[start[target]]
    succ = np.where(leave != (darts ^ 1), leave, order[start[target] + 1])
    rank = np.empty_like(darts)
    rank[order] = darts
    first = _cycle_min(rank, succ)  # rank of each dart's cycle's first dart
    root = order[first]
    forward = np.flatnonzero(rank[root] == start[source[root]])
    steps = _steps_to(root, succ)
    size = np.bincount(first, minlength=len(darts))[first]
    position = (size - steps) % size
    forward = forward[np.lexsort((position[forward], first[forward]))]
    _, lengths = np.unique(first[forward], return_counts=True)
    return source[forward], lengths


def _cycle_min(values: np.ndarray, succ: np.ndarray) -> np.ndarray:
    """(n,) the smallest of ``values`` (n,) over each element's cycle of the permutation
    ``succ`` (n,), by pointer jumping: each round doubles the stretch of the cycle seen."""
    low, jump = values.copy(), succ.copy()
    while True:
        lower = np.minimum(low, low[jump])
        if np.array_equal(lower, low):
            return low
        low, jump = lower, jump[jump]


def _steps_to(root: np.ndarray, succ: np.ndarray) -> np.ndarray:
    """(n,) how many steps of the permutation ``succ`` (n,) take each element to ``root``,
    (n,) its cycle's chosen element (list ranking by pointer jumping)."""
    at_root = root == np.arange(len(root))
    jump = np.where(at_root, root, succ)
    steps = (~at_root).astype(np.int64)
    while not np.all(at_root[jump]):
        steps = steps + steps[jump]
        jump = jump[jump]
    return steps


def _chain(ends: np.ndarray, count: int) -> list[list[int]]:
    """Loops (lists of node indices) of the graph with edges ``ends`` (E, 2) on ``count``
    nodes, every node of degree 2 (a node of another degree ends its chain there)."""
    order = np.argsort(ends.ravel(), kind="stable")
    degree = np.bincount(ends.ravel(), minlength=count)
    start = np.concatenate([[0], np.cumsum(degree)])
    neighbour = ends[:, ::-1].ravel()[order].tolist()
    starts, degrees = start.tolist(), degree.tolist()
    seen = [False] * count
    loops = []
    for origin in range(count):
        if seen[origin] or degrees[origin] == 0:
            continue
        loop, previous, current = [], -1, origin
        while not seen[current]:
            seen[current] = True
            loop.append(current)
            options = neighbour[starts[current] : starts[current + 1]]
            following = [n for n in options if n != previous and not seen[n]]
            if not following:
                break
            previous, current = current, following[0]
        loops.append(loop)
    return loops
