"""Ribbons as solids: what the scenario asks of a ribbon (:class:`RibbonSpec`), its
cross-sections, swept pieces, the dwell box and dwell points, dense tube meshes.

The cross-section at pose ``X = [t n b p]`` is the rectangle centred at ``p`` spanning the
ribbon width along ``b`` and its thickness along ``n``. Corners are listed in the cyclic
order ``(+b,+n), (-b,+n), (-b,-n), (+b,-n)``. Lengths are millimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from ribbonplan.kinematics import arc_points


@dataclass(frozen=True)
class RibbonSpec:
    """What the scenario asks of one ribbon.

    Attributes:
        name: the ribbon's name.
        channels: number of channels side by side.
        width: ``channels * pitch`` along the binormal (mm).
        thickness: extent along the normal (mm).
        start: (4, 4) start pose ``[t n b p; 0 0 0 1]``, the proximal end of the dwell segment.
        dwell_length: length of the straight dwell segment behind the start (mm).
    """

    name: str
    channels: int
    width: float
    thickness: float
    start: np.ndarray
    dwell_length: float

    @property
    def pitch(self) -> float:
        """Width of one channel (mm)."""
        return self.width / self.channels

    def channel_offsets(self) -> np.ndarray:
        """(channels,) offsets (mm) of the channel centre lines along the binormal."""
        return -self.width / 2 + (np.arange(self.channels) + 0.5) * self.pitch


_CORNER_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # (b, n)


def cross_section_corners(poses: np.ndarray, width: float, thickness: float) -> np.ndarray:
    """Corners (..., 4, 3) of the cross-sections at ``poses`` (..., 4, 4), in mm."""
    poses = np.asarray(poses)
    half = _CORNER_SIGNS * np.array([width / 2, thickness / 2])
    normal, binormal, centre = poses[..., :3, 1], poses[..., :3, 2], poses[..., :3, 3]
    return (
        centre[..., None, :]
        + half[:, 0, None] * binormal[..., None, :]
        + half[:, 1, None] * normal[..., None, :]
    )


def piece_vertices(poses: np.ndarray, width: float, thickness: float) -> np.ndarray:
    """Vertices (N-1, ..., 8, 3) of the hulls of consecutive cross-sections of ``poses``
    (N, ..., 4, 4), in mm: along the first axis, each chain of the other axes on its own."""
    corners = cross_section_corners(poses, width, thickness)
    return np.concatenate([corners[:-1], corners[1:]], axis=-2)


def dwell_end_pose(ribbon: RibbonSpec) -> np.ndarray:
    """(4, 4) pose at the far end of the dwell segment, ``dwell_length`` behind the start."""
    pose = ribbon.start.copy()
    pose[:3, 3] -= ribbon.dwell_length * pose[:3, 0]
    return pose


#: Length of one source, the spacing the dwell segment is cut at for dwell points (mm).
SOURCE_LENGTH = 5.0


def dwell_points(ribbon: RibbonSpec) -> np.ndarray:
    """(channels * m, 3) dwell points of one ribbon (mm), channel by channel, tip first: the
    centres of the ``m = max(1, round(dwell_length / SOURCE_LENGTH))`` equal cells of each
    channel's dwell segment (its start when ``dwell_length`` is 0)."""
    cells = max(1, round(ribbon.dwell_length / SOURCE_LENGTH))
    tangent, binormal, start = ribbon.start[:3, 0], ribbon.start[:3, 2], ribbon.start[:3, 3]
    along = -ribbon.dwell_length + (np.arange(cells) + 0.5) * ribbon.dwell_length / cells
    offsets = ribbon.channel_offsets()
    points = start + along[None, :, None] * tangent + offsets[:, None, None] * binormal
    return points.reshape(-1, 3)


def dwell_vertices(ribbon: RibbonSpec) -> np.ndarray:
    """Vertices (8, 3) of the dwell box (a flat box when ``dwell_length`` is 0)."""
    poses = np.stack([dwell_end_pose(ribbon), ribbon.start])
    return piece_vertices(poses, ribbon.width, ribbon.thickness)[0]


@dataclass(frozen=True)
class DenseSweep:
    """A ribbon sampled densely along its curve, the dwell segment first.

    Attributes:
        poses: (M, 4, 4) cross-section poses, from the far end of the dwell segment through
            the start pose to the last pose.
        step: (M - 1,) index of the plan step each gap between consecutive poses belongs to;
            -1 for the dwell segment.
    """

    poses: np.ndarray
    step: np.ndarray


def sweep_counts(steps: np.ndarray, spacing: float) -> np.ndarray:
    """(T,) cross-sections :func:`dense_sweep` places on each step ``(s, k, w)`` (mm, rad,
    rad): ``max(1, ceil(|s| / spacing))``. Their sum plus 2 is the sweep's size; count it
    before sweeping to bound the work."""
    lengths = np.abs(np.asarray(steps, dtype=float).reshape(-1, 3)[:, 0])
    return np.maximum(1, np.ceil(lengths / spacing).astype(np.int64))


def dense_sweep(
    ribbon: RibbonSpec, poses: np.ndarray, steps: np.ndarray, spacing: float
) -> DenseSweep:
    """Sample every step of a ribbon with cross-sections at most ``spacing`` mm apart.

    Args:
        ribbon: the ribbon's specification (start, dwell length).
        poses: (T+1, 4, 4) the plan's poses; each step is swept from its own listed pose.
        steps: (T, 3) per-step ``(s, k, w)``: length (mm), turn and twist angles (rad).
        spacing: the largest distance between samples along the curve (mm).
    """
    counts = sweep_counts(steps, spacing)
    first = 2 + np.cumsum(counts) - counts  # index of each step's first sample
    samples = np.empty((2 + int(counts.sum()), 4, 4))
    samples[0], samples[1] = dwell_end_pose(ribbon), poses[0]
    for count in np.unique(counts):
        chosen = np.flatnonzero(counts == count)
        fractions = np.arange(1, count + 1) / count
        where = first[chosen, None] + np.arange(count)
        samples[where] = arc_points(poses[chosen], steps[chosen], fractions)
    step = np.concatenate([[-1], np.repeat(np.arange(len(steps)), counts)])
    return DenseSweep(samples, step)


#: Triangles of a tube mesh between two consecutive cross-sections (4 sides, 4 each).
TUBE_FACES_PER_GAP = 16


def tube_mesh(poses: np.ndarray, width: float, thickness: float) -> trimesh.Trimesh:
    """Closed tube mesh through the cross-sections at ``poses`` (M, 4, 4), end caps included.

    Each side quad between consecutive cross-sections is split into four triangles about its
    centre, which lies on the ruled surface the rectangle's edge sweeps, so a twisted quad
    deviates from that surface four times less than with two triangles. Face
    ``f < TUBE_FACES_PER_GAP * (M - 1)`` lies between cross-sections
    ``f // TUBE_FACES_PER_GAP`` and the next; the last four faces are the end caps.
    """
    corners = cross_section_corners(poses, width, thickness)  # (M, 4, 3)
    count = len(corners)
    side = np.arange(4)
    a = 4 * np.arange(count - 1)[:, None] + side  # (M-1, 4) corner j of section i
    b = a - side + (side + 1) % 4  # corner j+1 of section i
    c, d = b + 4, a + 4  # the same corners of section i+1
    centres = (
        corners[:-1]
        + np.roll(corners[:-1], -1, axis=1)
        + corners[1:]
        + np.roll(corners[1:], -1, axis=1)
    ) / 4.0
    m = 4 * count + 4 * np.arange(count - 1)[:, None] + side
    fan = np.stack(
        [np.stack((*pair, m), axis=-1) for pair in ((a, b), (b, c), (c, d), (d, a))], axis=2
    )  # (M-1, 4 sides, 4 triangles, 3)
    last = 4 * (count - 1)
    caps = np.array([[0, 2, 1], [0, 3, 2], [last, last + 1, last + 2], [last, last + 2, last + 3]])
    vertices = np.vstack([corners.reshape(-1, 3), centres.reshape(-1, 3)])
    mesh = trimesh.Trimesh(vertices, np.vstack([fan.reshape(-1, 3), caps]), process=False)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def section_corner_radius(width: float, thickness: float) -> float:
    """Distance (mm) from a ``width`` x ``thickness`` (mm) cross-section's centre to its
    corners: the farthest any point of the ribbon's cross-section lies from its centre line."""
    return math.hypot(width / 2, thickness / 2)


def hull_error(steps: np.ndarray, counts: np.ndarray | int, radius: float) -> np.ndarray:
    """Bound (mm) on how far the swept volume of edges leaves the hulls of their sub-pieces.

    A corner at distance ``r <= radius`` from the centre line moves along
    ``x(u) = p(u) + R(u) c`` with ``|x''| <= kappa + (kappa^2 + tau^2) r`` per mm of arc; the
    hull of the two end cross-sections of a sub-piece of length ``h`` misses the swept volume
    by at most ``|x''| h^2 / 8``, i.e. ``(|k| s + (k^2 + w^2) r) / (8 m^2)`` for a step of
    ``m`` equal sub-pieces.

    Args:
        steps: ``(s, k, w)``, shape (E, 3): mm, rad, rad.
        counts: (E,) or scalar: sub-pieces per edge.
        radius: the cross-section's corner radius (mm), :func:`section_corner_radius`.

    Returns:
        (E,) the bound for each edge's sub-pieces, mm.
    """
    steps = np.atleast_2d(np.asarray(steps, dtype=float))
    s, k, w = steps[:, 0], steps[:, 1], steps[:, 2]
    return (np.abs(k) * s + (k * k + w * w) * radius) / (8.0 * np.square(counts))
