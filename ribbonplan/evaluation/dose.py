"""The dose of a plan: candidate dwells along its channels, optimized dwell times, and the
dose statistics of its tumours and organs at risk (what ``ribbonplan dose`` reports).

Candidate dwell positions lie every ``step`` mm along every channel of the plan's solved
ribbons (:func:`ribbonplan.dose.dwells.candidate_positions` on the centre lines of
:func:`ribbonplan.channels.plan_channels`); the dwell times come from the LP of
:mod:`ribbonplan.dose.optimize` on the tumour points of the coverage grid and a shell around
them; the statistics from :mod:`ribbonplan.dose.statistics`. Units: mm, s, Gy, U.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ribbonplan.channels import plan_channels
from ribbonplan.dose import dose_rate_matrix, load_source
from ribbonplan.dose.dwells import (
    DEFAULT_AIR_KERMA,
    DEFAULT_PRESCRIPTION,
    DEFAULT_SOURCE,
    DEFAULT_STEP,
    Dwell,
    DwellPlan,
    candidate_positions,
    check_source,
    dose_at,
    gy_per_second,
)
from ribbonplan.dose.optimize import Optimized, Weights, optimize_dwell_times, shell_points
from ribbonplan.dose.statistics import d2cc, dose_statistics
from ribbonplan.errors import InputError
from ribbonplan.geometry.inside import _run_points, _tumour_runs, ray_contains
from ribbonplan.geometry.shapes import shape_mesh
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.schema import Organ

from .coverage import tumour_points

#: Lumen end-cap radius passed to plan_channels (mm); it only shapes the centre line past the
#: entry, never the dwell segment.
END_RADIUS = 0.0


def tumour_labels(problem: Problem, points: np.ndarray) -> np.ndarray:
    """(N,) index (0-based, in the scenario's order) of the first tumour of ``problem`` that
    contains each of ``points`` (N, 3) (mm), by :func:`ray_contains` (the test behind
    :func:`ribbonplan.evaluation.coverage.tumour_points`); -1 for a point in none."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    labels = np.full(len(points), -1, dtype=int)
    for k, tumour in enumerate(problem.tumors):
        open_points = np.flatnonzero(labels < 0)
        if len(open_points) == 0:
            break
        inside = ray_contains(tumour.mesh, points[open_points])
        labels[open_points[inside]] = k
    return labels


def organ_points(problem: Problem) -> list[tuple[Organ, np.ndarray]]:
    """Each organ at risk of the scenario (``organs:``) with its (n, 3) points (mm): the
    coverage grid's points ``spacing * (i, j, k)`` inside the organ's shape, found as
    :func:`ribbonplan.evaluation.coverage.tumour_points` finds a tumour's."""
    base_dir = problem.source.parent if problem.source is not None else Path.cwd()
    spacing = problem.coverage_grid
    found = []
    for i, organ in enumerate(problem.scenario.organs):
        mesh = shape_mesh(organ.shape, f"organs[{i}] ({organ.name})", base_dir)
        found.append((organ, _run_points(_tumour_runs(mesh, spacing)) * spacing))
    return found


@dataclass(frozen=True)
class DoseResult:
    """The outcome of :func:`plan_dose`.

    Attributes:
        dwells: the dwell plan with the optimized times.
        optimized: the solver's result.
        tumour_points: (N, 3) tumour points (mm).
        labels: (N,) tumour index of each point.
        dose: (N,) dose at the tumour points (Gy).
        statistics: :func:`ribbonplan.dose.statistics.dose_statistics` of ``dose``.
        seconds: wall time of the dose matrices and the LP (s).
        organs: one dict per organ at risk (:func:`organ_statistics`).
        weights: the LP's weights.
    """

    dwells: DwellPlan
    optimized: Optimized
    tumour_points: np.ndarray
    labels: np.ndarray
    dose: np.ndarray
    statistics: dict[str, Any]
    seconds: float
    organs: list[dict[str, Any]]
    weights: Weights


def check_options(
    source: str, prescription: float, air_kerma: float, step: float, modulation: float = 0.0
) -> None:
    """:class:`InputError` naming the option, unless each is usable."""
    for option, value, unit in (
        ("--prescription", prescription, "Gy"),
        ("--air-kerma", air_kerma, "U"),
        ("--step", step, "mm"),
    ):
        if not (math.isfinite(value) and value > 0):
            raise InputError(option, f"must be a finite number > 0 in {unit}, got {value!r}")
    if not (math.isfinite(modulation) and modulation >= 0):
        raise InputError("--modulation", f"must be a finite number >= 0, got {modulation!r}")
    check_source(source, air_kerma)


def candidate_dwells(problem: Problem, plan: Plan, step: float = DEFAULT_STEP) -> list[Dwell]:
    """Candidate dwells (times 0) every ``step`` mm along every channel of the plan's solved
    ribbons, channel by channel in the exported channels' order, tip first."""
    dwells = []
    for channel in plan_channels(problem, plan, END_RADIUS):
        length = problem.ribbon(channel.ribbon).dwell_length
        _, positions, directions = candidate_positions(
            channel.points, channel.first_dwell_from_tip, length, step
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


def plan_dose(
    problem: Problem,
    plan: Plan,
    source_id: str = DEFAULT_SOURCE,
    prescription: float = DEFAULT_PRESCRIPTION,
    air_kerma: float = DEFAULT_AIR_KERMA,
    step: float = DEFAULT_STEP,
    weights: Weights | None = None,
) -> DoseResult:
    """Candidate dwells, their optimized times and the tumour dose of ``plan``; the organs at
    risk with a D2cc limit are penalised in the LP (:mod:`ribbonplan.dose.optimize`), and
    with ``weights.modulation`` > 0 the time differences of neighbouring dwells too."""
    weights = weights or Weights()
    check_options(source_id, prescription, air_kerma, step, weights.modulation)
    source = load_source(source_id)
    skeleton = DwellPlan(
        problem.name,
        source_id,
        air_kerma,
        prescription,
        tuple(candidate_dwells(problem, plan, step)),
    )
    points = tumour_points(problem)
    shell = shell_points(points, problem.coverage_grid)
    organ_grid = organ_points(problem)
    limited = [(o, p) for o, p in organ_grid if o.d2cc is not None and len(p)]
    started = time.perf_counter()

    def dose_per_second(at: np.ndarray) -> np.ndarray:
        rates = dose_rate_matrix(source, at, skeleton.positions, skeleton.directions)
        return gy_per_second(rates, air_kerma)

    a = dose_per_second(points)
    organ_doses = [(dose_per_second(at), organ.d2cc) for organ, at in limited]
    optimized = optimize_dwell_times(
        a, dose_per_second(shell), prescription, weights, organ_doses,
        neighbour_pairs(skeleton.dwells),
    )  # fmt: skip
    seconds = time.perf_counter() - started
    dose = a @ optimized.times
    labels = tumour_labels(problem, points)
    names = [tumour.label for tumour in problem.tumors]
    statistics = dose_statistics(dose, prescription, labels, names)
    dwells = skeleton.with_times(optimized.times)
    organs = organ_statistics(problem, dwells, organ_grid)
    return DoseResult(
        dwells, optimized, points, labels, dose, statistics, seconds, organs, weights
    )  # fmt: skip


def organ_statistics(
    problem: Problem,
    dwells: DwellPlan,
    organs: list[tuple[Organ, np.ndarray]] | None = None,
) -> list[dict[str, Any]]:
    """Per organ at risk of the scenario: its name, grid points, volume (cm^3), D2cc, mean and
    max dose (Gy, None without points or below 2 cm^3), its D2cc limit (Gy or None) and
    whether D2cc is within it (None without a limit). ``organs``: the scenario's
    :func:`organ_points`, when already found."""
    spacing = problem.coverage_grid
    found = []
    for organ, points in organ_points(problem) if organs is None else organs:
        dose = dose_at(points, dwells) if len(points) else np.zeros(0)
        value = d2cc(dose, spacing)
        within = None if organ.d2cc is None or math.isnan(value) else bool(value <= organ.d2cc)
        found.append(
            {
                "name": organ.name,
                "points": len(points),
                "volume_cc": len(points) * spacing**3 / 1000.0,
                "D2cc": value,
                "mean": float(dose.mean()) if len(dose) else math.nan,
                "max": float(dose.max()) if len(dose) else math.nan,
                "limit_D2cc": organ.d2cc,
                "within_limit": within,
            }
        )
    return found


def dose_document(result: DoseResult) -> dict[str, Any]:
    """The contents of ``dose.json``."""
    plan = result.dwells
    return {
        "scenario": plan.scenario,
        "source": plan.source,
        "prescription": plan.prescription,
        "air_kerma_strength": plan.air_kerma_strength,
        "units": {"dose": "Gy", "time": "s", "air_kerma_strength": "U", "V": "fraction"},
        "total_time": plan.total_time,
        "dwells": len(plan.dwells),
        "active_dwells": int(np.count_nonzero(plan.times > 0)),
        "optimizer": {
            "solver": "highs",
            "weights": asdict(result.weights),
            "status": result.optimized.status,
            "message": result.optimized.message,
            "objective": result.optimized.objective,
        },
        "statistics": _finite(result.statistics),
        "organs": _finite(result.organs),
    }


def _finite(value: Any) -> Any:
    """``value`` with every nan replaced by None (JSON has no nan)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
