"""Stage 1: a sequential RRT over a scenario's ribbons (paper Sec. V-A, Algorithm 1).

Each ribbon grows one tree rooted at its start pose; the ribbons are planned one after
another, in a chosen order. Every ribbon's dwell segment is fixed geometry for every other
ribbon from the first tree on, and each solved ribbon's swept pieces become obstacles for the
ribbons after it. An iteration draws a target point (:mod:`.sampling`), picks the tree node
nearest to it by the reachability-guided distance (:func:`reachability_distance`), samples
``K`` step controls within the bounds from that node, integrates them at once and keeps the
one that ends closest to the point; the edge joins the tree when its swept volume keeps its
clearance (:mod:`.validity`). An edge that crosses the entry plane is shortened to end
exactly on it; if that last cross-section obeys the entry rule and the shortened edge is
clear, the ribbon is solved.

Deterministic: every draw comes from a numpy Generator seeded with ``(seed, ribbon index)``;
the time limit can only cut a run short. Lengths are millimetres, angles radians, times
seconds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.geometry.ribbon import dwell_vertices
from ribbonplan.io.schema import Limits
from ribbonplan.kinematics import propagate
from ribbonplan.plan import FAILED, Plan, RibbonPlan
from ribbonplan.planning.sampling import Footprints, TargetSampler, sample_controls
from ribbonplan.planning.status import (
    DESCRIPTIONS,
    INVALID_START,
    MAX_ITERATIONS,
    SOLVED,
    TIMEOUT,
)
from ribbonplan.planning.validity import (
    SAFETY_MARGIN,
    PieceChecker,
    corner_radius,
    edge_subdivision,
    edge_vertices,
    entry_fraction,
    entry_ok,
    path_pieces,
)
from ribbonplan.problem import Problem, RibbonSpec

__all__ = [
    "ORDERS",
    "RRTResult",
    "RRTSettings",
    "RibbonResult",
    "entry_distance",
    "plan_rrt",
    "planning_order",
    "reachability_distance",
]

#: Ribbon orders: as given, farthest from the entry region first, nearest first.
ORDERS = ("given", "farthest", "nearest")
#: The progress callback is called every this many iterations (and at the end of a ribbon).
PROGRESS_INTERVAL = 100
#: Trees with at least this many nodes use a k-d tree prefilter in the nearest-node search.
PREFILTER_MIN_NODES = 512
#: Euclidean neighbours the prefilter evaluates first to bound the reachability distance.
PREFILTER_NEIGHBOURS = 16
#: Initial node capacity of a tree (doubled when full).
INITIAL_CAPACITY = 1024

Progress = Callable[[str, int, int], None]


# ----------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class RRTSettings:
    """Settings of :func:`plan_rrt`.

    Attributes:
        seed: seed of every random draw (>= 0); ribbon ``i`` draws from ``(seed, i)``.
        time_limit: seconds allowed per ribbon (> 0, may be ``inf``).
        max_iterations: iterations (target points) allowed per ribbon (>= 1).
        controls_per_extension: K, the step controls sampled per extension (>= 1).
        goal_bias: the fraction of target points drawn from the entry region, in [0, 1].
        step_length: length (mm) of every step but the last; ``None`` is the scenario's
            ``max_step``.
        order: planning order of the ribbons, one of :data:`ORDERS`, by the distance of
            their start positions to the entry region.
    """

    seed: int = 0
    time_limit: float = 10.0
    max_iterations: int = 20_000
    controls_per_extension: int = 16
    goal_bias: float = 0.05
    step_length: float | None = None
    order: str = "given"

    def __post_init__(self) -> None:
        """Check every value; ``ValueError`` names the first bad one."""
        _require(
            _is_int(self.seed) and self.seed >= 0, f"seed must be an int >= 0, got {self.seed!r}"
        )
        _require(
            isinstance(self.time_limit, int | float) and self.time_limit > 0,
            f"time_limit must be a number of seconds > 0, got {self.time_limit!r}",
        )
        _require(
            _is_int(self.max_iterations) and self.max_iterations >= 1,
            f"max_iterations must be an int >= 1, got {self.max_iterations!r}",
        )
        _require(
            _is_int(self.controls_per_extension) and self.controls_per_extension >= 1,
            f"controls_per_extension must be an int >= 1, got {self.controls_per_extension!r}",
        )
        _require(
            isinstance(self.goal_bias, int | float) and 0.0 <= self.goal_bias <= 1.0,
            f"goal_bias must be a fraction in [0, 1], got {self.goal_bias!r}",
        )
        _require(
            self.step_length is None
            or (isinstance(self.step_length, int | float) and 0 < self.step_length < math.inf),
            f"step_length must be None or a length in mm > 0, got {self.step_length!r}",
        )
        _require(self.order in ORDERS, f"order must be one of {ORDERS}, got {self.order!r}")

    def resolved_step_length(self, problem: Problem) -> float:
        """The step length (mm) for ``problem``; ``ValueError`` if above its ``max_step``."""
        step = problem.limits.max_step if self.step_length is None else float(self.step_length)
        if step > problem.limits.max_step:
            raise ValueError(
                f"step_length {step} mm exceeds the scenario's max_step {problem.limits.max_step}"
            )
        return step


def _is_int(value: object) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class RibbonResult:
    """The RRT's outcome for one ribbon.

    Attributes:
        name: the ribbon's name.
        status: one of :mod:`ribbonplan.planning.status`.
        steps: (T, 3) steps ``(s, k, w)`` (mm, rad, rad) from the start to the entry plane;
            (0, 3) unless solved.
        poses: (T+1, 4, 4) poses, ``poses[0]`` the start pose, mm; (0, 4, 4) unless solved.
        reason: why it is not solved; ``None`` when solved.
        iterations: iterations run.
        tree_size: nodes in the tree at the end.
        collision_queries: edges (swept volumes) checked for collision.
        time: seconds spent on this ribbon.
    """

    name: str
    status: str
    steps: np.ndarray
    poses: np.ndarray
    reason: str | None
    iterations: int
    tree_size: int
    collision_queries: int
    time: float

    @property
    def solved(self) -> bool:
        """Whether the ribbon reached the entry region."""
        return self.status == SOLVED

    def stats(self) -> dict[str, float | int | str]:
        """Plain statistics (JSON-compatible) for plan files and reports."""
        return {
            "status": self.status,
            "iterations": self.iterations,
            "tree_size": self.tree_size,
            "collision_queries": self.collision_queries,
            "time": self.time,
        }


@dataclass(frozen=True)
class RRTResult:
    """The RRT's outcome for a whole problem.

    Attributes:
        ribbons: one result per ribbon, in the scenario's order.
        order: the ribbons' names in the order they were planned.
        time: total seconds.
        settings: the settings used.
    """

    ribbons: tuple[RibbonResult, ...]
    order: tuple[str, ...]
    time: float
    settings: RRTSettings

    @property
    def solved(self) -> bool:
        """Whether every ribbon is solved."""
        return all(ribbon.solved for ribbon in self.ribbons)

    def ribbon(self, name: str) -> RibbonResult:
        """The result of the ribbon called ``name``; ``KeyError`` if there is none."""
        for ribbon in self.ribbons:
            if ribbon.name == name:
                return ribbon
        raise KeyError(name)

    def to_plan(self, problem: Problem, delta: float = 1.0) -> Plan:
        """The plan (format ``ribbonplan/plan-1``) of these ribbons.

        Solved ribbons carry their poses and controls ``(s / delta, k / s, w / s)``; the
        others are ``"failed"`` with empty poses and controls and the reason. Each ribbon's
        ``extra["rrt"]`` and the plan's ``extra["stages"]["rrt"]`` hold the statistics.

        Args:
            problem: the problem these results were planned for.
            delta: the duration each control is held (time units of the speed), > 0.
        """
        names = [spec.name for spec in problem.ribbons]
        if names != [ribbon.name for ribbon in self.ribbons]:
            raise ValueError(f"these results are for ribbons {self.order}, the problem has {names}")
        ribbons = tuple(
            _ribbon_plan(spec, result, delta)
            for spec, result in zip(problem.ribbons, self.ribbons, strict=True)
        )
        stage = {"time": self.time, "order": list(self.order), "seed": self.settings.seed}
        return Plan(problem.name, delta, ribbons, {"stages": {"rrt": stage}})


def _ribbon_plan(spec: RibbonSpec, result: RibbonResult, delta: float) -> RibbonPlan:
    shape = (spec.name, spec.channels, spec.width, spec.thickness, spec.dwell_length)
    extra = {"rrt": result.stats()}
    if result.solved:
        name, channels, width, thickness, dwell = shape
        return RibbonPlan.from_steps(
            name, SOLVED, channels, width, thickness, dwell, result.poses, result.steps, delta,
            extra=extra,
        )  # fmt: skip
    reason = f"{result.status}: {result.reason}"
    return RibbonPlan(*shape[:1], FAILED, *shape[1:], np.zeros((0, 4, 4)), np.zeros((0, 3)),
                      reason=reason, extra=extra)  # fmt: skip


# ----------------------------------------------------------------------------- ordering


def entry_distance(entry: EntryRegion, points: np.ndarray) -> np.ndarray:
    """Euclidean distance (mm) from points (..., 3) to the (planar) entry region."""
    local = np.asarray(points, float) - entry.center
    height = local @ entry.normal
    a, b = local @ entry.u, local @ entry.v
    if entry.kind == "disk":
        beside = np.maximum(np.hypot(a, b) - entry.radius, 0.0)
    else:
        beside = np.hypot(
            np.maximum(np.abs(a) - entry.half_size[0], 0.0),
            np.maximum(np.abs(b) - entry.half_size[1], 0.0),
        )
    return np.hypot(height, beside)


def planning_order(problem: Problem, order: str) -> tuple[int, ...]:
    """Indices of the problem's ribbons in planning order (ties keep the scenario's order)."""
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
    count = len(problem.ribbons)
    if order == "given":
        return tuple(range(count))
    distance = entry_distance(problem.entry, np.stack([r.start[:3, 3] for r in problem.ribbons]))
    key = -distance if order == "farthest" else distance
    return tuple(int(i) for i in np.argsort(key, kind="stable"))


# ----------------------------------------------------------------------------- nearest node


def _arc_length(
    squared: np.ndarray,
    along: np.ndarray,
    side_squared: np.ndarray,
    max_curvature: float,
    turn_left: np.ndarray | float,
) -> np.ndarray:
    """Reachability arc lengths (mm) from the chord's squared length (mm^2), its component
    along the tangent (mm) and the square of the rest (mm^2); see
    :func:`reachability_distance`. NaN inputs (from infinite leads) give ``inf``."""
    side = np.sqrt(side_squared)
    with np.errstate(invalid="ignore"):
        phi = np.arctan2(side, along)
        straight = np.where(along >= 0.0, np.sqrt(squared), np.inf)
        arc = np.divide(squared * phi, side, out=straight, where=side > 0.0)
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
    straight ahead; behind the node, beyond a quarter turn of the chord, it is the long arc).
    It exists when its radius is at least ``1 / max_curvature`` and its turn ``2 phi`` at most
    ``turn_left``; a point straight behind has none.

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
    """Length (mm) a node goes straight while twisting its normal into the plane of an arc.

    The arc to a point lies in the plane of the tangent and the point's offset across it,
    ``across_n`` along the normal and ``across_b`` along the binormal (mm); the ribbon turns
    only about its binormal, so its normal must first twist by the angle ``psi`` in
    [0, pi/2] between its line and that offset, which takes ``psi / max_torsion`` mm.
    Offsets shorter than ``tolerance`` mm need no twist.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        psi = np.arctan(np.abs(across_b) / np.abs(across_n))
    psi = np.where(across_n * across_n + across_b * across_b > tolerance**2, psi, 0.0)
    return np.nan_to_num(psi, nan=0.0) / max_torsion


STEER = "arc"
GOAL_STEER = "point"
STEER_TWIST = True
TWIST_AWARE = True
TRIES = 1
PERSIST_TWIST = False
DOMAIN_RADIUS = 5.0
DOMAIN_FACTOR = math.inf
TWIST_HYSTERESIS = 1.0
LOOKAHEAD = False
PROBE = 0.0
TWIST_PHASE = False
TWIST_MIX = 0.25
RESTART = None
NOVELTY = False
MACRO = 1
NOVELTY_DISTANCE = 0.5
NOVELTY_COSINE = math.cos(0.1)
PROBE_BELOW = False
DOMAIN_INHERIT = False
TWIST_TOLERANCE = 2.0
CONNECT_STEPS = 100
CONNECT_ALL = False


def twist_towards(pose: np.ndarray, point: np.ndarray, previous: float = 0.0) -> float | None:
    """The twist (rad) about the tangent of ``pose`` (4, 4) that makes its normal (or its
    opposite) point towards ``point`` (3,) across the tangent; None if the point lies on the
    tangent line. The shorter way round, in [-pi/2, pi/2], unless the other way keeps the sign
    of the ``previous`` twist and is at most :data:`TWIST_HYSTERESIS` rad longer than a quarter
    turn."""
    d = point - pose[:3, 3]
    across_n, across_b = float(d @ pose[:3, 1]), float(d @ pose[:3, 2])
    if across_n == 0.0 and across_b == 0.0:
        return None
    angle = math.atan2(across_b, across_n)
    if angle > math.pi / 2:
        angle -= math.pi
    elif angle < -math.pi / 2:
        angle += math.pi
    other = angle - math.copysign(math.pi, angle)
    if previous * other > 0 and abs(other) <= math.pi / 2 + TWIST_HYSTERESIS:
        return other
    return angle


def entry_target(pose: np.ndarray, entry: EntryRegion, inset: float) -> np.ndarray | None:
    """Where the tangent ray of ``pose`` (4, 4) meets the entry plane, moved into the entry
    region shrunk by ``inset`` mm (radially for a disk, clamped for a rectangle), just beyond
    the plane; None if the ray does not point out of the implant."""
    t, p = pose[:3, 0], pose[:3, 3]
    rate = float(t @ entry.normal)
    if rate <= 0:
        return None
    if PROBE_BELOW:
        hit = p - entry.plane_offset(p) * entry.normal - entry.center
    else:
        hit = p - entry.plane_offset(p) / rate * t - entry.center
    a, b = float(hit @ entry.u), float(hit @ entry.v)
    if entry.kind == "disk":
        radius = max(entry.radius - inset, 0.0)
        scale = min(1.0, radius / max(math.hypot(a, b), 1e-12))
        a, b = a * scale, b * scale
    else:
        half = np.maximum(entry.half_size - inset, 0.0)
        a, b = float(np.clip(a, -half[0], half[0])), float(np.clip(b, -half[1], half[1]))
    return entry.center + a * entry.u + b * entry.v + 0.5 * entry.normal


def arc_point(
    pose: np.ndarray, point: np.ndarray, length: float, max_curvature: float
) -> np.ndarray | None:
    """The point (3,) at arc length ``length`` (mm) along the arc from ``pose`` (4, 4) that
    leaves along its tangent and passes through ``point`` (3,); the point itself when it is
    nearer than ``length`` along that arc; None when that arc is sharper than
    ``max_curvature`` (1/mm) or the point lies straight behind."""
    p, t = pose[:3, 3], pose[:3, 0]
    d = point - p
    along = float(d @ t)
    across = d - along * t
    side = float(np.linalg.norm(across))
    squared = float(d @ d)
    if side <= 1e-12 * math.sqrt(squared):
        if along < 0:
            return None
        return point if along <= length else p + length * t
    curvature = 2.0 * side / squared
    if curvature > max_curvature:
        return None
    phi = math.atan2(side, along)
    if squared * phi / side <= length:
        return point
    turn = length * curvature
    return p + (math.sin(turn) * t + (1.0 - math.cos(turn)) * across / side) / curvature


_TREE_ARRAYS = ("poses", "axes", "dots", "norms", "parent", "steps", "curvature", "torsion",
                "domain")  # fmt: skip


class _Tree:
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
        domain: (capacity,) dynamic-domain radius (mm): targets farther than this from a node
            never select it (``inf`` until an extension from the node fails).
    """

    def __init__(self, root: np.ndarray, capacity: int = INITIAL_CAPACITY) -> None:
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
        self._append(-1, np.zeros(3), root, 0.0, 0.0)

    def add(self, parent: int, step: np.ndarray, pose: np.ndarray) -> int:
        """Add the node reached from ``parent`` by ``step`` (3,) at ``pose`` (4, 4); its index."""
        return self._append(
            parent,
            step,
            pose,
            self.curvature[parent] + abs(step[1]),
            self.torsion[parent] + abs(step[2]),
        )

    def _append(self, parent: int, step, pose, curvature: float, torsion: float) -> int:
        if self.size == len(self.parent):
            self._grow()
        i = self.size
        frame = pose[:3].T  # rows t, n, b, p
        self.poses[i], self.axes[:, i] = pose, frame
        self.dots[:, i], self.norms[i] = frame[:3] @ frame[3], frame[3] @ frame[3]
        self.parent[i], self.steps[i] = parent, step
        self.curvature[i], self.torsion[i], self.domain[i] = curvature, torsion, np.inf
        self.size += 1
        return i

    def _grow(self) -> None:
        for name in _TREE_ARRAYS:
            old = getattr(self, name)
            axis = 1 if name in ("axes", "dots") else 0
            shape = list(old.shape)
            shape[axis] *= 2
            new = np.full(shape, np.inf if name == "domain" else 0, dtype=old.dtype)
            new[(slice(None),) * axis + (slice(0, old.shape[axis]),)] = old
            setattr(self, name, new)

    def position(self, node: int) -> np.ndarray:
        """(3,) position of a node, mm."""
        return self.axes[3, node]

    def path(self, node: int) -> tuple[np.ndarray, np.ndarray]:
        """Steps (T, 3) and poses (T+1, 4, 4) from the root to ``node``."""
        chain = [node]
        while self.parent[chain[-1]] >= 0:
            chain.append(int(self.parent[chain[-1]]))
        chain.reverse()
        return self.steps[chain[1:]].copy(), self.poses[chain].copy()


class _Nearest:
    """Nearest-node search by reachability distance, exact, with a chord-length prefilter.

    An arc is never shorter than its chord. Above :data:`PREFILTER_MIN_NODES` nodes, the
    squared chords of all nodes (one matrix-vector product) give the few nearest nodes, whose
    best arc length ``D`` bounds the answer; only nodes with a chord below ``D`` are then
    evaluated. Ties go to the lowest index, so the answer never depends on the prefilter.
    """

    def __init__(self, tree: _Tree, limits: Limits, twist_tolerance: float | None) -> None:
        self.tree = tree
        self.limits = limits
        self.twist_tolerance = twist_tolerance

    def _distance(self, index: np.ndarray | slice, point: np.ndarray, chord: np.ndarray):
        """Reachability distances (mm) of the nodes at ``index`` with squared chords ``chord``."""
        tree, limits = self.tree, self.limits
        along = tree.axes[0, index] @ point - tree.dots[0, index]
        side_squared = np.maximum(chord - along * along, 0.0)
        squared, lead = chord, 0.0
        if self.twist_tolerance is not None:
            across_n = tree.axes[1, index] @ point - tree.dots[1, index]
            across_b = tree.axes[2, index] @ point - tree.dots[2, index]
            psi = np.arctan2(np.abs(across_b), np.abs(across_n))
            psi[side_squared <= self.twist_tolerance**2] = 0.0
            lead = psi / limits.max_torsion
            lead[psi > limits.max_total_torsion - tree.torsion[index]] = np.inf
            along = along - lead
            squared = along * along + side_squared
        left = limits.max_total_curvature - tree.curvature[index]
        reach = _arc_length(squared, along, side_squared, limits.max_curvature, left)
        reach += lead
        reach[chord > tree.domain[index] ** 2] = np.inf
        return reach

    def __call__(self, point: np.ndarray) -> int | None:
        """Index of the node nearest to ``point`` (3,), or None if none can reach it."""
        tree, size = self.tree, self.tree.size
        chord = tree.norms[:size] - 2.0 * (tree.axes[3, :size] @ point) + point @ point
        np.maximum(chord, 0.0, out=chord)
        if size >= PREFILTER_MIN_NODES:
            first = np.argpartition(chord, PREFILTER_NEIGHBOURS)[:PREFILTER_NEIGHBOURS]
            bound = float(self._distance(first, point, chord[first]).min())
            if math.isfinite(bound):
                index = np.flatnonzero(chord <= bound * bound * (1 + 1e-9) + 1e-12)
                return _argmin(self._distance(index, point, chord[index]), index)
        return _argmin(self._distance(slice(0, size), point, chord), np.arange(size))


def _argmin(distance: np.ndarray, index: np.ndarray) -> int | None:
    best = int(np.argmin(distance))
    return int(index[best]) if math.isfinite(distance[best]) else None


# ----------------------------------------------------------------------------- one ribbon


@dataclass
class _Shared:
    """What every ribbon's planner shares: the problem, its settings and the fixed world."""

    problem: Problem
    settings: RRTSettings
    step_length: float
    checker: PieceChecker
    footprints: Footprints
    progress: Progress | None


class _RibbonPlanner:
    """The RRT of one ribbon (its index in the scenario is ``index``)."""

    def __init__(self, shared: _Shared, index: int) -> None:
        self.shared = shared
        self.index = index
        self.spec = shared.problem.ribbons[index]
        self.radius = corner_radius(self.spec.width, self.spec.thickness)
        targets, controls = (
            np.random.default_rng(s)
            for s in np.random.SeedSequence([shared.settings.seed, index]).spawn(2)
        )
        self.rng = controls
        self.sampler = TargetSampler(
            shared.problem, targets, shared.settings.goal_bias, shared.step_length,
            shared.footprints,
        )  # fmt: skip
        self.tree = _Tree(self.spec.start)
        limits = shared.problem.limits
        self.nearest = _Nearest(self.tree, limits, TWIST_TOLERANCE if TWIST_AWARE else None)
        self.queries = 0
        self.inset = shared.problem.clearance + self.spec.thickness / 2

    def run(self) -> RibbonResult:
        """Grow the tree until the entry region is reached or a limit runs out."""
        started = time.perf_counter()
        settings = self.shared.settings
        reason = self.shared.checker.start_problem(dwell_vertices(self.spec), self.index)
        if reason is not None:
            return self._result(INVALID_START, reason, 0, started)
        status, iteration = MAX_ITERATIONS, 0
        for iteration in range(1, settings.max_iterations + 1):
            if time.perf_counter() - started > settings.time_limit:
                status, iteration = TIMEOUT, iteration - 1
                break
            if RESTART and iteration % RESTART == 0:
                self._restart()
            solution = self._iterate()
            if iteration % PROGRESS_INTERVAL == 0:
                self._report(iteration)
            if solution is not None:
                self._report(iteration)
                return self._solved(*solution, iteration, started)
        self._report(iteration)
        limit = f"{settings.time_limit} s" if status == TIMEOUT else f"{iteration} iterations"
        reason = f"{DESCRIPTIONS[status]} ({limit}, tree of {self.tree.size} nodes)"
        return self._result(status, reason, iteration, started)

    def _dominated(self, node: int, step: np.ndarray, end: np.ndarray) -> bool:
        """Whether a node with nearly the same pose and no more curvature and torsion used
        already exists."""
        tree, size = self.tree, self.tree.size
        p = end[:3, 3]
        chord = tree.norms[:size] - 2.0 * (tree.axes[3, :size] @ p) + p @ p
        close = np.flatnonzero(chord < NOVELTY_DISTANCE**2)
        if len(close) == 0:
            return False
        same = (tree.axes[0, close] @ end[:3, 0] > NOVELTY_COSINE) & (
            np.abs(tree.axes[2, close] @ end[:3, 2]) > NOVELTY_COSINE
        )
        curvature = tree.curvature[node] + abs(step[1])
        torsion = tree.torsion[node] + abs(step[2])
        cheaper = (tree.curvature[close] <= curvature + 1e-9) & (
            tree.torsion[close] <= torsion + 1e-9
        )
        return bool(np.any(same & cheaper))

    def _restart(self) -> None:
        self.tree = _Tree(self.spec.start)
        self.nearest = _Nearest(self.tree, self.shared.problem.limits, self.nearest.twist_tolerance)

    def _report(self, iteration: int) -> None:
        if self.shared.progress is not None:
            self.shared.progress(self.spec.name, iteration, self.tree.size)

    def _iterate(self) -> tuple[int, np.ndarray, np.ndarray] | None:
        """One RRT iteration; the solution (node, last step, last pose) if it reached the goal."""
        point, goal = self.sampler.next()
        if TWIST_MIX is not None:
            self.nearest.twist_tolerance = (
                TWIST_TOLERANCE if self.rng.uniform() < TWIST_MIX else None
            )
        node = self.nearest(point)
        if node is None:
            return None
        if goal:
            return self._connect(node, point)
        outcome = self._extend(node, point, False)
        if isinstance(outcome, tuple):
            return outcome
        if outcome is not None and PROBE and self.rng.uniform() < PROBE:
            target = entry_target(self.tree.poses[outcome], self.shared.problem.entry, self.inset)
            if target is not None:
                return self._connect(outcome, target)
        return None

    def _connect(self, node: int, point: np.ndarray) -> tuple[int, np.ndarray, np.ndarray] | None:
        """Extend from ``node`` towards an entry point step by step until the goal is reached
        (the solution) or an extension fails."""
        for _ in range(CONNECT_STEPS):
            outcome = self._extend(node, point, True)
            if outcome is None or isinstance(outcome, tuple):
                return outcome
            node = outcome
        return None

    def _extend(self, node: int, point: np.ndarray, goal: bool) -> int | tuple | None:
        """Extend ``node`` towards ``point``: the new node, None, or a solution."""
        tree, limits = self.tree, self.shared.problem.limits
        pose = tree.poses[node]
        controls = sample_controls(
            self.rng,
            self.shared.settings.controls_per_extension,
            self.shared.step_length,
            limits,
            limits.max_total_curvature - tree.curvature[node],
            limits.max_total_torsion - tree.torsion[node],
            twist_towards(pose, point, tree.steps[node][2]) if STEER_TWIST else None,
            (tree.steps[node][2] * self.shared.step_length / tree.steps[node][0] if node else 0.0)
            if PERSIST_TWIST
            else None,
        )
        twisting = False
        if TWIST_PHASE:
            psi = twist_towards(pose, point, tree.steps[node][2])
            d = point - pose[:3, 3]
            side = np.linalg.norm(d - (d @ pose[:3, 0]) * pose[:3, 0])
            if (
                psi is not None
                and side > TWIST_TOLERANCE
                and abs(psi) / limits.max_torsion >= self.shared.step_length
            ):
                bound = min(
                    limits.max_torsion * self.shared.step_length,
                    limits.max_total_torsion - tree.torsion[node],
                )
                controls[:, 2] = np.clip(psi, -bound, bound)
                twisting = True
        repeats = np.ones(len(controls), dtype=int)
        if MACRO > 1:
            repeats = self.rng.integers(1, MACRO + 1, size=len(controls))
            left = np.array(
                [
                    limits.max_total_curvature - tree.curvature[node],
                    limits.max_total_torsion - tree.torsion[node],
                ]
            )
            with np.errstate(divide="ignore"):
                most = np.floor(
                    np.min(left / np.maximum(np.abs(controls[:, 1:]), 1e-300), axis=1) + 1e-9
                )
            repeats = np.maximum(1, np.minimum(repeats, most)).astype(int)
        longs = controls * repeats[:, None]
        ends = propagate(pose, longs)
        if twisting:
            order = np.argsort(
                np.linalg.norm(
                    ends[:, :3, 3] - (pose[:3, 3] + self.shared.step_length * pose[:3, 0]), axis=1
                ),
                kind="stable",
            )
        else:
            order = self._select(pose, node, point, longs, ends, goal, repeats)
        if order is None:
            return None
        for best in order[:TRIES]:
            step, end, count = controls[best], ends[best], int(repeats[best])
            if self.shared.problem.entry.plane_offset(end[:3, 3]) >= 0.0:
                solution = self._goal(node, step, count)
                if solution is not None:
                    return solution
                continue
            if NOVELTY and self._dominated(node, step, end):
                return None
            if self._edge_free(pose, longs[best]):
                child = node
                for _ in range(count):
                    child = tree.add(child, step, propagate(tree.poses[child], step))
                if DOMAIN_INHERIT:
                    tree.domain[child] = tree.domain[node]
                if LOOKAHEAD and DOMAIN_RADIUS is not None:
                    ahead = np.array([self.shared.step_length, 0.0, 0.0])
                    if not self._edge_free(end, ahead):
                        tree.domain[child] = DOMAIN_RADIUS
                return child
        if DOMAIN_RADIUS is not None:
            gap = float(np.linalg.norm(point - pose[:3, 3]))
            tree.domain[node] = min(tree.domain[node], DOMAIN_RADIUS, DOMAIN_FACTOR * gap)
        return None

    def _select(self, pose, node, point, controls, ends, goal, repeats) -> np.ndarray | None:
        """Candidate indices in order of preference, or None."""
        limits = self.shared.problem.limits
        if (GOAL_STEER if goal else STEER) == "point":
            aim = point
        else:
            aim = np.empty((len(controls), 3))
            for r in np.unique(repeats):
                target = arc_point(pose, point, self.shared.step_length * r, limits.max_curvature)
                if target is None:
                    return None
                aim[repeats == r] = target
        return np.argsort(np.linalg.norm(ends[:, :3, 3] - aim, axis=-1), kind="stable")

    def _edge_free(self, pose: np.ndarray, step: np.ndarray) -> bool:
        self.queries += 1
        counts, errors = edge_subdivision(step[None], self.radius)
        vertices = edge_vertices(pose, step, int(counts[0]), self.spec.width, self.spec.thickness)
        return self.shared.checker.free(vertices, np.full(len(vertices), errors[0]), self.index)

    def _goal(self, node: int, step: np.ndarray, count: int = 1) -> tuple | None:
        """Shorten an edge of ``count`` equal steps crossing the entry plane to end on it; the
        solution (node, last steps (n, 3), last pose) if valid."""
        problem, pose = self.shared.problem, self.tree.poses[node]
        total = count * step
        short = entry_fraction(pose[None], total[None], problem.entry)[0] * total
        pieces = max(1, math.ceil(short[0] / self.shared.step_length - 1e-9))
        steps = np.tile(short / pieces, (pieces, 1))
        end = pose
        for each in steps:
            end = propagate(end, each)
        margin = problem.clearance + SAFETY_MARGIN
        if not entry_ok(end, self.spec.width, self.spec.thickness, problem.entry, margin):
            return None
        if not self._edge_free(pose, short):
            return None
        return node, steps, end

    def _solved(self, node: int, step, end, iteration: int, started: float) -> RibbonResult:
        steps, poses = self.tree.path(node)
        last = [poses[-1]]
        for each in step:
            last.append(propagate(last[-1], each))
        steps, poses = np.vstack([steps, step]), np.concatenate([poses, np.stack(last[1:])])
        vertices, errors = path_pieces(poses, steps, self.spec.width, self.spec.thickness)
        self.shared.checker.fixed.add(vertices, errors, self.index)
        self.shared.footprints.add(poses, self.spec.width, self.spec.thickness,
                                   self.shared.problem.clearance)  # fmt: skip
        return self._result(SOLVED, None, iteration, started, steps, poses)

    def _result(self, status, reason, iteration, started, steps=None, poses=None) -> RibbonResult:
        return RibbonResult(
            name=self.spec.name,
            status=status,
            steps=np.zeros((0, 3)) if steps is None else steps,
            poses=np.zeros((0, 4, 4)) if poses is None else poses,
            reason=reason,
            iterations=iteration,
            tree_size=self.tree.size,
            collision_queries=self.queries,
            time=time.perf_counter() - started,
        )


# ----------------------------------------------------------------------------- entry point


def plan_rrt(
    problem: Problem, settings: RRTSettings | None = None, progress: Progress | None = None
) -> RRTResult:
    """Plan every ribbon of ``problem`` with the sequential RRT.

    Args:
        problem: the problem (see :func:`ribbonplan.io.scenario.load_scenario`).
        settings: the planner's settings; ``RRTSettings()`` if None.
        progress: optional ``(ribbon_name, iteration, tree_size) -> None``, called every
            :data:`PROGRESS_INTERVAL` iterations and once at the end of each ribbon.

    Returns:
        The results, one per ribbon in the scenario's order. A ribbon that is not solved has
        a status saying why; nothing is raised for "no path found".

    Raises:
        ValueError: the settings do not fit the problem (a step length above ``max_step``).
    """
    settings = RRTSettings() if settings is None else settings
    started = time.perf_counter()
    shared = _Shared(
        problem, settings, settings.resolved_step_length(problem), PieceChecker(problem),
        Footprints(), progress,
    )  # fmt: skip
    for i, spec in enumerate(problem.ribbons):
        shared.checker.fixed.add(dwell_vertices(spec)[None], 0.0, i)
    order = planning_order(problem, settings.order)
    results: dict[int, RibbonResult] = {}
    for index in order:
        results[index] = _RibbonPlanner(shared, index).run()
    return RRTResult(
        ribbons=tuple(results[i] for i in range(len(problem.ribbons))),
        order=tuple(problem.ribbons[i].name for i in order),
        time=time.perf_counter() - started,
        settings=settings,
    )
