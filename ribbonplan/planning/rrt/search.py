"""The RRT of one ribbon (paper Sec. V-A, Algorithm 1): one tree grown from its start pose.

An iteration draws a target point (:mod:`.sampling`) and picks the node nearest to it by the
reachability-guided distance (:mod:`.tree`): the paper's arc length plus the straight run
the node needs first to twist its normal into the arc's plane (``RRTSettings.twist_aware``).
From that node it samples ``K`` step controls within the bounds (the twist of most of them
turning the normal towards the point, ``RRTSettings.steer_probability``), integrates them at
once and keeps the one ending closest to the point one step along the reachability arc
(:func:`~.sampling.arc_point`); the edge joins the tree when its swept volume keeps its
clearance (:mod:`.validity`).

Additions to the paper's algorithm, each measured with ``benchmarks/rrt.py`` and each tuned by
fields of :class:`~.settings.RRTSettings`:

* Connect: a target is followed step after step for up to ``connect_steps`` steps, a
  free-space target until the tree is within one step of it, an entry-region target (the
  best of ``goal_candidates`` draws, aimed at straight) until the goal or a collision.
  A free-space target that no node can reach makes the iteration a goal iteration (ribbons
  that start facing the entry, with the implant behind them, then need few iterations).
* Batched checks: a connect steers ``first_run`` steps (then twice as many, and so on)
  before it checks their edges in one call (:meth:`~.validity.PieceChecker.first_blocked`);
  the steps before the first blocked edge join the tree, as with a check per step (only the
  draws of the steps after it are spent), for a fraction of the broad-phase cost; the
  look-ahead of the nodes it adds (below) shares that call
  (:meth:`~.validity.PieceChecker.first_blocked_ahead`).
* Dynamic domains: a node whose extension failed, or (for nodes grown towards free-space
  targets) whose straight continuation for ``lookahead`` mm is blocked, only serves
  targets within ``domain_radius``.
* The twist lead in the distance, above.
* Bridge targets: some free-space targets are midpoints between two obstacles
  (:mod:`.sampling`), which marks narrow passages such as the slot of narrow-passage.
* Passage iterations: after ``passage_after`` iterations, a fraction ``passage_bias`` of them
  pick a narrow passage found at bridge midpoints (:mod:`.passages`) and connect the node
  nearest to the start of its line along the line (a pure-pursuit aim) while the twist lays
  the normal across the gap: a ribbon wider than a gap passes it only edge-on, a pose random
  targets almost never give (narrow-slot-4.25mm: the tree reached the slot with 1250
  nodes over its width, 9 of them within 10 degrees of the twist and tangent it needs).
* Restarts: a tree that has not reached the goal after ``restart_iterations`` iterations
  (then ``restart_growth`` times as many, and so on) is dropped and grown anew.

An edge that crosses the entry plane is shortened to end exactly on it; if that last
cross-section obeys the entry rule and the shortened edge is clear, the ribbon is solved. A
ribbon that is not says where its tree came closest to the entry plane, the totals left there
and the narrow gap ahead (:meth:`RibbonSearch._diagnosis`).
The outcome is the ribbon's :class:`~ribbonplan.plans.RibbonPlan`, with the search's
deterministic statistics in ``extra["rrt"]``.

Lengths are millimetres, angles radians, times seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ribbonplan.geometry.ribbon import dwell_vertices, piece_vertices, section_corner_radius
from ribbonplan.kinematics import propagate
from ribbonplan.planning.rrt.passages import PassageLine, Passages, find_passages
from ribbonplan.planning.rrt.sampling import (
    ControlSampler,
    Footprints,
    TargetSampler,
    arc_point,
    twist_towards,
)
from ribbonplan.planning.rrt.settings import CLOCKS, RRTSettings
from ribbonplan.planning.rrt.steering import best_step
from ribbonplan.planning.rrt.tree import NearestNodeSearch, SearchTree
from ribbonplan.planning.rrt.validity import (
    PieceChecker,
    edge_subdivision,
    edge_vertices,
    entry_fraction,
    entry_ok,
    path_pieces,
)
from ribbonplan.plans import RibbonPlan, failed_ribbon, solved_ribbon
from ribbonplan.problem import Problem
from ribbonplan.status import DESCRIPTIONS, INVALID_START, MAX_ITERATIONS, SOLVED, TIMEOUT

__all__ = ["PROGRESS_INTERVAL", "Attempt", "Progress", "RibbonSearch"]

#: The progress callback is called every this many iterations (and at the end of a ribbon).
#: Not a tuning of the search: it changes what is reported, never what is planned.
PROGRESS_INTERVAL = 100

#: A progress callback: ``(ribbon_name, iteration, tree_size) -> None``.
Progress = Callable[[str, int, int], None]


class _Solution(NamedTuple):
    """A goal reached: the last node, the shortened last step (3,) and the last pose (4, 4)."""

    node: int
    step: np.ndarray
    pose: np.ndarray


class _Run(NamedTuple):
    """Steps steered from a node, before their edges are checked.

    Attributes:
        steps: J steps ``(s, k, w)`` (3,) (mm, rad, rad).
        poses: (P+1, 4, 4) the cross-sections from the node's pose through every sub-piece of
            the steps, mm; sub-piece p lies between ``poses[p]`` and ``poses[p + 1]``.
        ends: J indices into ``poses`` of each step's end.
        errors: (P,) hull error (mm) of each sub-piece.
        crossing: the step (3,) after them that crosses the entry plane, or None.
        done: whether the connect ends after them (the plane is crossed, the free-space target
            is within one step, or no arc reaches it).
    """

    steps: list[np.ndarray]
    poses: np.ndarray
    ends: list[int]
    errors: np.ndarray
    crossing: np.ndarray | None
    done: bool


@dataclass(frozen=True)
class Attempt:
    """One attempt at the sequence of ribbons: what the search of every ribbon in it shares.

    Attributes:
        problem: the problem.
        settings: the planner's settings.
        step_length: the resolved step length (mm).
        checker: the clearance checks against the fixed world so far (dwell boxes, solved
            ribbons), built with the RRT's distance (:func:`~ribbonplan.tolerances.rrt_distance`).
        footprints: the solved ribbons, avoided approximately by the target draws.
        progress: the progress callback, or None.
        number: the attempt, from 0; the draws of every attempt after the first differ.
    """

    problem: Problem
    settings: RRTSettings
    step_length: float
    checker: PieceChecker
    footprints: Footprints
    progress: Progress | None
    number: int


class RibbonSearch:
    """The RRT of one ribbon (its index in the scenario is ``index``)."""

    def __init__(self, attempt: Attempt, index: int) -> None:
        """The search of ribbon ``index`` of the problem in ``attempt``, with a tree of its
        start pose and generators seeded with ``(seed, index)`` (and the attempt's number
        from the second attempt on)."""
        self.attempt = attempt
        self.problem = attempt.problem
        self.settings = settings = attempt.settings
        self.index = index
        self.spec = attempt.problem.ribbons[index]
        self.radius = section_corner_radius(self.spec.width, self.spec.thickness)
        entropy = [settings.seed, index] + ([attempt.number] if attempt.number else [])
        seeds = np.random.SeedSequence(entropy).spawn(3)
        targets, controls, self.passage_rng = (np.random.default_rng(s) for s in seeds)
        self._passages: Passages | None = None
        inset = attempt.checker.distance + self.spec.thickness / 2
        self.sampler = TargetSampler(
            attempt.problem, targets, settings, attempt.step_length, inset, attempt.footprints
        )
        self.controls = ControlSampler(
            controls, attempt.problem.limits, attempt.step_length, settings
        )
        self.tree = SearchTree(self.spec.start, settings.initial_capacity)
        self.nearest = NearestNodeSearch(self.tree, attempt.problem.limits, settings)
        self.queries = 0
        self.restarts = 0
        self._plane = attempt.problem.entry.center.tolist(), attempt.problem.entry.normal.tolist()

    def run(self, max_iterations: int) -> RibbonPlan:
        """Grow the tree until the entry region is reached or a limit runs out.

        Returns:
            The ribbon: solved, or failed with its RRT status and why as the reason; its
            ``extra["rrt"]`` holds the statistics (:meth:`_statistics`).
        """
        settings = self.settings
        clock = CLOCKS[settings.clock]
        started = clock()
        reason = self.attempt.checker.start_problem(dwell_vertices(self.spec), self.index)
        if reason is not None:
            return self._failed(INVALID_START, reason, 0)
        status, iteration = MAX_ITERATIONS, 0
        length = next_restart = settings.restart_iterations
        for iteration in range(1, max_iterations + 1):
            if clock() - started > settings.time_limit:
                status, iteration = TIMEOUT, iteration - 1
                break
            if next_restart and iteration > next_restart:
                self._restart()
                length *= settings.restart_growth
                next_restart += length
            solution = self._iterate(iteration)
            if iteration % PROGRESS_INTERVAL == 0 and solution is None:
                self._report(iteration)
            if solution is not None:
                self._report(iteration)
                return self._solved(solution, iteration)
        self._report(iteration)
        limit = f"{iteration} iterations"
        if status == TIMEOUT:
            limit = f"{settings.time_limit} s" + (" of CPU time" if settings.clock == "cpu" else "")
        reason = f"{DESCRIPTIONS[status]} ({limit}, tree of {self.tree.size} nodes); "
        return self._failed(status, reason + self._diagnosis(), iteration)

    def _diagnosis(self) -> str:
        """Where the tree came closest to the entry plane, the totals (rad) left there and the
        narrow gap ahead of it (if any): what a user can change."""
        tree, limits = self.tree, self.problem.limits
        positions = tree.poses[: tree.size, :3, 3]
        offsets = self.problem.entry.plane_offset(positions)
        deepest = int(np.argmax(offsets))
        x, y, z = positions[deepest].tolist()
        curvature = limits.max_total_curvature - tree.curvature[deepest]
        torsion = limits.max_total_torsion - tree.torsion[deepest]
        ahead = self._ahead(tree.poses[deepest][None])
        blocker = self.attempt.checker.blocker(ahead, np.zeros(1), self.index)
        straight = (
            ""
            if blocker is None
            else (
                f"; {self.settings.lookahead:g} mm straight on from there it would come closer "
                f"than the clearance to {blocker}"
            )
        )
        return (
            f"it came closest to the entry plane ({-offsets[deepest]:.1f} mm from it) at "
            f"({x:.1f}, {y:.1f}, {z:.1f}) mm, with {curvature:.2f} rad of total curvature and "
            f"{torsion:.2f} rad of total torsion left"
            + straight
            + self._gap_ahead(positions[deepest])
        )

    def _gap_ahead(self, position: np.ndarray) -> str:
        """The narrow gap nearest to ``position`` (3,) in mm, if it is within twice
        ``passage_lead`` and not yet passed, and how much play the ribbon has in it; empty if
        there is none."""
        passages = self._passages
        if passages is None or not len(passages):
            return ""
        gaps = np.linalg.norm(passages.centers - position, axis=1)
        i = int(np.argmin(gaps))
        passed = (position - passages.centers[i]) @ passages.throughs[i] > passages.walls[i]
        if gaps[i] > 2 * self.settings.passage_lead or passed:
            return ""
        width, need = float(passages.widths[i]), self.spec.thickness + 2 * self.problem.clearance
        (x, y, z), normal = passages.centers[i].tolist(), passages.gaps[i].round(2).tolist()
        where = (
            f"; that point is {gaps[i]:.1f} mm from the gap at ({x:.1f}, {y:.1f}, {z:.1f}) mm, "
            f"{width:.2f} mm wide along {normal}, which the ribbon passes only with its normal "
            "along it: "
        )
        if width < need:
            return where + (
                f"too narrow for its thickness {self.spec.thickness} mm plus twice the clearance "
                f"{self.problem.clearance} mm ({need:.2f} mm); widen the gap or lower the clearance"
            )
        return where + (
            f"{(width - need) / 2:.2f} mm of play a side (thickness {self.spec.thickness} mm, "
            f"clearance {self.problem.clearance} mm); more time or another seed may pass it"
        )

    def _restart(self) -> None:
        """Drop the tree and grow a new one from the start pose (the draws go on)."""
        self.tree = SearchTree(self.spec.start, self.settings.initial_capacity)
        self.nearest = NearestNodeSearch(self.tree, self.problem.limits, self.settings)
        self.restarts += 1

    def _report(self, iteration: int) -> None:
        if self.attempt.progress is not None:
            self.attempt.progress(self.spec.name, iteration, self.tree.size)

    def _iterate(self, iteration: int) -> _Solution | None:
        """One iteration: a target, its nearest node, one extension (or a connect); after
        ``passage_after`` iterations, a fraction ``passage_bias`` are passage iterations."""
        if iteration > self.settings.passage_after and self._passage_due():
            line = self._passage_line()
            if line is not None:
                node = self.nearest(line.approach)
                return None if node is None else self._connect(node, line.approach, True, line)
        point, from_entry = self.sampler.next()
        if from_entry:
            candidates = [point]
        else:
            node = self.nearest(point)
            if node is not None:
                return self._connect(node, point, toward_entry=False)
            candidates = []  # no node reaches it: a goal iteration instead
        while len(candidates) < self.settings.goal_candidates:
            candidates.append(self.sampler.entry_point())
        point, node = self.nearest.best_of(np.array(candidates))
        return None if node is None else self._connect(node, point, toward_entry=True)

    def _passage_due(self) -> bool:
        """Whether this iteration is a passage iteration (a coin of the passage generator)."""
        bias = self.settings.passage_bias
        return bias > 0.0 and self.passage_rng.uniform() < bias

    def _passage_line(self) -> PassageLine | None:
        """The line of a passage drawn at random (found on first use), or None if the problem
        has none."""
        if self._passages is None:
            points = self.sampler.bridge_points(rng=self.passage_rng)
            toward = self.problem.entry.normal
            obstacles = self.attempt.checker.obstacles
            chosen = points[: self.settings.passage_points]
            self._passages = find_passages(chosen, obstacles, self._blocked, toward)
        passages = self._passages
        if not len(passages):
            return None
        i = int(self.passage_rng.integers(len(passages)))
        return PassageLine(
            passages.centers[i],
            passages.gaps[i],
            passages.throughs[i],
            -self.settings.passage_lead,
            float(passages.walls[i]) + self.attempt.step_length,
            self.settings.passage_lookahead,
        )

    def _blocked(self, points: np.ndarray) -> np.ndarray:
        """(n,) whether points (n, 3) in mm lie outside the free implant volume."""
        return ~self.sampler.free(points)

    def _connect(
        self, node: int, point: np.ndarray, toward_entry: bool, line: PassageLine | None = None
    ) -> _Solution | None:
        """Extend from ``node`` towards ``point`` (or along a passage's ``line``), step after
        step, until the goal is reached (the solution), an extension fails, a free-space
        target is within one step, the line's end is passed, or ``connect_steps`` steps were
        taken.

        Steps are steered in runs of ``first_run`` steps, then twice as many, and so on; the
        edges of a run are checked together and the steps before the first blocked one join
        the tree.
        """
        left, length = self.settings.connect_steps, self.settings.first_run
        while left > 0:
            run = self._steer(node, point, toward_entry, min(length, left), line)
            node, clear = self._grow(node, run, toward_entry)
            if not clear:
                return None
            if run.crossing is not None:
                return self._finish(node, run.crossing)
            if run.done:
                return None
            left -= len(run.steps)
            length *= 2
        return None

    def _steer(
        self,
        node: int,
        point: np.ndarray,
        toward_entry: bool,
        count: int,
        line: PassageLine | None = None,
    ) -> _Run:
        """Up to ``count`` extensions from ``node`` towards ``point``, not yet checked.

        Towards a free-space target each extension aims one step along the reachability arc,
        and most sampled twists turn the normal towards the target; towards an entry target
        (a connect) it aims at the target itself (turn to face it, then go straight) and does
        not steer the twist, which would only spend torsion. The run stops early when a step
        crosses the entry plane (kept apart as ``crossing``), when a free-space target is
        within one step, or when no arc reaches it. Along a passage's ``line`` each extension
        aims at the line's pure-pursuit point and steers the twist that lays the normal across
        the gap; the run stops once past the line's end.
        """
        tree, limits = self.tree, self.problem.limits
        step_length, hysteresis = self.attempt.step_length, self.settings.twist_hysteresis
        pose, twist_before = tree.poses[node], tree.steps[node, 2]
        curvature, torsion = tree.curvature[node], tree.torsion[node]
        steps: list[np.ndarray] = []
        poses, ends, errors = [pose[None]], [], []
        crossing, done = None, False
        for _ in range(count):
            if line is not None:
                position = pose[:3, 3]
                if line.along(position) >= line.end:
                    done = True
                    break
                aim = line.aim(position)
                twist = twist_towards(pose, position + line.gap, twist_before, hysteresis=0.0)
            elif toward_entry:
                aim, twist = point, None
            else:
                aim = arc_point(pose, point, step_length, limits.max_curvature)
                if aim is None:
                    done = True
                    break
                twist = twist_towards(pose, point, twist_before, hysteresis=hysteresis)
            step, along, error = self._best_step(pose, aim, twist, curvature, torsion)
            if self._plane_offset(along[-1]) >= 0.0:
                crossing, done = step, True
                break
            steps.append(step)
            poses.append(along)
            errors.extend([error] * len(along))
            ends.append(len(errors))
            pose, twist_before = along[-1], step[2]
            curvature, torsion = curvature + abs(step[1]), torsion + abs(step[2])
            if not toward_entry and _gap(pose, point.tolist()) < step_length:
                done = True
                break
        return _Run(steps, np.concatenate(poses), ends, np.array(errors), crossing, done)

    def _best_step(
        self,
        pose: np.ndarray,
        aim: np.ndarray,
        twist: float | None,
        curvature: float,
        torsion: float,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Of ``K`` sampled steps from ``pose`` (4, 4), whose path has spent ``curvature`` and
        ``torsion`` (rad), the one ending closest to ``aim`` (3,): the step (3,), its poses
        (m, 4, 4) at the fractions j / m (the last is its end) and their hull error (mm)."""
        limits = self.problem.limits
        controls = self.controls.sample(
            self.settings.controls_per_extension,
            limits.max_total_curvature - curvature,
            limits.max_total_torsion - torsion,
            twist,
        )
        best, along, error = best_step(pose, aim, controls, self.radius)
        return controls[best], along, error

    def _plane_offset(self, pose: np.ndarray) -> float:
        """The entry plane offset (mm, positive outside) of the position of ``pose`` (4, 4),
        :meth:`~ribbonplan.geometry.entry.EntryRegion.plane_offset` on plain floats."""
        (c0, c1, c2), (n0, n1, n2) = self._plane
        x, y, z = pose[:3, 3].tolist()
        return (x - c0) * n0 + (y - c1) * n1 + (z - c2) * n2

    def _grow(self, node: int, run: _Run, toward_entry: bool) -> tuple[int, bool]:
        """Check the edges of ``run`` from ``node`` at once and add the steps before the first
        blocked one; the last node added (or ``node``) and whether none was blocked. Towards a
        free-space target the same check restricts the domain of the nodes added whose straight
        run of ``lookahead`` mm is not clear."""
        if not run.steps:
            return node, True
        vertices = piece_vertices(run.poses, self.spec.width, self.spec.thickness)
        checker, ends = self.attempt.checker, np.asarray(run.ends)
        if toward_entry:
            first = checker.first_blocked(vertices, run.errors, self.index)
        else:
            ahead = self._ahead(run.poses[ends])
            first, blocked = checker.first_blocked_ahead(
                vertices, run.errors, ahead, ends, self.index
            )
        clear = int(np.searchsorted(ends, first, side="right"))
        self.queries += min(clear + 1, len(run.steps))
        if clear:
            added = self.tree.extend(node, np.array(run.steps[:clear]), run.poses[ends[:clear]])
            node = int(added[-1])
            if not toward_entry:
                self.queries += clear
                self.tree.domain[added[blocked[:clear]]] = self.settings.domain_radius**2
        if clear < len(run.steps):
            self._restrict(node)
            return node, False
        return node, True

    def _ahead(self, poses: np.ndarray) -> np.ndarray:
        """The straight runs of ``lookahead`` mm from poses (k, 4, 4): pieces (k, 8, 3), mm."""
        ahead = poses.copy()  # straight steps: the frames move along their tangents
        ahead[:, :3, 3] += self.settings.lookahead * poses[:, :3, 0]
        pairs = np.stack([poses, ahead])  # (2, k, 4, 4): k chains of one piece
        return piece_vertices(pairs, self.spec.width, self.spec.thickness)[0]

    def _restrict(self, node: int) -> None:
        """Restrict the domain of ``node``, whose extension failed (never the root: a
        restricted root could freeze a tree hemmed in at its start)."""
        if node != 0:
            self.tree.domain[node] = min(self.tree.domain[node], self.settings.domain_radius**2)

    def _finish(self, node: int, step: np.ndarray) -> _Solution | None:
        """The solution through ``step`` (3,) from ``node``, which crosses the entry plane, or
        None (and ``node`` restricted) if its shortened edge is not valid."""
        solution = self._goal(node, step)
        if solution is None:
            self._restrict(node)
        return solution

    def _edge_free(self, pose: np.ndarray, step: np.ndarray, end: np.ndarray) -> bool:
        """Whether the edge ``step`` (3,) from ``pose`` to ``end`` (4, 4) keeps its clearance."""
        counts, errors = edge_subdivision(step[None], self.radius)
        width, thickness = self.spec.width, self.spec.thickness
        vertices = edge_vertices(pose, step, int(counts[0]), width, thickness, end)
        self.queries += 1
        return self.attempt.checker.free(vertices, np.full(len(vertices), errors[0]), self.index)

    def _goal(self, node: int, step: np.ndarray) -> _Solution | None:
        """Shorten an edge crossing the entry plane to end on it; the solution if its last
        cross-section keeps the checker's distance inside the entry region's edge and the
        shortened edge is clear."""
        entry, pose = self.problem.entry, self.tree.poses[node]
        short = entry_fraction(pose[None], step[None], entry)[0] * step
        end = propagate(pose, short)
        margin = self.attempt.checker.distance
        if not entry_ok(end, self.spec.width, self.spec.thickness, entry, margin):
            return None
        if not self._edge_free(pose, short, end):
            return None
        return _Solution(node, short, end)

    def _solved(self, solution: _Solution, iteration: int) -> RibbonPlan:
        """Record the ribbon as fixed geometry for the ribbons after it; the solved ribbon."""
        steps, poses = self.tree.path(solution.node)
        steps = np.vstack([steps, solution.step])
        poses = np.concatenate([poses, solution.pose[None]])
        vertices, errors = path_pieces(poses, steps, self.spec.width, self.spec.thickness)
        self.attempt.checker.fixed.add(vertices, errors, self.index)
        self.attempt.footprints.add(
            poses, self.spec.width, self.spec.thickness, self.problem.clearance
        )
        return solved_ribbon(self.spec, poses, steps, {"rrt": self._statistics(SOLVED, iteration)})

    def _failed(self, status: str, reason: str, iteration: int) -> RibbonPlan:
        """The failed ribbon, its RRT ``status`` and ``reason`` as the plan's reason."""
        extra = {"rrt": self._statistics(status, iteration)}
        return failed_ribbon(self.spec, f"{status}: {reason}", extra)

    def _statistics(self, status: str, iteration: int) -> dict[str, int | str]:
        """The search's statistics, JSON-compatible and deterministic (no times, so that a
        seed always writes the same plan): the RRT ``status`` (:mod:`ribbonplan.status`),
        ``iterations`` run, ``tree_size`` (nodes at the end), ``collision_queries`` (edges
        checked) and ``restarts`` (times the tree was grown anew)."""
        return {
            "status": status,
            "iterations": iteration,
            "tree_size": self.tree.size,
            "collision_queries": self.queries,
            "restarts": self.restarts,
        }


def _gap(pose: np.ndarray, point: list[float]) -> float:
    """Euclidean distance (mm) from the position of ``pose`` (4, 4) to ``point`` (3 floats),
    on plain floats (the same bits as numpy's norm)."""
    x, y, z = pose[:3, 3].tolist()
    dx, dy, dz = x - point[0], y - point[1], z - point[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)
