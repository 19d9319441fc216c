"""Dwell positions, the dwell-time file ``ribbonplan/dwell-1`` (``dwells.json``) and the dose
of a set of dwells (``FORMATS.md``, section "Dose").

A dwell position is the centre of the source in its channel; its direction the channel's
tangent pointing towards the tip (away from the entry), the source's axis. Candidate
positions along a channel (:func:`candidate_positions`) start at the channel's first dwell
point, ``first_dwell_from_tip`` mm from the tip along the centre line (the centre of the dwell
cell at the tip, :attr:`ribbonplan.channels.Channel.first_dwell_from_tip`), and
follow every ``step`` mm (default :data:`DEFAULT_STEP`, 2.5 mm, the afterloaders' common step)
towards the entry while they lie inside the dwell segment (at most ``dwell_length`` mm from
the tip). Units: mm, s, Gy, U (1 U = 1 cGy cm^2 h^-1).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ribbonplan import checks
from ribbonplan.errors import InputError
from ribbonplan.limits import check_work
from ribbonplan.reading import read_data

from .data import load_source, source_ids
from .decay import Calibration, calibration, check_air_kerma, parse_moment
from .kernel import DwellKernel

if TYPE_CHECKING:
    from ribbonplan.channels import Channel
    from ribbonplan.problem import Problem

FORMAT = "ribbonplan/dwell-1"
#: Default distance (mm) between neighbouring candidate dwell positions.
DEFAULT_STEP = 2.5
#: Default source id, prescription (Gy) and air-kerma strength (U; FORMATS.md's example,
#: about 10 Ci of Ir-192) of ``ribbonplan dose``.
DEFAULT_SOURCE = "vs2000"
DEFAULT_PRESCRIPTION = 7.0
DEFAULT_AIR_KERMA = 40700.0
#: Slack (mm) on the dwell segment's far end, so a position exactly on it counts as inside.
END_SLACK = 1e-6
#: Largest distance (mm) of a dwell position from its channel's centre line.
DWELL_TOLERANCE = 0.1
#: Largest angle (rad) between a dwell's direction and its channel's tangent towards the tip.
DIRECTION_TOLERANCE = 0.1


def candidate_positions(
    centre_line: ArrayLike, first_from_tip: float, dwell_length: float, step: float = DEFAULT_STEP
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidate dwell positions along one channel.

    Args:
        centre_line: (K, 3) centre-line points of the channel (mm), tip first, K >= 2.
        first_from_tip: arc length (mm) from the tip to the first position (the tip offset).
        dwell_length: length (mm) of the dwell segment, measured from the tip.
        step: distance (mm) between neighbouring positions, > 0.

    Returns:
        ``(arc, positions, directions)``: (m,) distances from the tip (mm), ``first_from_tip +
        k * step`` for every k with the position inside the dwell segment (at least one, the
        first); (m, 3) points on the centre line (mm); (m, 3) unit tangents pointing towards
        the tip.
    """
    step = checks.positive(step, "step", "mm")
    count = math.floor((dwell_length - first_from_tip + END_SLACK) / step) + 1
    check_work("dwells", count, "step", "candidate dwells in one channel", "a larger step")
    arc = first_from_tip + step * np.arange(max(count, 1))
    positions, directions = positions_along(centre_line, arc)
    return arc, positions, directions


def positions_along(centre_line: ArrayLike, arc: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(m, 3) points (mm) of the polyline ``centre_line`` (K, 3) (tip first, K >= 2) at the
    arc lengths ``arc`` (m,) (mm) from its first point, clamped to its ends, and (m, 3) the
    unit tangents there pointing towards the first point. A point on a node (within
    :data:`END_SLACK`) takes the segment that ends there."""
    line = np.asarray(centre_line, dtype=float)
    delta = np.diff(line, axis=0)
    lengths = np.linalg.norm(delta, axis=1)
    keep = lengths > 0
    delta, lengths = delta[keep], lengths[keep]
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    arc = np.clip(np.asarray(arc, dtype=float), 0.0, cumulative[-1])
    # A position on a node takes the segment that ends there: the dwell segment's own
    # direction at its far end, not that of the curved step after it.
    segment = np.searchsorted(cumulative, arc - END_SLACK, side="left") - 1
    segment = np.clip(segment, 0, len(lengths) - 1)
    fraction = (arc - cumulative[segment]) / lengths[segment]
    start = line[:-1][keep]
    positions = start[segment] + fraction[:, None] * delta[segment]
    return positions, -delta[segment] / lengths[segment, None]


@dataclass(frozen=True)
class Dwell:
    """One dwell: where the source's centre stops in a channel and for how long.

    Attributes:
        ribbon: the ribbon's name.
        channel: the channel's index within its ribbon (0-based).
        index: the position's index along the channel, 0 at the tip.
        position: (3,) the source's centre (mm).
        direction: (3,) unit source axis, the channel tangent pointing towards the tip.
        time: dwell time in s, >= 0.
    """

    ribbon: str
    channel: int
    index: int
    position: tuple[float, float, float]
    direction: tuple[float, float, float]
    time: float = 0.0


@dataclass(frozen=True)
class Delivery:
    """How the dwells can be delivered (recorded in the dwell file).

    Attributes:
        step: distance between neighbouring dwell positions of a channel, mm.
        tip_offset: distance from a channel's closed end (its tip) to its first dwell
            position, the source's centre, mm.
        min_dwell_time: the least dwell time the afterloader delivers, s; every time is 0 or
            at least this.
    """

    step: float
    tip_offset: float
    min_dwell_time: float


@dataclass(frozen=True)
class DwellPlan:
    """The contents of a ``ribbonplan/dwell-1`` file.

    Attributes:
        scenario: the scenario's name.
        source: the source id (:func:`ribbonplan.dose.source_ids`).
        air_kerma_strength: S_K in U on the day of treatment, the one the dose uses.
        prescription: the prescribed dose in Gy.
        dwells: every dwell, in channel order, tip first within a channel.
        delivery: the step, tip offset and least dwell time, when known.
        calibration: the source's calibration that ``air_kerma_strength`` was decayed from,
            when given.
        treatment_date: the day of treatment (ISO 8601), the day ``air_kerma_strength``
            holds, when known.
    """

    scenario: str
    source: str
    air_kerma_strength: float
    prescription: float
    dwells: tuple[Dwell, ...] = field(default_factory=tuple)
    delivery: Delivery | None = None
    calibration: Calibration | None = None
    treatment_date: str | None = None

    @property
    def positions(self) -> np.ndarray:
        """(M, 3) dwell positions (mm)."""
        return np.array([d.position for d in self.dwells], dtype=float).reshape(-1, 3)

    @property
    def directions(self) -> np.ndarray:
        """(M, 3) source axes (unit, towards the tip)."""
        return np.array([d.direction for d in self.dwells], dtype=float).reshape(-1, 3)

    @property
    def times(self) -> np.ndarray:
        """(M,) dwell times (s)."""
        return np.array([d.time for d in self.dwells], dtype=float)

    @property
    def total_time(self) -> float:
        """Total treatment time (s), the sum of the dwell times."""
        return float(self.times.sum())

    def with_times(self, times: Sequence[float]) -> DwellPlan:
        """A copy with the dwell times ``times`` (M,) in s."""
        dwells = tuple(
            Dwell(d.ribbon, d.channel, d.index, d.position, d.direction, float(t))
            for d, t in zip(self.dwells, times, strict=True)
        )
        return replace(self, dwells=dwells)

    def kernel(self) -> DwellKernel:
        """The dose per second of these dwells (:class:`~ribbonplan.dose.kernel.DwellKernel`)."""
        return DwellKernel(
            load_source(self.source), self.positions, self.directions, self.air_kerma_strength
        )


def check_source(source: str, air_kerma: float) -> None:
    """:class:`InputError` naming ``air_kerma`` or ``source`` unless the air-kerma
    strength (U) is finite and at least :data:`~ribbonplan.limits.MIN_AIR_KERMA` and
    ``source`` a shipped source's id."""
    check_air_kerma(air_kerma, "air_kerma")
    try:
        load_source(source)
    except InputError as error:
        raise InputError("source", error.problem) from None


def check_dwells(problem: Problem, channels: list[Channel], dwells: DwellPlan) -> None:
    """Raise InputError (field ``dwells``) unless ``dwells`` belongs to this scenario and
    plan: the scenario's name, a dwell in every channel and none elsewhere, and every dwell
    position within :data:`DWELL_TOLERANCE` mm of its channel's centre line."""
    if dwells.scenario != problem.name:
        raise InputError("dwells", f"is for scenario {dwells.scenario!r}, not {problem.name!r}")
    mine = {(c.ribbon, c.index): c for c in channels}
    theirs = {(d.ribbon, d.channel) for d in dwells.dwells}
    if theirs != set(mine):
        stray = sorted(theirs - set(mine))
        detail = (
            f"; e.g. {stray[0][0]}[{stray[0][1]}] is not a channel of the plan" if stray else ""
        )
        raise InputError(
            "dwells",
            f"has dwells in {len(theirs)} channels, the plan has {len(mine)} channels{detail}",
        )
    per_channel: dict[tuple[str, int], list[Dwell]] = {key: [] for key in mine}
    for dwell in dwells.dwells:
        per_channel[(dwell.ribbon, dwell.channel)].append(dwell)
    for key, channel in mine.items():
        _check_on_channel(channel, per_channel[key])


def _check_on_channel(channel: Channel, dwells: list[Dwell]) -> None:
    """Raise InputError (field ``dwells``) unless every one of ``dwells`` lies within
    :data:`DWELL_TOLERANCE` mm of ``channel``'s centre line with its direction within
    :data:`DIRECTION_TOLERANCE` rad of the centre line's tangent towards the tip."""
    from ribbonplan.channels import arc_positions, points_at  # geometry: not at import time

    points = np.array([d.position for d in dwells])
    arc = arc_positions(channel.points, points)
    gap = float(np.max(np.linalg.norm(points - points_at(channel.points, arc), axis=1)))
    if gap > DWELL_TOLERANCE:
        raise InputError(
            "dwells",
            f"a dwell of {channel.title} lies {gap:.3f} mm off the channel's centre line "
            f"(more than {DWELL_TOLERANCE} mm): the dwells are of another plan",
        )
    given = np.array([d.direction for d in dwells])
    given /= np.linalg.norm(given, axis=1, keepdims=True)
    _, tangents = positions_along(channel.points, arc)
    angles = np.arccos(np.clip(np.einsum("ij,ij->i", given, tangents), -1.0, 1.0))
    worst = int(np.argmax(angles))
    if angles[worst] > DIRECTION_TOLERANCE:
        raise InputError(
            "dwells",
            f"dwell {dwells[worst].index} of {channel.title} points {np.degrees(angles[worst]):.1f}"
            f" degrees off its channel's tangent towards the tip (more than "
            f"{np.degrees(DIRECTION_TOLERANCE):.1f}): the source's axis would be wrong",
        )


def dose_at(points: ArrayLike, plan: DwellPlan) -> np.ndarray:
    """(N,) dose in Gy at ``points`` (N, 3) (mm) of the dwells of ``plan``: ``sum over dwells
    of D(r, theta) [cGy/h per U] * S_K * time / 3600 / 100`` (TG-43, ``plan.source``)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if not plan.dwells:
        return np.zeros(len(points))
    return plan.kernel().dose(points, plan.times)


def dwell_plan_to_json(plan: DwellPlan) -> dict[str, Any]:
    """The ``ribbonplan/dwell-1`` document of ``plan`` (a JSON-ready dict)."""
    return {
        "format": FORMAT,
        "scenario": plan.scenario,
        "source": plan.source,
        "air_kerma_strength": plan.air_kerma_strength,
        "prescription": plan.prescription,
        **_optional_blocks(plan),
        "dwells": [
            {
                "ribbon": d.ribbon,
                "channel": d.channel,
                "index": d.index,
                "position": [round(float(v), 6) for v in d.position],
                "direction": [round(float(v), 9) for v in d.direction],
                "time": float(d.time),
            }
            for d in plan.dwells
        ],
    }


def _optional_blocks(plan: DwellPlan) -> dict[str, Any]:
    """The dwell file's ``treatment_date``, ``delivery`` and ``calibration``, where the plan
    has them."""
    blocks: dict[str, Any] = {}
    if plan.treatment_date is not None:
        blocks["treatment_date"] = plan.treatment_date
    if plan.delivery is not None:
        blocks["delivery"] = {
            "step": plan.delivery.step,
            "tip_offset": plan.delivery.tip_offset,
            "min_dwell_time": plan.delivery.min_dwell_time,
        }
    if plan.calibration is not None:
        blocks["calibration"] = plan.calibration.to_json()
    return blocks


def write_dwell_plan(plan: DwellPlan, path: Path | str) -> None:
    """Write ``plan`` as ``ribbonplan/dwell-1`` JSON to ``path`` (not atomic by itself: wrap
    it in :func:`ribbonplan.io.files.write_atomically` or a staged folder)."""
    text = json.dumps(dwell_plan_to_json(plan), indent=1)
    Path(path).write_text(text + "\n", encoding="utf-8")


def read_dwell_plan(path: Path | str) -> DwellPlan:
    """Read and validate a ``ribbonplan/dwell-1`` file through the guarded read path
    (:func:`ribbonplan.reading.read_data`: size, encoding, nesting, finite numbers of sane
    magnitude; the dwells counted against the ``dwells`` work limit first);
    :class:`InputError` naming the file and field when it is missing, not JSON, of another
    format, or has a bad value."""
    where = str(path)

    def count(document: Any) -> None:  # before every value is walked
        if isinstance(document, dict) and isinstance(document.get("dwells"), list):
            _check_count(document["dwells"], where)

    document = read_data(path, InputError, kind="json", first=count)
    return dwell_plan_from_json(document, where)


def dwell_plan_from_json(document: Any, where: str = "dwells") -> DwellPlan:
    """The :class:`DwellPlan` of a parsed ``ribbonplan/dwell-1`` document, validated: the
    format, a known source, a finite S_K > 0 (U) and prescription > 0 (Gy), and every dwell's
    fields (finite position, non-zero finite direction, finite time >= 0 s), each
    ``(ribbon, channel, index)`` once, and at most the ``dwells`` work limit of them."""
    if not isinstance(document, dict):
        raise InputError(where, "must be a JSON object")
    if document.get("format") != FORMAT:
        raise InputError(f"{where}: format", f"must be {FORMAT!r}, got {document.get('format')!r}")
    source = document.get("source")
    if source not in source_ids():
        raise InputError(
            f"{where}: source", f"unknown source {source!r}; known: {', '.join(source_ids())}"
        )
    strength = check_air_kerma(
        _number(document.get("air_kerma_strength"), f"{where}: air_kerma_strength"),
        f"{where}: air_kerma_strength",
    )
    prescription = _positive(document.get("prescription"), f"{where}: prescription")
    entries = document.get("dwells")
    if not isinstance(entries, list):
        raise InputError(f"{where}: dwells", "must be a list")
    _check_count(entries, where)
    dwells = tuple(_dwell(entry, f"{where}: dwells[{i}]") for i, entry in enumerate(entries))
    _check_unique(dwells, where)
    return DwellPlan(
        scenario=str(document.get("scenario", "")),
        source=source,
        air_kerma_strength=strength,
        prescription=prescription,
        dwells=dwells,
        delivery=_delivery(document.get("delivery"), f"{where}: delivery"),
        calibration=_calibration(document.get("calibration"), f"{where}: calibration", strength),
        treatment_date=_treatment_date(document.get("treatment_date"), f"{where}: treatment_date"),
    )


def _check_count(entries: list[Any], where: str) -> None:
    """Refuse a dwell file of more dwells than the ``dwells`` work limit."""
    check_work("dwells", len(entries), f"{where}: dwells", "dwells in the file", "fewer dwells")


def _check_unique(dwells: Sequence[Dwell], where: str) -> None:
    """Raise InputError naming the first dwell whose (ribbon, channel, index) an earlier one
    has: its time would be counted twice."""
    first: dict[tuple[str, int, int], int] = {}
    for i, dwell in enumerate(dwells):
        key = (dwell.ribbon, dwell.channel, dwell.index)
        if key in first:
            raise InputError(
                f"{where}: dwells[{i}]",
                f"repeats ribbon {dwell.ribbon!r}, channel {dwell.channel}, index {dwell.index} "
                f"of dwells[{first[key]}]",
            )
        first[key] = i


def _delivery(block: Any, where: str) -> Delivery | None:
    if block is None:
        return None
    if not isinstance(block, dict):
        raise InputError(where, "must be an object")
    step = _positive(block.get("step"), f"{where}.step")
    offset = _number(block.get("tip_offset"), f"{where}.tip_offset")
    least = _number(block.get("min_dwell_time"), f"{where}.min_dwell_time")
    if offset < 0 or least < 0:
        raise InputError(where, "tip_offset and min_dwell_time must be >= 0")
    return Delivery(step, offset, least)


def _treatment_date(value: Any, where: str) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str):
        raise InputError(where, f"must be an ISO 8601 date, got {value!r}")
    parse_moment(value, where)
    return value


def _calibration(block: Any, where: str, strength: float) -> Calibration | None:
    if block is None:
        return None
    if not isinstance(block, dict):
        raise InputError(where, "must be an object")
    try:
        found = calibration(
            _positive(block.get("air_kerma_strength"), f"{where}.air_kerma_strength"),
            str(block.get("date")),
            str(block.get("treatment_date")),
            _positive(block.get("half_life_days"), f"{where}.half_life_days"),
        )
    except InputError as error:
        raise InputError(f"{where}.{error.field}", error.problem) from None
    if not math.isclose(found.treatment_air_kerma, strength, rel_tol=1e-6):
        raise InputError(
            f"{where}.air_kerma_strength",
            f"decays to {found.treatment_air_kerma:.6g} U on the treatment date, "
            f"not the file's air_kerma_strength {strength:.6g} U",
        )
    return found


def _dwell(entry: Any, where: str) -> Dwell:
    if not isinstance(entry, dict):
        raise InputError(where, "must be an object")
    ribbon = entry.get("ribbon")
    if not isinstance(ribbon, str):
        raise InputError(f"{where}.ribbon", "must be a string")
    channel = _count(entry.get("channel"), f"{where}.channel")
    index = _count(entry.get("index"), f"{where}.index")
    position = _vector(entry.get("position"), f"{where}.position")
    direction = _vector(entry.get("direction"), f"{where}.direction")
    if not any(direction):
        raise InputError(f"{where}.direction", "must be non-zero")
    time = _number(entry.get("time"), f"{where}.time")
    if time < 0:
        raise InputError(f"{where}.time", f"must be >= 0 s, got {time!r}")
    return Dwell(ribbon, channel, index, position, direction, time)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(where, f"must be a finite number, got {value!r}")
    return float(value)


def _positive(value: Any, where: str) -> float:
    number = _number(value, where)
    if number <= 0:
        raise InputError(where, f"must be > 0, got {value!r}")
    return number


def _count(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InputError(where, f"must be an integer >= 0, got {value!r}")
    return value


def _vector(value: Any, where: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise InputError(where, f"must be a list of 3 numbers, got {value!r}")
    x, y, z = (_number(v, where) for v in value)
    return (x, y, z)
