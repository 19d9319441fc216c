"""The walls of the printed implant: between two lumens, and between a lumen and the outside.

A wall is measured with coal's exact distances between the channels' centre-line polylines
(below the entry plane) and to the boundary of the implant extended through the entry
opening (so the face the channels open through is no wall), minus the lumen polygon's corner
radius per lumen (:func:`~.stl.corner_radius`). The polygon circumscribes the lumen circle,
so every wall is at least as thick as measured: the figures are a conservative bound, exact
up to the polygon's 0.9 %. Besides the thinnest walls, every wall thinner than a report
window is listed, pair by pair, thinnest first. Lengths are millimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ribbonplan.channels import Channel
from ribbonplan.geometry.collision import (
    ConvexPieces,
    boundary_clearance,
    min_distance_between,
    pairwise_distances,
)
from ribbonplan.geometry.ribbon import piece_vertices
from ribbonplan.problem import Problem

from .stl import corner_radius

__all__ = ["Wall", "Walls", "measure_walls"]

#: Side (mm) of the tiny square cross-section that turns a centre-line segment into a convex
#: piece for coal's distance queries.
_SEGMENT_WIDTH = 1e-4


@dataclass(frozen=True)
class Wall:
    """One wall of the print.

    Attributes:
        first: the channel on one side, e.g. ``ch03 (t2a[2])``.
        second: the channel on the other side; ``None`` for the implant's outer surface.
        thickness: the wall's least thickness (mm; negative where the lumens overlap or break
            through).
    """

    first: str
    second: str | None
    thickness: float

    def describe(self) -> str:
        """``between ch03 (t2a[2]) and ch04 (t2a[3])`` or ``between ch03 (t2a[2]) and the
        outer surface``."""
        return f"between {self.first} and {self.second or 'the outer surface'}"


@dataclass(frozen=True)
class Walls:
    """The walls of the printed implant (mm).

    Attributes:
        between_lumens: least wall between two lumens inside the implant (inf with < 2).
        between_where: the two channels of that wall, e.g. ``t2a[0] / t2a[1]``.
        to_outside: least wall between a lumen and the implant's outer surface, the entry
            opening excluded (inf with no channel).
        outside_where: the channel of that wall.
        thin: every wall thinner than the report window, between two lumens (one per pair
            of channels) or to the outside (one per channel), thinnest first.
        window: the report window (mm).
    """

    between_lumens: float
    between_where: str
    to_outside: float
    outside_where: str
    thin: tuple[Wall, ...]
    window: float

    def below(self, least: float) -> tuple[Wall, ...]:
        """The walls thinner than ``least`` (mm), thinnest first (``least`` <= ``window``)."""
        return tuple(wall for wall in self.thin if wall.thickness < least)


def _inside_pieces(channel: Channel, problem: Problem) -> ConvexPieces:
    """Convex pieces of the centre-line segments of ``channel`` below the entry plane."""
    frames = channel.frames
    below = problem.entry.plane_offset(frames[:, :3, 3]) <= 0
    keep = below[:-1] & below[1:]
    vertices = piece_vertices(frames, _SEGMENT_WIDTH, _SEGMENT_WIDTH)[keep]
    return ConvexPieces(vertices)


def measure_walls(
    problem: Problem, channels: list[Channel], diameter: float, window: float
) -> Walls:
    """The walls of lumens of ``diameter`` (mm) along ``channels``: the thinnest ones, and
    every wall thinner than ``window`` (mm), exact on the centre lines (see the module
    docstring)."""
    radius = corner_radius(diameter)
    pieces = [_inside_pieces(channel, problem) for channel in channels]
    owners = np.repeat(np.arange(len(channels)), [len(p) for p in pieces])
    everything = ConvexPieces.concatenate(pieces) if pieces else ConvexPieces(np.zeros((0, 8, 3)))
    names = [channel.title for channel in channels]
    between = _between_lumens(everything, owners, names, 2 * radius, window)
    outside = _to_outside(problem, everything, owners, names, radius)
    thinnest = min(between, key=lambda w: w.thickness, default=None)
    least_outside = min(outside, key=lambda w: w.thickness, default=None)
    thin = sorted(
        [*between, *(w for w in outside if w.thickness < window)], key=lambda w: w.thickness
    )
    return Walls(
        between_lumens=math.inf if thinnest is None else thinnest.thickness,
        between_where="-" if thinnest is None else _short(thinnest, channels),
        to_outside=math.inf if least_outside is None else least_outside.thickness,
        outside_where="-" if least_outside is None else _short(least_outside, channels),
        thin=tuple(thin),
        window=window,
    )


def _between_lumens(
    pieces: ConvexPieces, owners: np.ndarray, names: list[str], gap: float, window: float
) -> list[Wall]:
    """One wall per pair of channels whose lumens (``gap`` = twice the corner radius, mm)
    come closer than ``window`` (mm), or, when none does, the single thinnest wall."""
    if len(pieces) == 0 or len(names) < 2:
        return []
    cutoff = gap + window
    a, b, batch = pairwise_distances(pieces, pieces, cutoff)
    first, second = owners[a], owners[b]
    keep = first < second
    best: dict[tuple[int, int], float] = {}
    for i, j, distance in zip(first[keep], second[keep], batch.distance[keep], strict=True):
        key = (int(i), int(j))
        best[key] = min(best.get(key, math.inf), float(distance))
    if not best:  # every wall is thicker than the window: measure the thinnest anyway
        return [_thinnest_between(pieces, owners, names, gap)]
    return [Wall(names[i], names[j], distance - gap) for (i, j), distance in best.items()]


def _thinnest_between(
    pieces: ConvexPieces, owners: np.ndarray, names: list[str], gap: float
) -> Wall:
    """The thinnest wall between two lumens, each channel against the later ones."""
    wall = Wall("-", "-", math.inf)
    for i in range(len(names) - 1):
        mine, later = pieces.subset(np.flatnonzero(owners == i)), np.flatnonzero(owners > i)
        others = pieces.subset(later)
        nearest = min_distance_between(mine, others)
        thickness = float(nearest.distance[0]) - gap
        if thickness < wall.thickness:
            j = int(owners[later][int(others.kdtree.query(nearest.point_on_other[0])[1])])
            wall = Wall(names[i], names[j], thickness)
    return wall


def _to_outside(
    problem: Problem, pieces: ConvexPieces, owners: np.ndarray, names: list[str], radius: float
) -> list[Wall]:
    """One wall per channel: its lumen's least distance to the outer surface (mm)."""
    if len(pieces) == 0:
        return []
    clearance = boundary_clearance(pieces, problem.extended_implant, problem.wall).distance
    least = np.full(len(names), math.inf)
    np.minimum.at(least, owners, clearance)
    return [
        Wall(name, None, float(value) - radius) for name, value in zip(names, least, strict=True)
    ]


def _short(wall: Wall, channels: list[Channel]) -> str:
    """The wall's channels by their ribbon labels, e.g. ``t2a[0] / t2a[1]``."""
    labels = {channel.title: channel.label for channel in channels}
    sides = [labels[wall.first]] + ([labels[wall.second]] if wall.second else [])
    return " / ".join(sides)
