"""Channel centre lines of a plan: where each catheter runs, from its tip out past the entry.

Channel ``k`` of a ribbon runs at the offset ``ribbon.channel_offsets()[k]`` along the binormal
of every cross-section (``FORMATS.md``). Its centre line starts at the tip, the far end of the
dwell segment (``dwell_length`` behind the start pose), follows the ribbon through the start
pose to its last pose on the entry plane, and then runs straight on along the last tangent
until the whole lumen end lies :data:`PAST_ENTRY` mm beyond the entry plane, so that the
boolean cut opens the channel at the entry face. Lengths are millimetres, angles radians.

**Lengths.** Every output (``channels.csv``, the viewer's hovers, the 3D Slicer curves) uses the
lengths defined here, on :class:`Channel`, and nowhere else:

- :attr:`Channel.length`, *the* length of a channel: the arc length of its centre line from the
  entry face (where it crosses the entry plane) to its tip, the far end of the dwell segment
  (:data:`LENGTH_DEFINITION`);
- :attr:`Channel.dwell_from_tip`: each dwell point's distance from the tip along the centre line;
  :attr:`Channel.first_dwell_from_tip` the first one's (tip to the distal-most dwell position);
  :attr:`Channel.dwell_step` the distance between neighbours;
- with the transfer tube length ``T`` (everything between the afterloader's reference point and
  the entry face, :func:`check_transfer_tube`), the DICOM RT Brachy lengths (PS3.3 C.8.8.15.16):
  :meth:`Channel.inner_length` ``= T + length``, the Channel Inner Length (300A,0272), from the
  afterloader to the channel's inner end (its tip); :meth:`Channel.effective_length`
  ``= T + length - first_dwell_from_tip``, the Channel Effective Length (300A,0271), from the
  afterloader to the centre of the distal-most dwell position. ``T = 0`` means "not given":
  both are then measured from the entry face. DICOM's Channel Length (300A,0284), which the
  standard says has been interpreted in different ways, is not used.

The distal-most dwell position is taken to be the first dwell point, the centre of the dwell
cell at the tip (a source as long as a cell, its end at the tip). A catheter whose closed end
holds the source's centre farther from the lumen's end than that shifts every dwell position:
check it against the catheter's and the afterloader's specifications.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ribbonplan import checks
from ribbonplan.errors import InputError
from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.geometry.ribbon import RibbonSpec, dense_sweep, dwell_points
from ribbonplan.plans import Plan, RibbonPlan, shape_mismatches
from ribbonplan.problem import Problem
from ribbonplan.status import SOLVED

#: How far (mm) every lumen reaches past the entry plane, its end cap's rim included.
PAST_ENTRY = 1.0

#: Largest distance (mm) between centre-line samples along a curved step.
CENTRE_LINE_SPACING = 1.0

#: Least ``cos`` of the angle between a ribbon's last tangent and the entry normal.
MIN_EXIT_COSINE = 0.05

#: The one definition of a channel's length, in the words the outputs use.
LENGTH_DEFINITION = "the centre line's arc length from the entry face to the tip"


def check_transfer_tube(transfer_tube: float) -> float:
    """The transfer tube length (mm) as a float: the source's path from the afterloader's
    reference point to the entry face (the transfer tube, and any catheter length outside the
    implant); 0 means "not given".

    Raises:
        InputError: naming ``transfer_tube``, unless it is a finite number >= 0.
    """
    return checks.at_least(transfer_tube, 0.0, "transfer_tube", "mm")


def arc_lengths(polyline: np.ndarray) -> np.ndarray:
    """(M,) arc length (mm) of each point of ``polyline`` (M, 3) from its first point."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(polyline, axis=0), axis=1))])


def points_at(polyline: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """(n, 3) the points (mm) of ``polyline`` (M, 3) at arc lengths ``arcs`` (n,) (mm) from its
    first point, linear between its points (clamped to its ends)."""
    arc = arc_lengths(polyline)
    return np.column_stack([np.interp(arcs, arc, polyline[:, a]) for a in range(3)])


def arc_positions(polyline: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n,) arc length (mm) along ``polyline`` (M, 3), from its first point, of the closest
    point of the polyline to each of ``points`` (n, 3)."""
    start, delta = polyline[:-1], np.diff(polyline, axis=0)
    lengths = np.linalg.norm(delta, axis=1)
    arc = arc_lengths(polyline)
    offsets = points[:, None, :] - start[None]
    fraction = np.einsum("nmk,mk->nm", offsets, delta) / np.maximum(lengths**2, 1e-300)
    fraction = np.clip(fraction, 0.0, 1.0)
    gaps = np.linalg.norm(offsets - fraction[..., None] * delta[None], axis=2)
    nearest = np.argmin(gaps, axis=1)
    rows = np.arange(len(points))
    return arc[nearest] + fraction[rows, nearest] * lengths[nearest]


@dataclass(frozen=True)
class Channel:
    """One channel of a solved ribbon.

    Attributes:
        number: the channel's number on the print and in every output, 1..N over the
            exported channels: ribbon by ribbon in the plan's order, each ribbon's channels
            in index order.
        ribbon: the ribbon's name.
        index: the channel's index within its ribbon (0-based, along the binormal).
        frames: (M, 4, 4) poses along the centre line, tip first: the position column is the
            centre-line point (mm), the normal and binormal columns span its cross-section.
            The last frame lies past the entry plane (see the module docstring).
        entry: (3,) where the centre line crosses the entry plane (mm).
        length: *the* length of the channel (mm): the arc length of its centre line from the
            entry face (the entry-plane crossing) to the tip, the catheter length inside the
            implant (see the module docstring).
        dwell_points: (m, 3) the channel's dwell points (mm), tip first.
    """

    number: int
    ribbon: str
    index: int
    frames: np.ndarray
    entry: np.ndarray
    length: float
    dwell_points: np.ndarray

    @property
    def points(self) -> np.ndarray:
        """(M, 3) centre-line points (mm), tip first."""
        return self.frames[:, :3, 3]

    @property
    def tip(self) -> np.ndarray:
        """(3,) the tip, the far end of the dwell segment (mm)."""
        return self.frames[0, :3, 3]

    @property
    def label(self) -> str:
        """``ribbon[index]``, e.g. ``t2a[3]``."""
        return f"{self.ribbon}[{self.index}]"

    @property
    def name(self) -> str:
        """``ch07``: the channel's number as the outputs show it (at least two digits)."""
        return f"ch{self.number:02d}"

    @property
    def title(self) -> str:
        """The channel's number and label, e.g. ``ch07 (t2a[3])``."""
        return f"{self.name} ({self.label})"

    @property
    def dwell_from_tip(self) -> np.ndarray:
        """(m,) each dwell point's distance (mm) from the tip along the centre line, tip first."""
        return arc_positions(self.points, self.dwell_points)

    @property
    def first_dwell_from_tip(self) -> float:
        """Distance (mm) along the centre line from the tip to the first (distal-most) dwell
        point: half a dwell cell, 0 when the dwell segment has no length."""
        return float(self.dwell_from_tip[0])

    @property
    def dwell_step(self) -> float:
        """Distance (mm) between neighbouring dwell points along the centre line (one dwell
        cell; their mean, which the equal cells make exact); 0 for a single dwell point."""
        distances = self.dwell_from_tip
        if len(distances) < 2:
            return 0.0
        return float((distances[-1] - distances[0]) / (len(distances) - 1))

    def inner_length(self, transfer_tube: float = 0.0) -> float:
        """DICOM's Channel Inner Length (300A,0272), mm: from the afterloader's reference to the
        channel's inner end (the tip), ``transfer_tube + length``; from the entry face when
        ``transfer_tube`` is 0 (see :func:`check_transfer_tube`)."""
        return check_transfer_tube(transfer_tube) + self.length

    def effective_length(self, transfer_tube: float = 0.0) -> float:
        """DICOM's Channel Effective Length (300A,0271), mm: from the afterloader's reference to
        the centre of the distal-most dwell position (the first dwell point),
        ``transfer_tube + length - first_dwell_from_tip``; from the entry face when
        ``transfer_tube`` is 0."""
        return self.inner_length(transfer_tube) - self.first_dwell_from_tip


def solved_pairs(problem: Problem, plan: Plan) -> list[tuple[RibbonSpec, RibbonPlan]]:
    """The scenario ribbon of every solved plan ribbon, in the plan's order.

    Raises:
        InputError: naming the plan ribbon, when it is not a ribbon of the scenario or its
            channels, width, thickness or dwell length differ from the scenario's (as the
            verifier's rule 0 judges them, :func:`ribbonplan.plans.shape_mismatches`).
    """
    pairs = []
    for i, ribbon in enumerate(plan.ribbons):
        if ribbon.status != SOLVED:
            continue
        where = f"ribbons[{i}] ({ribbon.name})"
        try:
            spec = problem.ribbon(ribbon.name)
        except KeyError:
            raise InputError(where, f"is not a ribbon of scenario {problem.name!r}") from None
        mismatches = shape_mismatches(ribbon, spec)
        if mismatches:
            name, planned, wanted = mismatches[0]
            raise InputError(f"{where}.{name}", f"is {planned:g}, the scenario's is {wanted:g}")
        pairs.append((spec, ribbon))
    return pairs


def ribbon_sweep(spec: RibbonSpec, ribbon: RibbonPlan, spacing: float):
    """Dense cross-section poses (M, 4, 4) of a solved ribbon, tip of the dwell segment first."""
    return dense_sweep(spec, ribbon.poses, ribbon.steps, spacing).poses


def ribbon_channels(
    spec: RibbonSpec,
    ribbon: RibbonPlan,
    entry: EntryRegion,
    end_radius: float,
    spacing: float = CENTRE_LINE_SPACING,
    first_number: int = 1,
) -> list[Channel]:
    """The channels of one solved ribbon, numbered from ``first_number``.

    Args:
        spec: the ribbon's scenario specification.
        ribbon: the solved plan ribbon.
        entry: the entry region.
        end_radius: radius (mm) of the lumen's end cap; its rim is kept :data:`PAST_ENTRY`
            beyond the entry plane.
        spacing: largest distance between centre-line samples along a step (mm).
        first_number: the number of the ribbon's channel 0.

    Raises:
        InputError: when the ribbon's last tangent does not point out through the entry plane.
    """
    poses = ribbon_sweep(spec, ribbon, spacing)
    tangent = poses[-1, :3, 0]
    cosine = float(tangent @ entry.normal)
    if cosine < MIN_EXIT_COSINE:
        raise InputError(
            f"ribbon {ribbon.name}",
            f"its last tangent makes {np.degrees(np.arccos(np.clip(cosine, -1, 1))):.1f} deg "
            "with the entry normal: it does not leave through the entry face",
        )
    rim_drop = end_radius * np.sqrt(max(0.0, 1.0 - cosine**2))
    points = dwell_points(spec).reshape(spec.channels, -1, 3)
    channels = []
    for k, offset in enumerate(spec.channel_offsets()):
        frames = poses.copy()
        frames[:, :3, 3] += offset * poses[:, :3, 2]
        height = entry.plane_offset(frames[-1, :3, 3])
        extension = frames[-1].copy()
        extension[:3, 3] += (PAST_ENTRY + rim_drop - height) / cosine * tangent
        frames = np.concatenate([frames, extension[None]])
        crossing, length = _entry_crossing(frames[:, :3, 3], entry)
        channels.append(
            Channel(first_number + k, spec.name, k, frames, crossing, length, points[k])
        )
    return channels


def plan_channels(
    problem: Problem, plan: Plan, end_radius: float, spacing: float = CENTRE_LINE_SPACING
) -> list[Channel]:
    """Every channel of every solved ribbon of ``plan``, ribbon by ribbon and numbered 1..N
    in that order (see :func:`ribbon_channels`)."""
    channels: list[Channel] = []
    for spec, ribbon in solved_pairs(problem, plan):
        channels += ribbon_channels(
            spec, ribbon, problem.entry, end_radius, spacing, first_number=len(channels) + 1
        )
    return channels


def _entry_crossing(points: np.ndarray, entry: EntryRegion) -> tuple[np.ndarray, float]:
    """Where the polyline (M, 3), which ends outside, last crosses the entry plane, and its
    arc length (mm) from the first point to there."""
    height = entry.plane_offset(points)
    inside = np.flatnonzero(height <= 0)
    last = int(inside[-1]) if len(inside) else 0
    a, b = points[last], points[last + 1]
    fraction = float(np.clip(-height[last] / (height[last + 1] - height[last]), 0.0, 1.0))
    if height[last] > 0:  # the tip itself lies past the plane (an invalid plan)
        fraction = 0.0
    segment = np.linalg.norm(np.diff(points[: last + 2], axis=0), axis=1)
    crossing = a + fraction * (b - a)
    return crossing, float(segment[:last].sum() + fraction * segment[last])
