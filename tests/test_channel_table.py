"""channels.csv on hand-built plans: numbers, the one length definition, the DICOM lengths with a
transfer tube, dwell positions along the centre line, and the transfer tube's checks.

The expected lengths are worked out from the plans' geometry (arc and straight runs), not from
the exporter's centre lines. Lengths are millimetres.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from ribbonplan.channels import Channel, check_transfer_tube, plan_channels
from ribbonplan.errors import InputError
from ribbonplan.exporters.table import write_channel_table
from ribbonplan.io.scenario import load_scenario
from ribbonplan.kinematics import integrate
from ribbonplan.testing import implant_fig8_plan, plan_of, steps_to_entry

TRANSFER_TUBE = 1200.0
BUILTIN = Path(__file__).parent.parent / "ribbonplan" / "scenarios"

COLUMNS = [
    "number",
    "ribbon",
    "channel_in_ribbon",
    "label",
    "length_mm",
    "transfer_tube_mm",
    "inner_length_mm",
    "effective_length_mm",
    "first_dwell_from_tip_mm",
    "dwell_step_mm",
    "dwell_count",
    "dwell_from_tip_mm",
    "entry_x",
    "entry_y",
    "entry_z",
    "tip_x",
    "tip_y",
    "tip_z",
    "dwell_points",
]


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as stream:
        return list(csv.DictReader(stream))


def floats(text: str) -> np.ndarray:
    return np.array(text.split(";"), dtype=float)


@pytest.fixture(scope="module")
def fig8():
    problem = load_scenario("implant-fig8")
    plan = implant_fig8_plan(problem)
    return problem, plan, plan_channels(problem, plan, 1.0)


@pytest.fixture(scope="module")
def fig8_rows(fig8, tmp_path_factory) -> list[dict[str, str]]:
    _, _, channels = fig8
    path = tmp_path_factory.mktemp("table") / "channels.csv"
    return read_rows(write_channel_table(channels, path, transfer_tube=TRANSFER_TUBE))


def expected_lengths(problem, plan) -> list[float]:
    """Every channel's entry-to-tip length from the geometry of :func:`implant_fig8_plan`:
    the dwell segment, an arc about the binormal (the same radius for every channel, which are
    offset along the axis of the turn), then straight down (-z) to the entry plane z = 0."""
    np.testing.assert_allclose(problem.entry.normal, [0, 0, -1], atol=1e-12)
    lengths = []
    for spec, ribbon in zip(problem.ribbons, plan.ribbons, strict=True):
        arc = ribbon.steps[ribbon.steps[:, 1] != 0]
        end = integrate(spec.start, arc)[-1]
        np.testing.assert_allclose(end[:3, 0], [0, 0, -1], atol=1e-9)
        arc_length = float(arc[:, 0].sum())  # steps are (length, turn, twist)
        for offset in spec.channel_offsets():
            height = (end[:3, 3] + offset * end[:3, 2])[2]
            lengths.append(spec.dwell_length + arc_length + height)
    return lengths


def test_columns_and_numbers(fig8, fig8_rows):
    problem, _, _ = fig8
    assert list(fig8_rows[0]) == COLUMNS
    assert [int(row["number"]) for row in fig8_rows] == list(range(1, 37))
    # Ribbon by ribbon in the plan's order, index order within each ribbon.
    expected = [(spec.name, k) for spec in problem.ribbons for k in range(spec.channels)]
    found = [(row["ribbon"], int(row["channel_in_ribbon"])) for row in fig8_rows]
    assert found == expected
    assert fig8_rows[9]["label"] == "t2b[3]"


def test_length_is_the_entry_to_tip_arc_length(fig8, fig8_rows):
    problem, plan, _ = fig8
    lengths = np.array([float(row["length_mm"]) for row in fig8_rows])
    # Chords at most 1 mm apart on arcs of radius 11.1 mm fall short by under 0.01 mm.
    np.testing.assert_allclose(lengths, expected_lengths(problem, plan), atol=0.01)
    # The t2a: 50.2 mm with its 15 mm dwell segment.
    assert lengths[0] == pytest.approx(50.17, abs=0.01)


def test_transfer_tube_gives_the_dicom_lengths(fig8_rows):
    for row in fig8_rows:
        length, first = float(row["length_mm"]), float(row["first_dwell_from_tip_mm"])
        assert float(row["transfer_tube_mm"]) == TRANSFER_TUBE
        assert float(row["inner_length_mm"]) == pytest.approx(length + TRANSFER_TUBE, abs=1e-4)
        effective = float(row["effective_length_mm"])
        assert effective == pytest.approx(length + TRANSFER_TUBE - first, abs=2e-4)


def test_dwell_positions_lie_along_the_centre_line(fig8, fig8_rows):
    problem, _, channels = fig8
    for row, channel in zip(fig8_rows, channels, strict=True):
        spec = problem.ribbon(row["ribbon"])
        distances = floats(row["dwell_from_tip_mm"])
        cells = max(1, round(spec.dwell_length / 5.0))
        cell = spec.dwell_length / cells
        # The cell centres of the dwell segment (FORMATS.md), measured from the tip.
        np.testing.assert_allclose(distances, (np.arange(cells) + 0.5) * cell, atol=1e-4)
        assert int(row["dwell_count"]) == len(distances) == cells
        assert float(row["first_dwell_from_tip_mm"]) == pytest.approx(distances[0], abs=1e-4)
        assert float(row["dwell_step_mm"]) == pytest.approx(cell, abs=1e-4)
        # Walking that far along the centre line from the tip reaches the dwell points.
        points = channel.points
        arc = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        walked = np.stack([np.interp(distances, arc, points[:, a]) for a in range(3)], axis=1)
        listed = np.array([p.split() for p in row["dwell_points"].split(";")], dtype=float)
        np.testing.assert_allclose(walked, listed, atol=1e-3)


@pytest.fixture(scope="module")
def no_dwell(tmp_path_factory):
    """multi-ribbon with no dwell segments (3 ribbons x 3 channels): one dwell point each, at
    the tip; the ribbons twist on their way down."""
    text = (BUILTIN / "multi-ribbon.yaml").read_text(encoding="utf-8")
    assert text.count("dwell_length: 10") == 3
    path = tmp_path_factory.mktemp("scenario") / "no-dwell.yaml"
    path.write_text(text.replace("dwell_length: 10", "dwell_length: 0"), encoding="utf-8")
    problem = load_scenario(str(path))
    plan = plan_of(problem, [steps_to_entry(problem, s, twist_rate=0.02) for s in problem.ribbons])
    return problem, plan


def test_zero_dwell_length_and_twisting_ribbons(no_dwell, tmp_path):
    problem, plan = no_dwell
    channels = plan_channels(problem, plan, 1.0)
    rows = read_rows(write_channel_table(channels, tmp_path / "c.csv", transfer_tube=5))
    assert [row["number"] for row in rows] == [str(n) for n in range(1, 10)]
    for row in rows:
        assert row["dwell_count"] == "1" and float(row["dwell_from_tip_mm"]) == 0.0
        assert float(row["first_dwell_from_tip_mm"]) == 0.0 == float(row["dwell_step_mm"])
        assert row["effective_length_mm"] == row["inner_length_mm"]
        assert float(row["inner_length_mm"]) == pytest.approx(float(row["length_mm"]) + 5)
    for spec, ribbon in zip(problem.ribbons, plan.ribbons, strict=True):
        straight = float(ribbon.steps[:, 0].sum())  # the middle channel runs straight down
        lengths = [float(r["length_mm"]) for r in rows if r["ribbon"] == spec.name]
        assert lengths[1] == pytest.approx(straight, abs=1e-6)
        # A helix of radius r twisting at tau rad/mm: longer by the factor sqrt(1 + (tau r)^2).
        rate = ribbon.steps[:, 2] / ribbon.steps[:, 0]  # steps are (length, turn, twist)
        tau, radius = rate[0], abs(spec.channel_offsets()[0])
        np.testing.assert_allclose(rate, 0.02)
        helix = straight * math.hypot(1.0, tau * radius)
        assert lengths[0] == pytest.approx(helix, abs=0.01) and lengths[2] == lengths[0]


@pytest.mark.parametrize("value", [-1.0, math.nan, math.inf, "long", None, True])
def test_unusable_transfer_tube_is_an_input_error(fig8, tmp_path, value):
    _, _, channels = fig8
    with pytest.raises(InputError, match=r"^transfer_tube: ") as error:
        write_channel_table(channels, tmp_path / "c.csv", transfer_tube=value)
    assert error.value.field == "transfer_tube"  # the library names its parameter
    assert not (tmp_path / "c.csv").exists()


def test_check_transfer_tube_accepts_lengths():
    assert check_transfer_tube(0) == 0.0 and check_transfer_tube(1200) == 1200.0


def test_channel_names(fig8):
    _, _, channels = fig8
    channel: Channel = channels[6]
    assert (channel.number, channel.name, channel.title) == (7, "ch07", "ch07 (t2b[0])")
    assert channel.inner_length(10.0) == pytest.approx(channel.length + 10.0)
