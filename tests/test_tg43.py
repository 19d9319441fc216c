"""The TG-43 engine (ribbonplan.dose) and ``ribbonplan tg43``: the engine reproduces the
consensus tables at their nodes, its geometry limits and symmetries, the points x dwells matrix
and the command's round trip and bad input."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from ribbonplan.cli import main
from ribbonplan.dose import (
    R_MIN_CM,
    anisotropy,
    dose_rate,
    dose_rate_matrix,
    geometry_factor,
    load_source,
    radial_dose,
    source_ids,
)
from ribbonplan.dose import data as sources_module
from ribbonplan.errors import InputError

IDS = ["gammamed-plus-hdr", "vs2000"]


@pytest.fixture(params=IDS)
def source(request):
    return load_source(request.param)


def test_shipped_sources():
    assert source_ids() == IDS
    vs = load_source("vs2000")
    assert (vs.dose_rate_constant, vs.active_length_cm) == (1.1, 0.5)
    assert vs.anisotropy.shape == (10, 47) and len(vs.radial_r_cm) == 14
    gm = load_source("gammamed-plus-hdr")
    assert (gm.dose_rate_constant, gm.active_length_cm) == (1.1165, 0.35)
    assert gm.anisotropy.shape == (18, 39)
    assert not vs.anisotropy.flags.writeable


def test_shipped_files_are_the_reference_unchanged():
    reference = Path("/work/shared/reference/tg43")
    if not reference.is_dir():
        pytest.skip("no shared reference here")
    shipped = Path(sources_module.__file__).parent / "sources"
    for source_id in IDS:
        for file in (reference / source_id).iterdir():
            assert (shipped / source_id / file.name).read_bytes() == file.read_bytes()


def test_unknown_source_names_the_known_ones():
    with pytest.raises(InputError, match=r"unknown source 'nope'.*gammamed-plus-hdr, vs2000"):
        load_source("nope")


#: The descriptive part of a valid ``source.yaml``.
META = "name: x\nmanufacturer: m\nisotope: Ir-192\nhalf_life_days: 73.83\n"


@pytest.mark.parametrize(
    ("file", "text", "problem"),
    [
        ("radial_dose.csv", "r_cm,g_L\n0,1\n1,x\n", "not a number"),
        ("radial_dose.csv", "r,g\n0,1\n1,1\n", "header"),
        ("radial_dose.csv", "r_cm,g_L\n1,1\n0.5,1\n", "increase"),
        ("anisotropy.csv", "r_cm\\theta_deg,0,180\n0,1,1\n1,1\n", "every row"),
        ("anisotropy.csv", "r_cm\\theta_deg,0,90\n0,1,1\n1,1,1\n", "0 to 180"),
        ("source.yaml", "name: x\n", "dose_rate_constant"),
        (
            "source.yaml",
            META + "dose_rate_constant: {value: -1}\nactive_length_cm: 1\n",
            "dose_rate_constant.*positive",
        ),
        (
            "source.yaml",
            META.replace("73.83", "-1") + "dose_rate_constant: {value: 1}\nactive_length_cm: 1\n",
            "half_life_days.*positive",
        ),
        (
            "source.yaml",
            "name: x\nisotope: Ir-192\nhalf_life_days: 1\n"
            "dose_rate_constant: {value: 1}\nactive_length_cm: 1\n",
            "manufacturer",
        ),
    ],
)
def test_malformed_source_file(tmp_path, monkeypatch, file, text, problem):
    original = Path(sources_module.__file__).parent / "sources" / "vs2000"
    folder = tmp_path / "vs2000"
    folder.mkdir()
    for entry in original.iterdir():
        (folder / entry.name).write_bytes(entry.read_bytes())
    (folder / file).write_text(text)
    monkeypatch.setattr(sources_module, "_folder", lambda: tmp_path)
    load_source.cache_clear()  # the shipped vs2000, read by earlier tests, is cached
    with pytest.raises(InputError, match=problem) as error:
        load_source("vs2000")
    assert file in str(error.value)


def test_tables_at_their_nodes(source):
    assert np.array_equal(radial_dose(source, source.radial_r_cm), source.radial_g)
    r, theta = np.meshgrid(source.anisotropy_r_cm, source.anisotropy_theta_deg, indexing="ij")
    assert np.array_equal(anisotropy(source, r, theta), source.anisotropy)
    nodes = source.radial_r_cm[source.radial_r_cm >= 0.25]
    length = source.active_length_cm
    ratio = geometry_factor(nodes, 90.0, length) / geometry_factor(1.0, 90.0, length)
    expected = source.dose_rate_constant * radial_dose(source, nodes) * ratio
    assert np.allclose(dose_rate(source, nodes, 90.0), expected, rtol=1e-13, atol=0)
    f_nodes = source.anisotropy_r_cm[source.anisotropy_r_cm >= 0.25]
    assert np.array_equal(anisotropy(source, f_nodes, 90.0), np.ones(len(f_nodes)))


def test_reference_point(source):
    assert radial_dose(source, 1.0) == 1.0
    assert anisotropy(source, 1.0, 90.0) == 1.0
    assert dose_rate(source, 1.0, 90.0) == pytest.approx(source.dose_rate_constant, rel=1e-14)


def test_interpolation_rules(source):
    r, g = source.radial_r_cm, source.radial_g
    assert radial_dose(source, r[-1] + 5) == g[-1] and radial_dose(source, -1.0) == g[0]
    middle = 0.5 * (r[6] + r[7])
    assert radial_dose(source, middle) == pytest.approx(0.5 * (g[6] + g[7]))
    rs, ts, table = source.anisotropy_r_cm, source.anisotropy_theta_deg, source.anisotropy
    value = anisotropy(source, 0.5 * (rs[3] + rs[4]), 0.5 * (ts[5] + ts[6]))
    assert value == pytest.approx(table[3:5, 5:7].mean())
    assert np.array_equal(anisotropy(source, 50.0, ts), table[-1])


@pytest.mark.parametrize(
    "axis",
    [
        np.array([0.0, 0.25, 0.5, 1.0, 2.0, 7.5, 10.0]),  # a lattice: the table alone
        np.array([0.0, 0.2, 0.25, 0.6, 1.0, 3.0]),  # no exact lattice: the index corrected
        np.array([-3.0, -1.0, 0.1, 0.3, 5.0]),
    ],
)
def test_bracket_is_a_binary_search(axis):
    from ribbonplan.dose.tg43 import _bracket

    rng = np.random.default_rng(0)
    spread = rng.uniform(axis[0] - 1, axis[-1] + 1, 10000)
    values = np.concatenate([axis, np.nextafter(axis, -np.inf), np.nextafter(axis, np.inf), spread])
    clipped = np.clip(values, axis[0], axis[-1])
    index, weight = _bracket(axis, values)
    expected = np.clip(np.searchsorted(axis, clipped, side="right") - 1, 0, len(axis) - 2)
    assert np.array_equal(index, expected)
    low, high = axis[index], axis[index + 1]
    assert np.array_equal(weight, (clipped - low) / (high - low))
    assert np.all((weight >= 0) & (weight <= 1))


def test_geometry_factor_limits():
    length = 0.5
    # far away it is the inverse square law
    for r in (20.0, 50.0, 200.0):
        for theta in (0.0, 30.0, 90.0, 180.0):
            assert r * r * geometry_factor(r, theta, length) == pytest.approx(1.0, abs=1e-3)
    # on the axis: the exact limit, approached continuously
    for r in (0.3, 1.0, 4.0):
        on_axis = 1.0 / (r * r - length * length / 4)
        assert geometry_factor(r, 0.0, length) == pytest.approx(on_axis, rel=1e-15)
        assert geometry_factor(r, 180.0, length) == pytest.approx(on_axis, rel=1e-12)
        near = geometry_factor(r, np.array([1e-3, 1e-6, 1e-9, 179.999999]), length)
        assert np.allclose(near, on_axis, rtol=1e-5)
    # on the segment itself it diverges; beside it it is finite
    assert geometry_factor(0.1, 0.0, length) == math.inf
    assert math.isfinite(geometry_factor(0.1, 1.0, length))
    assert geometry_factor(2.0, 45.0, 0.0) == 0.25


def test_inverse_square_far_on_the_transverse_axis(source):
    # r^2 D / (Lambda g_L(r)) -> 1 / G_L(1 cm, 90 deg); the line source's excess falls as
    # L^2 / (12 r^2), and g_L is held at its last value beyond the table
    length = source.active_length_cm
    reference = geometry_factor(1.0, 90.0, length)
    errors = []
    for r in (5.0, 10.0, 20.0, 100.0):
        rate = dose_rate(source, r, 90.0)
        scaled = r * r * rate / (source.dose_rate_constant * radial_dose(source, r))
        errors.append(abs(scaled * reference - 1.0))
        assert errors[-1] <= length**2 / (12 * r * r) * 1.001
    assert errors == sorted(errors, reverse=True) and errors[-1] < 1e-5


def test_on_axis_dose_rate_continuous(source):
    for r in (0.5, 1.0, 3.0, 10.0):
        for axis in (0.0, 180.0):
            step = 1e-7 if axis == 0.0 else -1e-7
            assert dose_rate(source, r, axis + step) == pytest.approx(
                dose_rate(source, r, axis), rel=1e-6
            )


def test_inside_the_source_is_clamped_and_finite(source):
    length = source.active_length_cm
    z = np.linspace(-1.0, 1.0, 201) * length
    rates = dose_rate(source, np.abs(z), np.where(z >= 0, 0.0, 180.0))
    assert np.all(np.isfinite(rates)) and np.all(rates > 0)
    # at the centre: the transverse point R_MIN_CM away
    assert dose_rate(source, 0.0, 0.0) == dose_rate(source, R_MIN_CM, 90.0)
    assert dose_rate(source, 1e-5, 90.0) == dose_rate(source, R_MIN_CM, 90.0)
    # at least R_MIN_CM from the segment nothing changes
    r = 2 * R_MIN_CM
    expected = (
        source.dose_rate_constant
        * geometry_factor(r, 90.0, length)
        / geometry_factor(1.0, 90.0, length)
        * radial_dose(source, r)
        * anisotropy(source, r, 90.0)
    )
    assert dose_rate(source, r, 90.0) == pytest.approx(expected, rel=1e-14)


def test_symmetric_in_y(source):
    z = np.linspace(-7.0, 7.0, 29)[:, None]
    y = np.linspace(0.05, 7.0, 23)[None, :]
    up = dose_rate(source, np.hypot(z, y), np.degrees(np.arctan2(y, z)))
    down = dose_rate(source, np.hypot(z, -y), np.degrees(np.arctan2(np.abs(-y), z)))
    assert np.array_equal(up, down)


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_matrix_symmetric_about_the_axis_and_rigid(source):
    rng = np.random.default_rng(1)
    points = rng.uniform(-60.0, 60.0, size=(300, 3))
    axis = np.array([[0.0, 0.0, 1.0]])
    rates = dose_rate_matrix(source, points, np.zeros((1, 3)), axis)
    for angle in (0.3, 1.7, np.pi):
        c, s = np.cos(angle), np.sin(angle)
        spin = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        turned = dose_rate_matrix(source, points @ spin.T, np.zeros((1, 3)), axis)
        assert np.allclose(turned, rates, rtol=1e-12, atol=0)
    mirrored = dose_rate_matrix(source, points * [1.0, -1.0, 1.0], np.zeros((1, 3)), axis)
    assert np.allclose(mirrored, rates, rtol=1e-12, atol=0)
    # moving and turning the whole arrangement changes nothing
    rotation, shift = _rotation(rng), rng.uniform(-30.0, 30.0, size=3)
    moved = dose_rate_matrix(source, points @ rotation.T + shift, shift[None, :], axis @ rotation.T)
    assert np.allclose(moved, rates, rtol=1e-10, atol=0)


def test_matrix_agrees_with_the_scalar_formula(source):
    rng = np.random.default_rng(2)
    points = rng.uniform(-50.0, 50.0, size=(40, 3))
    positions = rng.uniform(-20.0, 20.0, size=(7, 3))
    directions = rng.normal(size=(7, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    matrix = dose_rate_matrix(source, points, positions, directions * 3.0)  # any length works
    assert matrix.shape == (40, 7)
    for n in range(40):
        for m in range(7):
            offset = (points[n] - positions[m]) / 10.0  # mm -> cm
            r = float(np.linalg.norm(offset))
            theta = math.degrees(math.acos(np.clip(offset @ directions[m] / r, -1.0, 1.0)))
            assert matrix[n, m] == pytest.approx(float(dose_rate(source, r, theta)), rel=1e-9)


def test_matrix_units_and_errors(source):
    # 10 mm from the centre on the transverse axis is the reference point
    rate = dose_rate_matrix(source, [[10.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    assert rate[0, 0] == pytest.approx(source.dose_rate_constant, rel=1e-13)
    # tip side (+z) and cable side (-z) differ as F(r, 0) and F(r, 180) do
    tip, cable = dose_rate_matrix(source, [[0, 0, 20.0], [0, 0, -20.0]], [[0, 0, 0]], [[0, 0, 1]])
    assert tip[0] / cable[0] == pytest.approx(
        anisotropy(source, 2.0, 0.0) / anisotropy(source, 2.0, 180.0)
    )
    with pytest.raises(ValueError, match="points"):
        dose_rate_matrix(source, np.zeros((3, 2)), np.zeros((1, 3)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="match"):
        dose_rate_matrix(source, np.zeros((3, 3)), np.zeros((2, 3)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="non-zero"):
        dose_rate_matrix(source, np.zeros((3, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="finite"):
        dose_rate_matrix(source, np.full((1, 3), np.nan), np.zeros((1, 3)), np.ones((1, 3)))


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_cli_round_trip(tmp_path):
    given = tmp_path / "points.csv"
    given.write_text("z_cm,y_cm\n0,1\n1,0\n-1,0\n2.5,-3\n0.0,2.00\n")
    out = tmp_path / "out" / "dose.csv"
    assert main(["tg43", "--source", "vs2000", "--along-away", str(given), "--out", str(out)]) == 0
    rows = _read(out)
    assert list(rows[0]) == ["z_cm", "y_cm", "dose_rate_cGy_per_h_per_U"]
    assert [(row["z_cm"], row["y_cm"]) for row in rows] == [
        ("0", "1"),
        ("1", "0"),
        ("-1", "0"),
        ("2.5", "-3"),
        ("0.0", "2.00"),
    ]
    source = load_source("vs2000")
    z = np.array([0, 1, -1, 2.5, 0.0])
    y = np.array([1, 0, 0, 3, 2.0])
    expected = dose_rate(source, np.hypot(z, y), np.degrees(np.arctan2(y, z)))
    got = np.array([float(row["dose_rate_cGy_per_h_per_U"]) for row in rows])
    assert np.allclose(got, expected, rtol=1e-9)
    assert got[0] == pytest.approx(1.1)


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        (None, "cannot read"),
        ("z_cm,x\n0,1\n", "missing column"),
        ("z_cm,y_cm\n0,abc\n", "line 2: y_cm: not a number"),
        ("z_cm,y_cm\n1,2\nnan,1\n", "line 3: z_cm: not a number: 'nan'"),
        ("z_cm,y_cm\n1\n", "line 2: has 1 fields, the header 2"),
        ("z_cm,y_cm\n", "no points"),
    ],
)
def test_cli_bad_input(tmp_path, capsys, text, problem):
    given = tmp_path / "points.csv"
    if text is not None:
        given.write_text(text)
    out = tmp_path / "dose.csv"
    code = main(["tg43", "--source", "vs2000", "--along-away", str(given), "--out", str(out)])
    assert code == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and problem in error and error.startswith("ribbonplan tg43")
    assert not out.exists() and list(tmp_path.iterdir()) == ([given] if text else [])


def test_cli_unknown_source(tmp_path, capsys):
    given = tmp_path / "points.csv"
    given.write_text("z_cm,y_cm\n0,1\n")
    out = tmp_path / "dose.csv"
    assert main(["tg43", "--source", "x", "--along-away", str(given), "--out", str(out)]) == 1
    assert "known: gammamed-plus-hdr, vs2000" in capsys.readouterr().err
    assert not out.exists()
