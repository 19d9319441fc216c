"""The dwell-time LP (``ribbonplan.dose.optimize``, ``ribbonplan.dose.lp``) and the dose
kernel it is built on: the dual with row generation reaches the primal's optimum, hard
limits hold, short dwells are dropped, and the kernel's bound is a bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from ribbonplan.dose import dose_rate_matrix, load_source
from ribbonplan.dose.kernel import (
    BOUND_EXTENT,
    BOUND_STEP,
    DwellKernel,
    bounded_rates,
    gy_per_second,
    rate_bound,
)
from ribbonplan.dose.optimize import (
    MODULATION_SCALE,
    Cap,
    Penalty,
    Weights,
    optimize_dwell_times,
    tail_mean,
)

SOURCE = load_source("vs2000")


def _toy(seed: int, m: int = 8) -> tuple[DwellKernel, np.ndarray, np.ndarray, np.ndarray]:
    """A kernel of m dwells on two straight channels, target points beside them, other
    points farther out and an organ's points on one side."""
    rng = np.random.default_rng(seed)
    half = m // 2
    positions = np.vstack(
        [
            np.column_stack([np.full(half, x), np.zeros(half), 2.5 * np.arange(half)])
            for x in (-4, 4)
        ]
    )
    directions = np.tile([0.0, 0.0, 1.0], (m, 1))
    kernel = DwellKernel(SOURCE, positions, directions, 40700.0)
    target = rng.uniform([-6, 3, -2], [6, 9, 10], (40, 3))
    other = rng.uniform([-15, -15, -6], [15, -3, 14], (30, 3))
    organ = rng.uniform([-6, 11, 0], [6, 16, 8], (60, 3))
    return kernel, target, other, organ


def _primal(kernel, penalties, caps, prescription, weights, pairs):
    """The primal of ``ribbonplan.dose.lp`` over every point, solved with scipy's HiGHS:
    (objective, times in s). T_ref is that of the coverage rows' starting points."""
    under = np.vstack([kernel.rows(p.points[p.initial()]) for p in penalties if p.under])
    t_ref = prescription / under.mean()
    scale = t_ref / prescription
    m = kernel.size
    blocks, costs, levels = [], [np.full(m, weights.time)], []
    for p in penalties:
        rows = kernel.rows(p.points) * scale * (-1 if p.under else 1)
        blocks.append((rows, len(p.points)))
        costs.append(p.prices)
        levels.append(np.full(len(p.points), (-1 if p.under else 1) * p.level / prescription))
    steps = np.zeros((len(pairs), m))
    steps[np.arange(len(pairs)), pairs[:, 0]], steps[np.arange(len(pairs)), pairs[:, 1]] = 1, -1
    price = weights.modulation * MODULATION_SCALE
    for sign in (1, -1):
        blocks.append((sign * steps, len(pairs)))
        costs.append(np.full(len(pairs), price))
        levels.append(np.zeros(len(pairs)))
    slacks = sum(n for _, n in blocks)
    extra = sum(1 + len(c.points) for c in caps)
    width = m + slacks + extra
    rows, offset = [], m
    for matrix, n in blocks:
        row = np.zeros((n, width))
        row[:, :m], row[:, offset : offset + n] = matrix, -np.eye(n)
        rows.append(row)
        offset += n
    bounds = [(0, None)] * (m + slacks)
    for cap in caps:
        n = len(cap.points)
        row = np.zeros((n + 1, width))
        row[:n, :m] = kernel.rows(cap.points) * scale
        row[:n, offset], row[:n, offset + 1 : offset + 1 + n] = -1.0, -np.eye(n)
        row[n, offset], row[n, offset + 1 : offset + 1 + n] = 1.0, cap.volumes / cap.volume
        rows.append(row)
        levels.append(np.concatenate([np.zeros(n), [cap.limit / prescription]]))
        bounds += [(None, None)] + [(0, None)] * n
        offset += 1 + n
    cost = np.concatenate([*costs, np.zeros(extra)])
    result = linprog(
        cost, A_ub=np.vstack(rows), b_ub=np.concatenate(levels), bounds=bounds, method="highs"
    )
    assert result.status == 0
    return result.fun, result.x[:m] * t_ref


def _terms(kernel, target, other, organ, limit=None, start=None):
    p = 7.0
    penalties = [
        Penalty("target", target, p, np.full(len(target), 1 / len(target)), True, start),
        Penalty("hot", target, 1.5 * p, np.full(len(target), 0.01 / len(target))),
        Penalty("other", other, p, np.full(len(other), 0.05 / len(other))),
    ]
    caps = [] if limit is None else [Cap("organ", organ, np.full(len(organ), 100.0), limit)]
    return penalties, caps


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("case", ["plain", "modulated", "capped", "subset"])
def test_the_dual_with_row_generation_reaches_the_primal_optimum(seed, case):
    kernel, target, other, organ = _toy(seed)
    start = (np.arange(len(target)) % 4 == 0) if case == "subset" else None
    free = optimize_dwell_times(kernel, _terms(kernel, target, other, organ)[0], 7.0)
    free_d = tail_mean(kernel.dose(organ, free.times), np.full(len(organ), 100.0), 2000.0)
    limit = 0.7 * free_d if case == "capped" else None
    penalties, caps = _terms(kernel, target, other, organ, limit, start)
    weights = Weights(modulation=0.5 if case == "modulated" else 0.0)
    pairs = np.array([(i, i + 1) for i in range(kernel.size - 1) if i != kernel.size // 2 - 1])
    result = optimize_dwell_times(kernel, penalties, 7.0, weights, caps, pairs)
    objective, _ = _primal(kernel, penalties, caps, 7.0, weights, pairs)
    assert result.optimal and result.objective == pytest.approx(objective, rel=1e-6, abs=1e-9)
    if case == "capped":
        dose = kernel.dose(organ, result.times)
        assert tail_mean(dose, np.full(len(organ), 100.0), 2000.0) <= limit * (1 + 1e-6)
        assert result.binding == ["organ"] and result.cap_prices["organ"] > 0
        assert result.rows["organ"] < len(organ)  # only the hot ones were needed


def test_short_dwells_are_dropped():
    kernel, target, other, organ = _toy(4, m=12)
    penalties, _ = _terms(kernel, target, other, organ)
    free = optimize_dwell_times(kernel, penalties, 7.0, Weights(modulation=0.0))
    least = np.sort(free.times[free.times > 0])[1] * 1.01  # the two shortest are too short
    result = optimize_dwell_times(kernel, penalties, 7.0, Weights(modulation=0.0), min_time=least)
    loaded = result.times[result.times > 0]
    assert result.optimal and np.all(loaded >= least) and len(loaded) >= 1
    assert result.objective >= free.objective - 1e-12


def test_nothing_to_optimize():
    kernel, _, other, _ = _toy(0)
    result = optimize_dwell_times(kernel, [Penalty("other", other, 7.0, np.ones(len(other)))], 7.0)
    assert result.optimal and not result.times.any()


def test_tail_mean():
    dose = np.arange(1.0, 11.0)  # 10 points of 1 mm^3
    assert tail_mean(dose, np.ones(10), 3.0) == pytest.approx(9.0)  # 10, 9, 8
    assert tail_mean(dose, np.ones(10), 2.5) == pytest.approx((10 + 9 + 0.5 * 8) / 2.5)
    assert math.isnan(tail_mean(dose, np.ones(10), 11.0))
    assert tail_mean(dose, np.full(10, 2.0), 4.0) == pytest.approx(9.5)


def test_kernel_rows_and_dose():
    kernel, target, _, _ = _toy(1)
    rows = kernel.rows(target)
    expected = gy_per_second(
        dose_rate_matrix(SOURCE, target, kernel.positions, kernel.directions), 40700.0
    )
    np.testing.assert_allclose(rows, expected, rtol=1e-14)
    times = np.linspace(0, 7, kernel.size)
    np.testing.assert_allclose(kernel.dose(target, times), rows @ times, rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.3, 80.0), st.floats(0.0, math.pi), st.sampled_from(["vs2000", "gammamed-plus-hdr"])
)
def test_the_rate_bound_bounds_the_rate(distance, angle, source_id):
    source = load_source(source_id)
    point = distance * np.array([[math.sin(angle), 0.0, math.cos(angle)]])
    rate = dose_rate_matrix(source, point, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))[0, 0]
    assert rate <= rate_bound(source, distance) * (1 + 1e-12)


@pytest.mark.parametrize("source_id", ["vs2000", "gammamed-plus-hdr"])
def test_the_tabulated_bound_bounds_the_rate_bound(source_id):
    source = load_source(source_id)
    fine = np.linspace(0.0, BOUND_EXTENT + 50.0, 200_001)
    exact = rate_bound(source, fine)
    assert np.all(np.diff(exact[np.isfinite(exact)]) <= 0)  # what the table relies on
    steps = BOUND_STEP * np.arange(round(BOUND_EXTENT / BOUND_STEP) + 10)
    distance = np.concatenate([fine, steps, np.nextafter(steps, np.inf), [1e4, np.inf]])
    looked_up = bounded_rates(source, distance)
    assert np.all(looked_up >= rate_bound(source, distance))
    assert np.all(looked_up <= rate_bound(source, np.maximum(distance - 2 * BOUND_STEP, 0)))


def test_the_dose_bound_bounds_the_dose_in_its_ball():
    kernel, target, other, _ = _toy(2)
    times = np.linspace(1, 9, kernel.size)
    centres = np.vstack([target, other])
    rng = np.random.default_rng(0)
    for radius in (0.0, 2.0):
        bound = kernel.dose_bound(centres, radius, times)
        moved = centres + radius * rng.uniform(-1, 1, centres.shape) / math.sqrt(3)
        assert np.all(kernel.dose(moved, times) <= bound * (1 + 1e-12))
