"""The RRT's tree of poses and its nearest-node search by reachability distance.

The distance from a node to a target point is the paper's: the length of the circular arc
that leaves the node along its tangent and passes through the point, within the curvature
bound and the total curvature the node has left (:func:`reachability_distance`; ``inf`` when
there is none). The search may add the straight run the node needs first to twist its normal
into the arc's plane (:func:`twist_lead`, ``RRTSettings.twist_aware``), since the ribbon turns
only about its binormal. Nodes live in preallocated arrays (:class:`SearchTree`) so that the
distances of a point from every node are a few matrix-vector products; large trees are
searched exactly through a k-d tree prefilter (:class:`NearestNodeSearch`).

Lengths are millimetres, angles radians.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ribbonplan.planning.rrt.settings import RRTSettings
from ribbonplan.schema import Limits

__all__ = ["NearestNodeSearch", "SearchTree", "reachability_distance", "twist_lead"]


# ----------------------------------------------------------------------------- distances


def _arc_length(
    squared: np.ndarray,
    along: np.ndarray,
    side_squared: np.ndarray,
    max_curvature: float,
    turn_left: np.ndarray | float,
) -> np.ndarray:
    """Reachability arc lengths (mm), see :func:`reachability_distance`, from the squared chord
    (mm^2), its component along the tangent (mm) and the squared rest (mm^2)."""
    side = np.sqrt(side_squared)
    with np.errstate(invalid="ignore"):
        phi = np.arctan2(side, along)
        arc = np.where(along >= 0.0, np.sqrt(squared), np.inf)
        np.divide(squared * phi, side, out=arc, where=side > 0.0)
        reachable = (max_curvature * squared >= 2.0 * side) & (2.0 * phi <= turn_left)
    arc[~reachable] = np.inf
    return arc


def reachability_distance(
    positions: np.ndarray,
    tangents: np.ndarray,
    point: np.ndarray,
    max_curvature: float,
    turn_left: np.ndarray | float = math.inf,
) -> np.ndarray:
    """Length (mm) of the circular arc from each node through a point; ``inf`` if none.

    The arc leaves node ``i`` at ``positions[i]`` along ``tangents[i]`` and passes through
    ``point``. If the chord ``d`` makes the angle ``phi`` with the tangent, the arc turns by
    ``2 phi`` with radius ``|d| / (2 sin phi)`` and has length ``|d| phi / sin phi`` (``|d|``
    straight ahead; for a point behind the node, ``phi > pi/2``, it is the long arc). It
    exists when its radius is at least ``1 / max_curvature`` and its turn ``2 phi`` at most
    ``turn_left``; a point straight behind has none. The length is never below ``|d|``.

    Args:
        positions: (N, 3) node positions, mm.
        tangents: (N, 3) unit node tangents.
        point: (3,) the target point, mm.
        max_curvature: the curvature bound (1/mm), > 0.
        turn_left: (N,) or scalar: the total curvature (rad) each node has left.

    Returns:
        (N,) arc lengths, mm.
    """
    d = np.asarray(point, float) - np.asarray(positions, float)
    squared = np.einsum("ij,ij->i", d, d)
    along = np.einsum("ij,ij->i", d, np.asarray(tangents, float))
    side_squared = np.maximum(squared - along * along, 0.0)
    return _arc_length(squared, along, side_squared, max_curvature, turn_left)


def twist_lead(
    across_n: np.ndarray, across_b: np.ndarray, max_torsion: float, tolerance: float
) -> np.ndarray:
    """Length (mm) a node goes straight while it twists its normal into the plane of an arc.

    The arc to a point lies in the plane of the tangent and the point's offset across it,
    ``across_n`` along the normal and ``across_b`` along the binormal (mm). The ribbon turns
    only about its binormal, so its normal must first twist by the angle ``psi`` in
    [0, pi/2] between its line and that offset, which takes ``psi / max_torsion`` mm.
    Offsets shorter than ``tolerance`` mm need no twist.

    Returns:
        Lengths (mm), the shape of the inputs.
    """
    psi = np.arctan2(np.abs(across_b), np.abs(across_n))
    psi = np.where(across_n * across_n + across_b * across_b > tolerance * tolerance, psi, 0.0)
    return psi / max_torsion


# ----------------------------------------------------------------------------- the tree

_TREE_ARRAYS = (
    "poses",
    "axes",
    "dots",
    "norms",
    "parent",
    "steps",
    "curvature",
    "torsion",
    "domain",
)


class SearchTree:
    """A tree of poses in preallocated arrays, grown by doubling.

    Attributes:
        size: number of nodes.
        poses: (capacity, 4, 4) node poses, mm.
        axes: (4, capacity, 3) contiguous copies of the columns t, n, b, p of the poses.
        dots: (3, capacity) ``p . t``, ``p . n``, ``p . b`` (mm) and ``norms`` (capacity,)
            ``|p|^2`` (mm^2): with them the offsets of a point from every node are
            matrix-vector products.
        parent: (capacity,) parent index (-1 for the root).
        steps: (capacity, 3) the step ``(s, k, w)`` from the parent (mm, rad, rad).
        curvature, torsion: (capacity,) cumulative |k| and |w| from the root (rad).
        domain: (capacity,) squared dynamic-domain radius (mm^2): targets farther than its root
            from a node never select it (``inf`` until an extension from the node fails).
    """

    def __init__(self, root: np.ndarray, capacity: int) -> None:
        """A tree of the one node ``root`` (4, 4) with room for ``capacity`` nodes."""
        self.size = 0
        self.poses = np.zeros((capacity, 4, 4))
        self.axes = np.zeros((4, capacity, 3))
        self.dots = np.zeros((3, capacity))
        self.norms = np.zeros(capacity)
        self.parent = np.full(capacity, -1, dtype=np.int64)
        self.steps = np.zeros((capacity, 3))
        self.curvature = np.zeros(capacity)
        self.torsion = np.zeros(capacity)
        self.domain = np.full(capacity, np.inf)
        self._write(-1, np.zeros((1, 3)), root[None], np.zeros(1), np.zeros(1))

    def extend(self, parent: int, steps: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Add a chain of nodes from ``parent``: node ``j`` reached by ``steps[j]`` (k, 3) from
        the one before at ``poses[j]`` (k, 4, 4); their indices (k,)."""
        turns = np.abs(steps[:, 1:]).T  # (2, k): |k| and |w| (rad)
        totals = np.column_stack([[self.curvature[parent], self.torsion[parent]], turns])
        curvature, torsion = np.add.accumulate(totals, axis=1)[:, 1:]  # in order, as one by one
        return self._write(parent, steps, poses, curvature, torsion)

    def _write(self, parent: int, steps, poses, curvature, torsion) -> np.ndarray:
        """Store a chain of k nodes from ``parent``; their indices (k,)."""
        count = len(steps)
        while self.size + count > len(self.parent):
            self._grow()
        new = slice(self.size, self.size + count)
        frames = poses[:, :3].transpose(0, 2, 1)  # (k, 4, 3): rows t, n, b, p
        position = frames[:, 3]
        self.poses[new], self.axes[:, new] = poses, frames.transpose(1, 0, 2)
        self.dots[:, new] = (frames[:, :3] @ position[:, :, None])[..., 0].T
        self.norms[new] = (position[:, None, :] @ position[:, :, None])[:, 0, 0]
        index = np.arange(self.size, self.size + count)
        self.parent[new] = np.concatenate([[parent], index[:-1]])
        self.steps[new], self.curvature[new], self.torsion[new] = steps, curvature, torsion
        self.domain[new] = np.inf
        self.size += count
        return index

    def _grow(self) -> None:
        for name in _TREE_ARRAYS:
            old = getattr(self, name)
            axis = 1 if name in ("axes", "dots") else 0
            shape = list(old.shape)
            shape[axis] *= 2
            new = np.full(shape, np.inf if name == "domain" else 0, dtype=old.dtype)
            new[(slice(None),) * axis + (slice(0, old.shape[axis]),)] = old
            setattr(self, name, new)

    def path(self, node: int) -> tuple[np.ndarray, np.ndarray]:
        """Steps (T, 3) and poses (T+1, 4, 4) from the root to ``node``."""
        chain = [node]
        while self.parent[chain[-1]] >= 0:
            chain.append(int(self.parent[chain[-1]]))
        chain.reverse()
        return self.steps[chain[1:]].copy(), self.poses[chain].copy()


# ----------------------------------------------------------------------------- nearest node


class NearestNodeSearch:
    """Nearest-node search by reachability distance, exact, with a k-d tree prefilter.

    An arc is never shorter than its chord. From ``prefilter_min_nodes`` nodes on, a k-d tree
    over the node positions (rebuilt every ``prefilter_rebuild`` new nodes; newer nodes are
    taken directly) gives ``prefilter_neighbours`` Euclidean neighbours whose best distance
    ``D`` bounds the answer; only nodes whose chord is at most ``D`` are then evaluated (all of
    them when ``D`` is infinite or that is most of the tree, after which the prefilter rests
    for ``prefilter_backoff`` searches). Ties go to the lowest index, so the answer never
    depends on the prefilter (the ``RRTSettings`` fields of these names).

    Attributes:
        twist_tolerance: the ``twist_tolerance`` (mm) of :func:`twist_lead`, or None when the
            distance ignores torsion (``RRTSettings.twist_aware`` is False).
    """

    def __init__(self, tree: SearchTree, limits: Limits, settings: RRTSettings) -> None:
        """Search ``tree``, whose ribbon obeys ``limits``, as ``settings`` say."""
        self.tree = tree
        self.limits = limits
        self.settings = settings
        self.twist_tolerance = settings.twist_tolerance if settings.twist_aware else None
        self._kd: cKDTree | None = None
        self._built = 0
        self._skip = 0

    def __call__(self, point: np.ndarray) -> int | None:
        """Index of the node nearest to ``point`` (3,), or None if none can reach it."""
        return self.best(point)[0]

    def best(self, point: np.ndarray) -> tuple[int | None, float]:
        """The node nearest to ``point`` (3,) (None if none can reach it) and its distance."""
        tree, size = self.tree, self.tree.size
        chord = tree.norms[:size] - 2.0 * (tree.axes[3, :size] @ point) + point @ point
        np.maximum(chord, 0.0, out=chord)
        self._skip = max(self._skip - 1, 0)
        if size >= self.settings.prefilter_min_nodes and self._skip == 0:
            first = self._neighbours(point, size)
            bound = float(self._distance(first, point, chord[first]).min())
            if math.isfinite(bound):
                index = np.flatnonzero(chord <= bound * bound * (1 + 1e-9) + 1e-12)
                if 2 * len(index) < size:
                    return _argmin(self._distance(index, point, chord[index]), index)
            self._skip = self.settings.prefilter_backoff
        everything = self._distance(slice(0, size), point, chord)
        return _argmin(everything, np.arange(size))

    def best_of(self, points: np.ndarray) -> tuple[np.ndarray, int | None]:
        """Of ``points`` (P, 3), the one the tree reaches by the shortest distance (the first
        on ties) and its nearest node (None if no node reaches any): small trees all at once,
        large ones point by point through the prefilter."""
        tree, size = self.tree, self.tree.size
        if size >= self.settings.prefilter_min_nodes:
            found = [self.best(point) for point in points]
            best = int(np.argmin([length for _, length in found]))
            return points[best], found[best][0]
        columns = points.T  # (3, P)
        chord = tree.norms[:size, None] - 2.0 * (tree.axes[3, :size] @ columns)
        chord += np.einsum("ip,ip->p", columns, columns)
        np.maximum(chord, 0.0, out=chord)
        reach = self._distance(slice(0, size), columns, chord)  # (N, P)
        nearest = reach.min(axis=0)
        best = int(np.argmin(nearest))
        if not math.isfinite(nearest[best]):
            return points[best], None
        return points[best], int(np.argmin(reach[:, best]))

    def _neighbours(self, point: np.ndarray, size: int) -> np.ndarray:
        """The k-d tree's nearest nodes to ``point`` and every node added since its build."""
        if self._kd is None or size - self._built >= self.settings.prefilter_rebuild:
            self._kd, self._built = cKDTree(self.tree.axes[3, :size]), size
        _, near = self._kd.query(point, k=self.settings.prefilter_neighbours)
        return np.concatenate([np.asarray(near, dtype=np.int64), np.arange(self._built, size)])

    def _distance(
        self, index: np.ndarray | slice, point: np.ndarray, chord: np.ndarray
    ) -> np.ndarray:
        """Distances (mm) of the nodes at ``index`` whose squared chords are ``chord``: (n,) for
        one ``point`` (3,), (n, P) for points (3, P) and chords (n, P).

        The offsets are matrix-vector products over every node; the rest, elementwise, only
        for the nodes whose domain holds the point (the others are ``inf``)."""
        tree, limits = self.tree, self.limits

        def node(values: np.ndarray) -> np.ndarray:  # per-node values against the chords
            return values if chord.ndim == 1 else values[:, None]

        along = tree.axes[0, index] @ point - node(tree.dots[0, index])
        if self.twist_tolerance is not None:
            across_n = tree.axes[1, index] @ point - node(tree.dots[1, index])
            across_b = tree.axes[2, index] @ point - node(tree.dots[2, index])
        keep = chord <= node(tree.domain[index])

        def pick(values: np.ndarray) -> np.ndarray:  # the kept entries, flat
            return np.broadcast_to(values, chord.shape)[keep]

        chord_kept, along = chord[keep], pick(along)
        side_squared = np.maximum(chord_kept - along * along, 0.0)
        squared, lead = chord_kept, 0.0
        if self.twist_tolerance is not None:
            across = pick(across_n), pick(across_b)
            lead = twist_lead(*across, limits.max_torsion, self.twist_tolerance)
            torsion_left = limits.max_total_torsion - pick(node(tree.torsion[index]))
            lead[lead * limits.max_torsion > torsion_left] = np.inf
            along = along - lead
            squared = along * along + side_squared
        left = limits.max_total_curvature - pick(node(tree.curvature[index]))
        reach = np.full(chord.shape, np.inf)
        reach[keep] = _arc_length(squared, along, side_squared, limits.max_curvature, left) + lead
        return reach


def _argmin(distance: np.ndarray, index: np.ndarray) -> tuple[int | None, float]:
    best = int(np.argmin(distance))
    if not math.isfinite(distance[best]):
        return None, math.inf
    return int(index[best]), float(distance[best])
