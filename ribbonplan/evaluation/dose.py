"""The dose of a plan: candidate dwells along its channels, their optimized times, and the
clinic's report of the dose they give (what ``ribbonplan dose`` writes).

Candidate dwell positions lie every ``step`` mm along every channel of the plan's solved
ribbons (:func:`ribbonplan.dose.dwells.candidate_positions` on the centre lines of
:func:`ribbonplan.channels.plan_channels`), the first ``tip_offset`` mm from the channel's
closed end; the times come from the LP of :mod:`ribbonplan.dose.optimize` over the points of
:mod:`ribbonplan.evaluation.structures`, with every organ's D2cc limit a hard constraint
(or, with ``soft_organs``, a penalty); the report (:mod:`ribbonplan.evaluation.dose_report`)
is computed from the dwell file as written. Units: mm, s, Gy, U.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from datetime import date
from typing import Any

import numpy as np

from ribbonplan import checks
from ribbonplan.channels import Channel, plan_channels
from ribbonplan.dose import load_source
from ribbonplan.dose.decay import Calibration, calibration, parse_moment
from ribbonplan.dose.dwells import (
    DEFAULT_AIR_KERMA,
    DEFAULT_PRESCRIPTION,
    DEFAULT_SOURCE,
    DEFAULT_STEP,
    Delivery,
    Dwell,
    DwellPlan,
    candidate_positions,
    check_source,
    dwell_plan_from_json,
    dwell_plan_to_json,
)
from ribbonplan.dose.kernel import DwellKernel
from ribbonplan.dose.optimize import Cap, Optimized, Penalty, Weights, optimize_dwell_times
from ribbonplan.dose.statistics import D2CC_VOLUME
from ribbonplan.errors import InputError, LimitsMissedError
from ribbonplan.limits import check_work
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem

from .dose_report import StructureDoses, dose_report, structure_doses
from .robustness import robustness
from .structures import FALLOFF_GRID, ORGAN_LP_GRID, Structures, structures

#: Lumen end-cap radius passed to plan_channels (mm); it only shapes the centre line past the
#: entry, never the dwell segment.
END_RADIUS = 0.0
#: The afterloaders' steps between dwell positions (mm).
STEPS = (1.0, 2.5, 5.0)
#: Default least dwell time (s).
DEFAULT_MIN_DWELL_TIME = 0.1
#: Default least V100 (fraction) that the organ limits may leave.
DEFAULT_MIN_V100 = 0.95
#: The coverage rows aim this much (relative) above P, so that a point the LP leaves exactly
#: at its level still reaches P once the dwell file's rounded positions move it by ~1e-7.
COVERAGE_MARGIN = 1e-6
#: Rounds of tightening an organ's LP limit when its D2cc on the report's finer cells is
#: above the limit (the LP holds the organ's coarser cells).
TIGHTENING_ROUNDS = 3


@dataclass(frozen=True, kw_only=True)
class DoseOptions:
    """What :func:`plan_dose` optimizes for; every field has a documented default.

    Attributes:
        source: the TG-43 source model's id.
        prescription: P, Gy to the tumours.
        air_kerma: S_K in U on the day of treatment, or on ``calibration_date`` when that is
            given (then decayed to ``treatment_date`` with the source's half-life).
        step: distance between neighbouring dwell positions, mm: one of :data:`STEPS`.
        tip_offset: distance from a channel's closed end to its first dwell position, mm;
            ``None``: the source's, half its capsule plus the end plug
            (:attr:`ribbonplan.dose.data.Source.tip_offset_mm`).
        min_dwell_time: the least deliverable dwell time, s (0 allows any).
        calibration_date: the day (ISO 8601) ``air_kerma`` was measured, or ``None``.
        treatment_date: the day of treatment (ISO 8601), recorded in the dwell plan (and the
            day the source is decayed to from ``calibration_date``); ``None``: today.
        weights: the LP's weights and levels.
        soft_organs: organ limits are penalties (``weights.organ``) instead of constraints.
        min_v100: the least V100 (fraction) acceptable when organ limits bind.
        robustness: also report V100, D90 and each organ's D2cc under the delivery errors of
            :mod:`ribbonplan.evaluation.robustness` (``report["robustness"]``).
    """

    source: str = DEFAULT_SOURCE
    prescription: float = DEFAULT_PRESCRIPTION
    air_kerma: float = DEFAULT_AIR_KERMA
    step: float = DEFAULT_STEP
    tip_offset: float | None = None
    min_dwell_time: float = DEFAULT_MIN_DWELL_TIME
    calibration_date: str | None = None
    treatment_date: str | None = None
    weights: Weights = field(default_factory=Weights)
    soft_organs: bool = False
    min_v100: float = DEFAULT_MIN_V100
    robustness: bool = False


def check_options(options: DoseOptions) -> Calibration | None:
    """:class:`InputError` naming the parameter (``prescription``, ``weights.mucosa``, ...)
    unless every option is usable; the source's calibration, when a date is given."""
    checks.positive(options.prescription, "prescription", "Gy")
    check_source(options.source, options.air_kerma)
    if options.step not in STEPS:
        allowed = ", ".join(f"{s:g}" for s in STEPS)
        raise InputError("step", f"must be one of {allowed} mm, got {options.step!r}")
    if options.tip_offset is not None:
        checks.at_least(options.tip_offset, 0.0, "tip_offset", "mm")
    checks.at_least(options.min_dwell_time, 0.0, "min_dwell_time", "s")
    checks.fraction(options.min_v100, "min_v100")
    _check_weights(options.weights)
    return _calibration(options)


def _check_weights(weights: Weights) -> None:
    for name, value in vars(weights).items():
        if name.endswith("_level"):
            checks.positive(value, f"weights.{name}", "x P")
        elif name == "modulation":
            checks.fraction(value, "weights.modulation")
        else:
            checks.at_least(value, 0.0, f"weights.{name}")
    checks.positive(weights.under, "weights.under")


def treatment_day(options: DoseOptions) -> str:
    """The day of treatment: the options', else today (ISO 8601)."""
    return options.treatment_date or date.today().isoformat()


def _calibration(options: DoseOptions) -> Calibration | None:
    if options.calibration_date is None:
        if options.treatment_date is not None:
            parse_moment(options.treatment_date, "treatment_date")
        return None
    half_life = load_source(options.source).half_life_days
    return calibration(
        options.air_kerma, options.calibration_date, treatment_day(options), half_life
    )


def candidate_dwells(
    problem: Problem, channels: Sequence[Channel], step: float, tip_offset: float
) -> list[Dwell]:
    """Candidate dwells (times 0) every ``step`` mm along each of ``channels``, the first
    ``tip_offset`` mm from its tip, in the channels' order, tip first.

    Raises:
        InputError: naming ``tip_offset`` when it is longer than a ribbon's dwell segment.
        WorkLimitError: naming ``step`` when the channels together have more candidates than
            the ``dwells`` work limit.
    """
    dwells: list[Dwell] = []
    for channel in channels:
        length = problem.ribbon(channel.ribbon).dwell_length
        if tip_offset > length + 1e-9:
            raise InputError(
                "tip_offset",
                f"{tip_offset:g} mm is longer than ribbon {channel.ribbon}'s "
                f"dwell segment ({length:g} mm): no dwell position fits",
            )
        _, positions, directions = candidate_positions(channel.points, tip_offset, length, step)
        check_work(
            "dwells",
            len(dwells) + len(positions),
            "step",
            "candidate dwells in the plan's channels",
            "a larger step",
        )
        for index, (p, u) in enumerate(zip(positions, directions, strict=True)):
            dwells.append(Dwell(channel.ribbon, channel.index, index, tuple(p), tuple(u)))
    return dwells


def neighbour_pairs(dwells: Sequence[Dwell]) -> np.ndarray:
    """(K, 2) indices of the consecutive dwells of a channel (same ribbon and channel, indices
    one apart), the pairs the LP's modulation term restricts."""
    return np.array(
        [
            (i, i + 1)
            for i, (first, second) in enumerate(itertools.pairwise(dwells))
            if (first.ribbon, first.channel) == (second.ribbon, second.channel)
            and second.index == first.index + 1
        ],
        dtype=np.int64,
    ).reshape(-1, 2)


def lp_terms(
    found: Structures, prescription: float, weights: Weights, soft_organs: bool
) -> tuple[list[Penalty], list[Cap]]:
    """The LP's penalties and hard limits over the structures' points (the objective of
    :mod:`ribbonplan.dose.optimize`). The coverage rows start from every second grid point
    along each axis (the others join when under-dosed); hot spots are sought there."""
    p, w = prescription, weights
    points = found.tumour_points
    grid = np.rint(points / found.spacing).astype(np.int64)
    start = np.all(grid % 2 == 0, axis=1)
    start = start if start.any() else np.ones(len(points), dtype=bool)
    hot = points[start]
    tumour_volume = max(found.tumour_volume, 1e-300)
    penalties = [
        Penalty(
            "tumours",
            points,
            p * (1 + COVERAGE_MARGIN),
            _spread(w.under, len(points)),
            under=True,
            start=start,
        ),
        Penalty("tumour hot spots", hot, w.hot_level * p, _spread(w.hot, len(hot))),
        Penalty(
            "normal tissue",
            found.falloff,
            w.normal_level * p,
            np.full(len(found.falloff), w.normal * FALLOFF_GRID**3 / tumour_volume),
        ),
        Penalty("mucosa", found.mucosa, w.mucosa_level * p, _spread(w.mucosa, len(found.mucosa))),
    ]
    caps = []
    for i, organ in enumerate(found.organs):
        limit, cells = organ.organ.d2cc, organ.lp_points
        if limit is None:
            continue
        if soft_organs:
            penalties.append(Penalty(organ.organ.name, cells, limit, _spread(w.organ, len(cells))))
            continue
        volumes = np.full(len(cells), max(ORGAN_LP_GRID, found.spacing) ** 3)
        if volumes.sum() < D2CC_VOLUME:
            raise InputError(
                f"organs[{i}].d2cc",
                f"{organ.organ.name} holds {volumes.sum() / 1000:.2f} cm^3 on the LP's grid, "
                "less than the 2 cm^3 D2cc is taken over: give it no limit, or soft organ "
                "limits (soft_organs)",
            )
        caps.append(Cap(organ.organ.name, cells, volumes, limit))
    return penalties, caps


def _spread(weight: float, count: int) -> np.ndarray:
    """(count,) each point's share of a term's ``weight``: a mean over the points."""
    return np.full(count, weight / max(count, 1))


@dataclass(frozen=True)
class DoseResult:
    """The outcome of :func:`plan_dose`.

    Attributes:
        dwells: the dwell plan with the optimized times, exactly as ``dwells.json`` holds it.
        optimized: the solver's result (its last solve).
        structures: the points of every structure.
        doses: the dose (Gy) of ``dwells`` at the structures' points (the report's).
        report: the clinic's report (:func:`ribbonplan.evaluation.dose_report.dose_report`).
        seconds: wall time of the optimization (s).
        options: the options it was planned with.
        channels: the plan's channels, the dwells' order.
    """

    dwells: DwellPlan
    optimized: Optimized
    structures: Structures
    doses: StructureDoses
    report: dict[str, Any]
    seconds: float
    options: DoseOptions
    channels: tuple[Channel, ...]

    @property
    def tumour_dose(self) -> np.ndarray:
        """(N,) dose (Gy) of ``dwells`` at ``structures.tumour_points``."""
        return self.doses.tumour

    @property
    def statistics(self) -> dict[str, Any]:
        """The tumours' statistics (``["all"]["V100"]``, ``["D90"]`` in Gy, per tumour)."""
        return self.report["statistics"]

    @property
    def organs(self) -> list[dict[str, Any]]:
        """One dict per organ at risk (D0.1cc, D1cc, D2cc, Dmax, limit, within)."""
        return self.report["organs"]

    def to_dict(self) -> dict[str, Any]:
        """The contents of ``dose.json``: the source, prescription, delivery, optimizer and
        the report, nan written as null."""
        plan, optimized, options = self.dwells, self.optimized, self.options
        document = {
            "scenario": plan.scenario,
            "source": plan.source,
            "prescription": plan.prescription,
            "air_kerma_strength": plan.air_kerma_strength,
            "treatment_date": plan.treatment_date,
            "calibration": None if plan.calibration is None else plan.calibration.to_json(),
            "delivery": None if plan.delivery is None else vars(plan.delivery),
            "units": UNITS,
            "total_time": plan.total_time,
            "optimizer": {
                "solver": "highs",
                "weights": vars(options.weights),
                "hard_organ_limits": not options.soft_organs,
                "min_v100": options.min_v100,
                "status": optimized.status,
                "objective": optimized.objective,
                "rounds": optimized.rounds,
                "rows": optimized.rows,
                "limit_prices": optimized.cap_prices,
                "binding_limits": optimized.binding,
                "seconds": self.seconds,
            },
            **self.report,
        }
        return _finite(document)

    def dvh_samples(self) -> tuple[list[tuple[str, np.ndarray]], list[tuple[str, np.ndarray]]]:
        """(per tumour, per organ) the name and the doses (Gy) at its points, for the DVH."""
        found = self.structures
        tumours = [
            (name, self.tumour_dose[found.tumour_labels == k])
            for k, name in enumerate(found.tumour_names)
        ]
        organs = [
            (o.organ.name, dose) for o, dose in zip(found.organs, self.doses.organs, strict=True)
        ]
        return tumours, organs

    @property
    def missed(self) -> list[str]:
        """The binding organ limits when V100 is below ``options.min_v100`` because of them
        (empty otherwise): the plan keeps every limit at the best V100 it found."""
        v100 = self.statistics["all"]["V100"]
        if v100 is None or math.isnan(v100) or v100 >= self.options.min_v100:
            return []
        return self.optimized.binding


def check_limits_met(result: DoseResult, allowed: bool = False) -> str | None:
    """``None`` when the organ limits leave V100 at least ``result.options.min_v100``; else
    the words naming the binding limits (Gy) and the V100 reached, returned with ``allowed``
    (a warning to show) and raised without.

    Raises:
        LimitsMissedError: the limits are missed and not ``allowed``; nothing should be
            written (``allow_missed_limits`` would write the plan).
    """
    if not result.missed:
        return None
    v100, least = result.statistics["all"]["V100"], result.options.min_v100
    limits = {o["name"]: o["limit_D2cc"] for o in result.organs}
    binding = ", ".join(f"{name} D2cc <= {limits[name]:g} Gy" for name in result.missed)
    text = f"the organ limits leave V100 at {v100:.1%}, below min_v100 {least:.0%}"
    text += f"; binding: {binding}"
    if not allowed:
        raise LimitsMissedError(
            "", f"{text} (nothing written; allow_missed_limits writes the plan)"
        )
    return text


def plan_dose(problem: Problem, plan: Plan, options: DoseOptions | None = None) -> DoseResult:
    """Candidate dwells, their optimized times and the clinic's report of ``plan``'s dose.

    Raises:
        InputError: an option is unusable (naming the parameter), the tip offset is longer
            than a dwell segment, or the least dwell time is longer than the whole plan.
    """
    options = options or DoseOptions()
    calibrated = check_options(options)
    source = load_source(options.source)
    air_kerma = options.air_kerma if calibrated is None else calibrated.treatment_air_kerma
    tip = source.tip_offset_mm if options.tip_offset is None else options.tip_offset
    channels = plan_channels(problem, plan, END_RADIUS)
    skeleton = DwellPlan(
        scenario=problem.name,
        source=options.source,
        air_kerma_strength=air_kerma,
        prescription=options.prescription,
        dwells=tuple(candidate_dwells(problem, channels, options.step, tip)),
        delivery=Delivery(options.step, tip, options.min_dwell_time),
        calibration=calibrated,
        treatment_date=treatment_day(options),
    )
    found = structures(problem)
    check_dose_work(found, len(skeleton.dwells))
    kernel = DwellKernel(source, skeleton.positions, skeleton.directions, air_kerma)
    started = time.perf_counter()
    optimized, written, doses = _optimize(problem, found, kernel, skeleton, options)
    seconds = time.perf_counter() - started
    report = dose_report(problem, found, written, channels, doses)
    if options.robustness:
        report["robustness"] = robustness(found, written, channels)
    return DoseResult(
        dwells=written,
        optimized=optimized,
        structures=found,
        doses=doses,
        report=report,
        seconds=seconds,
        options=options,
        channels=tuple(channels),
    )


def check_dose_work(found: Structures, dwells: int) -> None:
    """Refuse a dose whose structures' points (all of them, the LP's and the report's) times
    ``dwells`` candidate dwells pass the ``dose_pairs`` work limit, naming the organ that
    holds most of the points, else ``coverage.grid``."""
    counts = {"coverage.grid": len(found.tumour_points) + len(found.mucosa) + len(found.falloff)}
    for i, organ in enumerate(found.organs):
        counts[f"organs[{i}] ({organ.organ.name})"] = len(organ.points) + len(organ.lp_points)
    points = sum(counts.values())
    check_work(
        "dose_pairs",
        float(points) * dwells,
        max(counts, key=lambda name: counts[name]),
        f"point-dwell pairs ({points:,} points of the tumours, organs, mucosa and normal "
        f"tissue x {dwells:,} candidate dwells)",
        "a coarser coverage.grid, smaller organs or a larger step",
    )


def _optimize(
    problem: Problem,
    found: Structures,
    kernel: DwellKernel,
    skeleton: DwellPlan,
    options: DoseOptions,
) -> tuple[Optimized, DwellPlan, StructureDoses]:
    """The LP's times as the dwell file holds them, and their dose at the structures' points;
    an organ whose D2cc on the report's cells passes its limit has its LP limit tightened and
    the LP solved again."""
    penalties, caps = lp_terms(found, options.prescription, options.weights, options.soft_organs)
    pairs = neighbour_pairs(skeleton.dwells)
    for _ in range(TIGHTENING_ROUNDS + 1):
        optimized = optimize_dwell_times(
            kernel,
            penalties,
            options.prescription,
            options.weights,
            caps,
            pairs,
            options.min_dwell_time,
        )
        _check_minimum(optimized, options.min_dwell_time)
        written = as_written(skeleton.with_times(optimized.times))
        doses = structure_doses(found, written)
        excess = _excess(found, doses, caps)
        if not excess:
            break
        caps = [replace(c, limit=c.limit * excess.get(c.name, 1.0)) for c in caps]
    return optimized, written, doses


def _check_minimum(optimized: Optimized, min_dwell_time: float) -> None:
    """Refuse a least dwell time that leaves no time at all (longer than the whole plan's)."""
    if not optimized.optimal:
        raise InputError("weights", f"the dwell-time LP failed: {optimized.status}")
    free = optimized.free_total
    if free > 0 and not optimized.times.any():
        raise InputError(
            "min_dwell_time",
            f"{min_dwell_time:g} s leaves no dwell time: the whole plan takes {free:.3g} s",
        )


def _excess(found: Structures, doses: StructureDoses, caps: Sequence[Cap]) -> dict[str, float]:
    """Per hard-limited organ whose D2cc on the report's cells (of the dose ``doses``) is
    above its limit, the factor (< 1) to scale its LP limit by."""
    from ribbonplan.dose.statistics import d2cc

    limits = {cap.name: cap.limit for cap in caps}
    factors = {}
    for organ, dose in zip(found.organs, doses.organs, strict=True):
        name, limit = organ.organ.name, organ.organ.d2cc
        if name not in limits or limit is None:
            continue
        value = d2cc(dose, organ.spacing)
        if math.isfinite(value) and value > limit:
            factors[name] = limit / value * (1 - 1e-3)
    return factors


#: The units of ``dose.json``.
UNITS = {
    "dose": "Gy",
    "time": "s",
    "air_kerma_strength": "U",
    "length": "mm",
    "V": "fraction",
    "volume": "cm^3",
    "area": "cm^2",
    "TRAK": "uGy m^2 (U h)",
}


def _finite(value: Any) -> Any:
    """``value`` with every nan replaced by None (JSON has no nan)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def as_written(plan: DwellPlan) -> DwellPlan:
    """``plan`` as its ``ribbonplan/dwell-1`` file holds it (positions and directions rounded
    as written), so that every statistic is that of the file."""
    return dwell_plan_from_json(dwell_plan_to_json(plan), "dwells")
