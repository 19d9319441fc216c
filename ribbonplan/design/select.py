"""Choosing dwell groups from the candidates by the dose they give (``ribbonplan design``).

Every candidate (:mod:`.candidates`) offers its dwell lines: one per channel of its full
width, with candidate dwell positions every ``step`` mm from ``tip_offset`` along each. The
dwell-time LP of ``ribbonplan dose`` (the same objective and hard organ limits) is solved over
all of them together; the candidate given the most time becomes a group: the lines from its
first to its last loaded one (widened to the design's least channels). Each candidate of the
pool keeps only the longest run of its lines that stays
:func:`ribbonplan.tolerances.design_gap` away from the new group (leaving the pool when fewer
than the least channels are left), and the LP is solved again with the groups chosen so far
(their lines only) and the pool's free lines, until the design's most ribbons are placed or
no candidate of the pool gets time. Lengths mm, times s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ribbonplan.dose.kernel import DwellKernel
from ribbonplan.dose.optimize import optimize_dwell_times
from ribbonplan.evaluation.dose import DoseOptions, check_dose_work, lp_terms
from ribbonplan.evaluation.structures import Structures
from ribbonplan.geometry.collision import ConvexPieces, pairwise_distances
from ribbonplan.geometry.ribbon import dwell_vertices
from ribbonplan.problem import Problem
from ribbonplan.tolerances import design_gap

from .candidates import Candidate


@dataclass(frozen=True)
class Group:
    """A chosen dwell group: lines ``first`` to ``first + channels - 1`` of a candidate.

    Attributes:
        candidate: the candidate's index.
        first: its first line.
        channels: how many lines (channels).
        time: the time (s) the LP gave the group when it was chosen.
    """

    candidate: int
    first: int
    channels: int
    time: float


@dataclass(frozen=True)
class Lines:
    """The candidates' dwell lines and their candidate dwells.

    Attributes:
        positions: (M, 3) dwell positions (mm).
        directions: (M, 3) source axes (towards each line's tip).
        candidate: (M,) each dwell's candidate.
        line: (M,) each dwell's line within its candidate.
    """

    positions: np.ndarray
    directions: np.ndarray
    candidate: np.ndarray
    line: np.ndarray

    def pairs(self, chosen: np.ndarray) -> np.ndarray:
        """(K, 2) indices into ``chosen`` (indices of dwells) of consecutive dwells of a
        line, for the modulation restriction."""
        same = (np.diff(self.candidate[chosen]) == 0) & (np.diff(self.line[chosen]) == 0)
        first = np.flatnonzero(same)
        return np.stack([first, first + 1], axis=1)


def candidate_lines(candidates: Sequence[Candidate], tip_offset: float, step: float) -> Lines:
    """Every candidate's dwell lines, dwell positions every ``step`` mm from ``tip_offset``
    from each line's tip while inside the dwell segment, tip first."""
    positions, directions, owner, lines = [], [], [], []
    for k, candidate in enumerate(candidates):
        tangent, binormal = candidate.start[:3, 0], candidate.start[:3, 2]
        tip = candidate.start[:3, 3] - candidate.dwell_length * tangent
        along = np.arange(tip_offset, candidate.dwell_length + 1e-6, step)
        for j, offset in enumerate(candidate.line_offsets()):
            positions.append(tip + offset * binormal + along[:, None] * tangent)
            directions.append(np.tile(-tangent, (len(along), 1)))
            owner.append(np.full(len(along), k))
            lines.append(np.full(len(along), j))
    return Lines(
        np.vstack(positions), np.vstack(directions), np.concatenate(owner), np.concatenate(lines)
    )


def solve(
    problem: Problem,
    found: Structures,
    lines: Lines,
    chosen: np.ndarray,
    kernel: DwellKernel,
    options: DoseOptions,
) -> np.ndarray:
    """(M,) the LP's dwell times (s) with only the dwells ``chosen`` (indices) offered; the
    others get none."""
    sub = DwellKernel(
        kernel.source, lines.positions[chosen], lines.directions[chosen], kernel.air_kerma
    )
    penalties, caps = lp_terms(found, options.prescription, options.weights, False)
    result = optimize_dwell_times(
        sub,
        penalties,
        options.prescription,
        options.weights,
        caps,
        lines.pairs(chosen),
        options.min_dwell_time,
    )
    times = np.zeros(len(lines.positions))
    times[chosen] = result.times
    return times


def choose_groups(
    problem: Problem,
    found: Structures,
    candidates: Sequence[Candidate],
    kernel: DwellKernel,
    options: DoseOptions,
    most: int,
) -> tuple[list[Group], list[dict[str, Any]]]:
    """The groups chosen from ``candidates`` (module docstring), at most ``most``, and the
    log of every choice (the candidate, its time and channels, the candidates it pushed out
    of the pool and those it narrowed). ``kernel`` holds the source and S_K; the structures'
    points times every candidate's dwells are checked against the ``dose_pairs`` work limit
    first."""
    lines = candidate_lines(candidates, _tip(kernel, options), options.step)
    check_dose_work(found, len(lines.positions))
    least = problem.scenario.design.channels[0]
    pool = {k: (0, c.lines - 1) for k, c in enumerate(candidates)}  # each one's free lines
    groups: list[Group] = []
    log: list[dict[str, Any]] = []
    while pool and len(groups) < most:
        offered = _offered(lines, groups, pool)
        times = solve(problem, found, lines, offered, kernel, options)
        per = np.bincount(lines.candidate, weights=times, minlength=len(candidates))
        best = max(pool, key=lambda k: (per[k], -k))
        if per[best] <= 0:
            break
        group = _group(lines, times, best, per[best], least, pool.pop(best))
        groups.append(group)
        before = dict(pool)
        pool = _narrowed(problem, candidates, group, pool, least)
        log.append(
            {
                "candidate": best,
                "time": float(per[best]),
                "channels": group.channels,
                "pushed_out": sorted(set(before) - set(pool)),
                "narrowed": sorted(k for k in pool if pool[k] != before[k]),
            }
        )
    return groups, log


def _tip(kernel: DwellKernel, options: DoseOptions) -> float:
    return kernel.source.tip_offset_mm if options.tip_offset is None else options.tip_offset


def _offered(lines: Lines, groups: list[Group], pool: dict[int, tuple[int, int]]) -> np.ndarray:
    """Indices of the dwells of the groups' lines and of the pool's free lines."""
    keep = np.zeros(len(lines.candidate), dtype=bool)
    spans = [(g.candidate, g.first, g.first + g.channels - 1) for g in groups]
    for k, low, high in [*spans, *((k, lo, hi) for k, (lo, hi) in pool.items())]:
        keep |= (lines.candidate == k) & (lines.line >= low) & (lines.line <= high)
    return np.flatnonzero(keep)


def _group(
    lines: Lines, times: np.ndarray, k: int, time: float, least: int, free: tuple[int, int]
) -> Group:
    """The group of candidate ``k``: its loaded lines' span, widened within its ``free``
    lines to ``least``."""
    mine = lines.candidate == k
    loaded = np.unique(lines.line[mine & (times > 0)])
    first, last = int(loaded.min()), int(loaded.max())
    while last - first + 1 < least:  # widen towards the free lines' middle
        if last < free[1] and (first == free[0] or first + last < free[0] + free[1]):
            last += 1
        else:
            first -= 1
    return Group(k, first, last - first + 1, time)


def _narrowed(
    problem: Problem,
    candidates: Sequence[Candidate],
    group: Group,
    pool: dict[int, tuple[int, int]],
    least: int,
) -> dict[int, tuple[int, int]]:
    """The pool once ``group`` is placed: each candidate keeps the longest run of its free
    lines that stays the design's gap away from ``group`` (at least ``least`` lines), or
    leaves the pool."""
    if not pool:
        return {}
    spec = candidates[group.candidate].spec("g", group.first, group.channels)
    mine = ConvexPieces(dwell_vertices(spec)[None])
    boxes = [(k, j) for k, (lo, hi) in pool.items() for j in range(lo, hi + 1)]
    theirs = ConvexPieces(
        np.stack([dwell_vertices(candidates[k].spec("c", j, 1)) for k, j in boxes])
    )
    _, close, _ = pairwise_distances(mine, theirs, design_gap(problem.clearance))
    blocked = {boxes[i] for i in close}
    kept = {}
    for k, (lo, hi) in pool.items():
        run = _longest_run([j for j in range(lo, hi + 1) if (k, j) not in blocked])
        if run is not None and run[1] - run[0] + 1 >= least:
            kept[k] = run
    return kept


def _longest_run(free: list[int]) -> tuple[int, int] | None:
    """The longest run of consecutive integers in ``free`` (sorted), the first of equals."""
    best, start = None, None
    for i, value in enumerate(free):
        if start is None or value != free[i - 1] + 1:
            start = value
        if best is None or value - start > best[1] - best[0]:
            best = (start, value)
    return best
