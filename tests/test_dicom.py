"""``ribbonplan dicom``: every file passes dciodvfy, and pydicom reads back the channels'
control points on the plan's centre lines, the dose grid of ``ribbonplan dose`` and structure
contours that outline the synthetic CT's implant voxels.

The CT is written at a coarse 2 mm voxel here to keep the suite fast.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import re
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pydicom
import pytest
import trimesh
from matplotlib.path import Path as Polygon
from pydicom.dataset import Dataset

from ribbonplan.channels import plan_channels
from ribbonplan.cli import main
from ribbonplan.dose.dwells import DwellPlan, read_dwell_plan, write_dwell_plan
from ribbonplan.dose.grid import plan_dose_grid
from ribbonplan.errors import InputError
from ribbonplan.evaluation.dose import candidate_dwells
from ribbonplan.exporters.dicom import DicomOptions, check_dwells, export_dicom
from ribbonplan.exporters.dicom.common import (
    CT_IMAGE_STORAGE,
    decimal_bytes,
    decimals,
    referenced,
)
from ribbonplan.exporters.dicom.ct import AIR_HU, DEFAULT_MATERIAL_HU, WATER_HU
from ribbonplan.exporters.dicom.sections import _chain, _cycles, section_loops
from ribbonplan.exporters.dicom.structures import CLOSED_PLANAR, Roi, _contours, _image_reference
from ribbonplan.exporters.stl import corner_radius
from ribbonplan.io.plan import write_plan
from ribbonplan.io.scenario import load_scenario
from ribbonplan.plans import failed_ribbon
from ribbonplan.schema import Scenario
from ribbonplan.testing import implant_fig8_plan, plan_of, steps_to_entry

VOXEL = 2.0
TRANSFER_TUBE = 1000.0
README = Path(__file__).resolve().parents[1] / "README.md"

#: dciodvfy warnings accepted (README, "ribbonplan dicom"), each with the reason.
ACCEPTED_WARNINGS = {
    # Application Setup Type has Defined Terms (other values allowed); none of them (Fletcher,
    # Manchester, ...) names a 3D printed implant.
    r"Unrecognized defined term <OTHER> for value 1 of attribute <Application Setup Type>",
    # Laterality (Type 2C) is empty: the phantom is no body part, paired or unpaired.
    r"is only permitted to be empty when actually unknown.*attribute <Laterality>",
}
#: dicom3tools 1.00~20220618 aborts on any 32-bit Pixel Data (an assertion in its pixel data
#: encoding rules); the RT Dose is then checked with the same attributes and 16-bit pixels.
PIXEL_ASSERTION = "bitsallocated <= bytesinword"


def dwell_times(problem, plan) -> DwellPlan:
    """Candidate dwells every 2.5 mm with made-up times (s): the three distal dwells of each
    ribbon's channel 0, none elsewhere (the empty-weight branch); not from the LP (too slow
    for here)."""
    dwells = candidate_dwells(problem, plan_channels(problem, plan, 0.0), 2.5, 2.5)
    times = [(1.0 + d.index) * (d.channel == 0) * (d.index < 3) for d in dwells]
    base = DwellPlan(problem.name, "vs2000", 40700.0, 7.0, tuple(dwells))
    return base.with_times(times)


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    """implant-fig8 with a 2 mm coverage grid (so a 2 mm dose grid), as a scenario file, and
    its hand-built plan: ``(path, problem, plan)``."""
    document = load_scenario("implant-fig8").scenario.model_dump(mode="json", exclude_none=True)
    document["coverage"] = {"grid": VOXEL}
    path = tmp_path_factory.mktemp("coarse") / "implant-fig8.json"
    path.write_text(Scenario.model_validate(document).model_dump_json(exclude_none=True))
    problem = load_scenario(path)
    return path, problem, implant_fig8_plan(problem)


@pytest.fixture(scope="module")
def study(coarse, tmp_path_factory):
    """``ribbonplan dicom`` of ``coarse`` with dwells and a transfer tube, at a 2 mm voxel:
    the folder, the plan's channels, the dwell plan as read from its file, the problem and
    the datasets read back by pydicom."""
    scenario, problem, plan = coarse
    folder = tmp_path_factory.mktemp("dicom")
    write_plan(plan, folder / "plan.json")
    write_dwell_plan(dwell_times(problem, plan), folder / "dwells.json")
    dwells = read_dwell_plan(folder / "dwells.json")
    out = folder / "out"
    code = main(
        [
            "dicom",
            str(scenario),
            str(folder / "plan.json"),
            "--out",
            str(out),
            "--dwells",
            str(folder / "dwells.json"),
            "--voxel",
            str(VOXEL),
            "--transfer-tube",
            str(TRANSFER_TUBE),
        ]
    )
    assert code == 0
    channels = plan_channels(problem, plan, corner_radius(problem.scenario.printing.lumen))
    ct = sorted(
        (pydicom.dcmread(p) for p in (out / "ct").iterdir()), key=lambda d: d.InstanceNumber
    )
    read = {name: pydicom.dcmread(out / f"{name}.dcm") for name in ("rtstruct", "rtplan", "rtdose")}
    return {
        "out": out,
        "channels": channels,
        "dwells": dwells,
        "problem": problem,
        "ct": ct,
        **read,
    }


def dciodvfy(path: Path) -> list[str]:
    """The Error and Warning lines dciodvfy gives for ``path``; a file whose 32-bit pixels
    make dciodvfy abort is checked with 16-bit pixels instead (:data:`PIXEL_ASSERTION`)."""
    tool = shutil.which("dciodvfy")
    if tool is None:
        if os.environ.get("CI"):
            pytest.fail("dciodvfy is missing (Debian package dicom3tools, installed by .ci/run)")
        pytest.skip("dciodvfy is not installed (apt-get install dicom3tools)")
    result = subprocess.run([tool, str(path)], capture_output=True, text=True, check=False)
    output = result.stdout + result.stderr
    if PIXEL_ASSERTION in output:
        output = dciodvfy_16_bit(tool, path)
    return [line for line in output.splitlines() if line.startswith(("Error", "Warning"))]


def dciodvfy_16_bit(tool: str, path: Path) -> str:
    """dciodvfy's output for ``path`` with its 32-bit pixels reduced to their top 16 bits."""
    ds = pydicom.dcmread(path)
    assert ds.BitsAllocated == 32
    ds.BitsAllocated, ds.BitsStored, ds.HighBit = 16, 16, 15
    ds.PixelData = (np.frombuffer(ds.PixelData, "<u4") >> 16).astype("<u2").tobytes()
    copy = path.with_name(f"16bit-{path.name}")
    ds.save_as(copy, enforce_file_format=True)
    try:
        result = subprocess.run([tool, str(copy)], capture_output=True, text=True, check=False)
    finally:
        copy.unlink()
    assert PIXEL_ASSERTION not in result.stdout + result.stderr
    return result.stdout + result.stderr


def unaccepted(lines: list[str]) -> list[str]:
    return [
        line
        for line in lines
        if line.startswith("Error") or not any(re.search(w, line) for w in ACCEPTED_WARNINGS)
    ]


def test_every_file_passes_dciodvfy(study):
    files = sorted(study["out"].rglob("*.dcm"))
    assert len(files) == len(study["ct"]) + 3
    problems = {path.name: unaccepted(dciodvfy(path)) for path in files}
    assert {name: lines for name, lines in problems.items() if lines} == {}


def test_one_study_one_frame_of_reference_a_series_per_object(study):
    objects = [*study["ct"], study["rtstruct"], study["rtplan"], study["rtdose"]]
    assert {ds.StudyInstanceUID for ds in objects} == {study["ct"][0].StudyInstanceUID}
    assert {ds.FrameOfReferenceUID for ds in objects} == {study["ct"][0].FrameOfReferenceUID}
    assert len({ds.SeriesInstanceUID for ds in study["ct"]}) == 1
    assert len({ds.SeriesInstanceUID for ds in objects}) == 4
    assert len({ds.SOPInstanceUID for ds in objects}) == len(objects)
    assert all(ds.file_meta.MediaStorageSOPInstanceUID == ds.SOPInstanceUID for ds in objects)
    assert [ds.InstanceNumber for ds in study["ct"]] == list(range(1, len(study["ct"]) + 1))
    heights = [float(ds.ImagePositionPatient[2]) for ds in study["ct"]]
    assert heights == sorted(heights) and [float(ds.SliceLocation) for ds in study["ct"]] == heights
    assert {str(ds.PatientName) for ds in objects} == {"ribbonplan^phantom"}
    assert {ds.PatientID for ds in objects} == {"ribbonplan phantom"}
    assert {ds.PatientBirthDate for ds in objects} == {""}
    assert {ds.Manufacturer for ds in objects} == {"ribbonplan"}
    assert all(ds.SoftwareVersions and len(ds.StudyDate) == 8 for ds in objects)
    plan_uid = study["rtplan"].SOPInstanceUID
    assert study["rtdose"].ReferencedRTPlanSequence[0].ReferencedSOPInstanceUID == plan_uid
    structures_uid = study["rtstruct"].SOPInstanceUID
    assert study["rtplan"].ReferencedStructureSetSequence[0].ReferencedSOPInstanceUID == (
        structures_uid
    )


def lps_to_ras(values) -> np.ndarray:
    return np.asarray(values, dtype=float).reshape(-1, 3) * [-1.0, -1.0, 1.0]


def distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(n,) distance (mm) from each point (n, 3) to the polyline (M, 3)."""
    start, delta = line[:-1], np.diff(line, axis=0)
    offsets = points[:, None] - start[None]
    fraction = np.einsum("nmk,mk->nm", offsets, delta) / np.einsum("mk,mk->m", delta, delta)
    fraction = np.clip(fraction, 0.0, 1.0)
    return np.linalg.norm(offsets - fraction[..., None] * delta[None], axis=2).min(axis=1)


def test_channels_control_points_lengths_and_dwells(study):
    rtplan, channels, dwells = study["rtplan"], study["channels"], study["dwells"]
    assert rtplan.RTPlanGeometry == "PATIENT" and len(rtplan.ApplicationSetupSequence) == 1
    assert rtplan.TreatmentMachineSequence[0].TreatmentMachineName == "HDR afterloader"
    setup = rtplan.ApplicationSetupSequence[0]
    source = rtplan.SourceSequence[0]
    assert source.SourceModelID == "vs2000" and float(source.ReferenceAirKermaRate) == 40700.0
    assert source.SourceIsotopeName == "Ir-192"
    assert source.SourceManufacturer == "Varian Medical Systems"
    assert float(source.SourceIsotopeHalfLife) == 73.83
    rois = {r.ROIName: int(r.ROINumber) for r in study["rtstruct"].StructureSetROISequence}
    items = {int(item.ChannelNumber): item for item in setup.ChannelSequence}
    assert sorted(items) == [c.number for c in channels]
    for channel in channels:
        item = items[channel.number]
        mine = [
            d for d in dwells.dwells if (d.ribbon, d.channel) == (channel.ribbon, channel.index)
        ]
        check_channel_geometry(item, channel, mine, rois[channel.title])
        position = lps_to_ras([p.ControlPoint3DPosition for p in item.BrachyControlPointSequence])
        check_channel_dwells(item, position, mine)


def check_channel_geometry(item, channel, dwells, roi: int) -> None:
    """The channel's lengths, applicator and ROI, and its control points: a pair at every
    dwell position of the file and nowhere else, distal first, relative positions from the
    first, the source's axis towards the tip."""
    first = 2.5  # the test's dwell plan starts 2.5 mm from each tip
    inner = channel.inner_length(TRANSFER_TUBE)
    assert float(item.ChannelInnerLength) == pytest.approx(inner, abs=1e-4)
    assert float(item.ChannelEffectiveLength) == pytest.approx(inner - first, abs=1e-3)
    assert float(item.ChannelLength) == float(item.ChannelEffectiveLength)
    assert float(item.SourceApplicatorTipLength) == pytest.approx(first, abs=1e-3)
    assert float(item.TransferTubeLength) == TRANSFER_TUBE
    assert int(item.SourceApplicatorNumber) == channel.number
    assert item.SourceApplicatorID == f"ch{channel.number:02d}"
    assert item.SourceApplicatorType == "FLEXIBLE"
    assert item.AfterloaderChannelID == str(channel.number)
    assert int(item.ReferencedROINumber) == int(item.ApplicatorShapeReferencedROINumber) == roi
    assert float(item.SourceApplicatorStepSize) == pytest.approx(2.5, abs=1e-3)
    points = item.BrachyControlPointSequence
    assert int(item.NumberOfControlPoints) == len(points) == 2 * len(dwells)
    position = lps_to_ras([p.ControlPoint3DPosition for p in points])
    expected = np.array([d.position for d in dwells])
    assert np.allclose(position[0::2], expected, atol=1e-3)
    assert np.allclose(position[1::2], expected, atol=1e-3)
    relative = np.array([float(p.ControlPointRelativePosition) for p in points])
    assert relative[0] == 0.0 and np.allclose(relative[0::2], 2.5 * np.arange(len(dwells)))
    orientation = lps_to_ras([p.ControlPointOrientation for p in points])
    assert np.allclose(orientation[0::2], [d.direction for d in dwells], atol=1e-6)


def check_channel_dwells(item, position: np.ndarray, dwells) -> None:
    """The channel's dwells are control-point pairs at their positions, the cumulative time
    weights growing by each dwell's time (s); no weights for a channel without time."""
    total = sum(d.time for d in dwells)
    assert float(item.ChannelTotalTime) == pytest.approx(total, abs=1e-6)
    points = item.BrachyControlPointSequence
    if total == 0:
        assert all(p.CumulativeTimeWeight is None for p in points)
        return
    weights = np.array([float(p.CumulativeTimeWeight) for p in points])
    assert (
        float(item.FinalCumulativeTimeWeight) == pytest.approx(weights[-1]) == pytest.approx(total)
    )
    assert np.allclose(position[0::2], position[1::2])  # arrival and departure
    stay = weights[1::2] - weights[0::2]
    for dwell in dwells:
        at = np.flatnonzero(np.linalg.norm(position[0::2] - dwell.position, axis=1) < 1e-3)
        assert len(at) == 1 and stay[at[0]] == pytest.approx(dwell.time, abs=1e-6)
    assert stay.sum() == pytest.approx(total)


def test_rt_dose_is_the_dose_grid(study):
    grid = plan_dose_grid(study["problem"], study["dwells"])
    ds = study["rtdose"]
    assert ds.DoseUnits == "GY" and ds.DoseSummationType == "PLAN"
    dose = ds.pixel_array.astype(float) * float(ds.DoseGridScaling)  # (nz, ny, nx), LPS
    read = dose.transpose(2, 1, 0)[::-1, ::-1, :]
    assert read.shape == grid.dose.shape
    assert np.max(np.abs(read - grid.dose)) <= 1e-8 * grid.dose.max()
    corner = lps_to_ras(ds.ImagePositionPatient)[0]
    assert np.allclose(corner, [grid.axes[0][-1], grid.axes[1][-1], grid.axes[2][0]], atol=1e-4)
    offsets = np.array([float(v) for v in ds.GridFrameOffsetVector])
    assert np.allclose(grid.axes[2][0] + offsets, grid.axes[2], atol=1e-4)
    assert [float(v) for v in ds.PixelSpacing] == [grid.spacing, grid.spacing]


def ct_volume(images) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The CT read back: (nx, ny, nz) HU along scenario x, y, z and the three axes (mm)."""
    hu = np.stack(
        [d.pixel_array * float(d.RescaleSlope) + float(d.RescaleIntercept) for d in images]
    )
    hu = hu.transpose(2, 1, 0)[::-1, ::-1, :]  # (nz, rows, cols) LPS -> (x, y, z) RAS
    corner = lps_to_ras(images[0].ImagePositionPatient)[0]
    step = float(images[0].PixelSpacing[0])
    x = corner[0] - step * np.arange(hu.shape[0])[::-1]
    y = corner[1] - step * np.arange(hu.shape[1])[::-1]
    z = np.array([lps_to_ras(d.ImagePositionPatient)[0, 2] for d in images])
    return hu, x, y, z


def roi_contours(rtstruct, name_filter) -> dict[int, list[np.ndarray]]:
    """Contours (n, 3) RAS mm by slice height index (rounded z / VOXEL) of the ROIs whose
    names pass ``name_filter``."""
    numbers = {r.ROINumber for r in rtstruct.StructureSetROISequence if name_filter(r.ROIName)}
    found: dict[int, list[np.ndarray]] = {}
    for roi in rtstruct.ROIContourSequence:
        if roi.ReferencedROINumber in numbers:
            for contour in roi.ContourSequence:
                points = lps_to_ras(contour.ContourData)
                assert contour.ContourGeometricType == "CLOSED_PLANAR"
                found.setdefault(round(points[0, 2] / VOXEL), []).append(points)
    return found


def test_ct_and_contours_outline_the_implant_voxels(study):
    hu, x, y, z = ct_volume(study["ct"])
    assert set(np.unique(hu)) == {AIR_HU, WATER_HU, DEFAULT_MATERIAL_HU}
    implant = hu != WATER_HU
    rtstruct = study["rtstruct"]
    names = [r.ROIName for r in rtstruct.StructureSetROISequence]
    assert names[:4] == ["implant", "tumour 1", "tumour 2", "tumour 3"]
    assert names[4:] == [c.title for c in study["channels"]]
    for kind, selected in (
        ("implant", lambda n: n == "implant"),
        ("lumen", lambda n: n.startswith("ch")),
    ):
        contours = roi_contours(rtstruct, selected)
        voxels = (hu == DEFAULT_MATERIAL_HU) if kind == "implant" else (hu == AIR_HU)
        for k in range(len(z)):
            level = round(z[k] / VOXEL)
            loops = contours.get(level, [])
            centres = np.stack(np.meshgrid(x, y, indexing="ij"), -1)[voxels[:, :, k]]
            inside = np.zeros(len(centres), dtype=bool)
            for loop in loops:
                assert np.allclose(loop[:, 2], z[k])
                inside |= Polygon(loop[:, :2]).contains_points(centres)
                i = np.clip(np.round((loop[:, 0] - x[0]) / VOXEL).astype(int), 0, len(x) - 1)
                j = np.clip(np.round((loop[:, 1] - y[0]) / VOXEL).astype(int), 0, len(y) - 1)
                near = np.zeros(len(loop), dtype=bool)
                for di in (-1, 0, 1):
                    for dj in (-1, 0, 1):
                        near |= implant[
                            np.clip(i + di, 0, len(x) - 1), np.clip(j + dj, 0, len(y) - 1), k
                        ]
                assert near.all(), f"{kind} contour at z {z[k]} strays from the implant voxels"
            assert inside.all(), f"{kind} voxels at z {z[k]} outside every contour"


def small_problem(tmp_path):
    """no-obstacle with an obstacle and an organ at risk, and its straight plan."""
    base = load_scenario("no-obstacle")
    document = base.scenario.model_dump(mode="json", exclude_none=True)
    document["obstacles"] = [{"sphere": {"center": [15, 0, 50], "radius": 5}}]
    document["organs"] = [
        {"name": "rectum", "shape": {"sphere": {"center": [0, 0, -12], "radius": 8}}}
    ]
    path = tmp_path / "small.yaml"
    path.write_text(Scenario.model_validate(document).model_dump_json(exclude_none=True))
    problem = load_scenario(path)
    plan = plan_of(problem, [steps_to_entry(problem, spec) for spec in problem.ribbons])
    return problem, plan


def test_the_rt_dose_grid_encloses_every_tumour_and_organ_contour(study):
    ds, rtstruct = study["rtdose"], study["rtstruct"]
    corner = np.asarray(ds.ImagePositionPatient, dtype=float)
    spacing = float(ds.PixelSpacing[0])
    offsets = np.array([float(v) for v in ds.GridFrameOffsetVector])
    low = corner + np.array([0.0, 0.0, offsets.min()])
    high = corner + np.array([spacing * (ds.Columns - 1), spacing * (ds.Rows - 1), offsets.max()])
    kinds = {
        int(o.ReferencedROINumber): o.RTROIInterpretedType
        for o in rtstruct.RTROIObservationsSequence
    }
    for item in rtstruct.ROIContourSequence:
        if kinds[int(item.ReferencedROINumber)] not in ("CTV", "OAR"):
            continue
        for contour in item.ContourSequence:
            points = np.asarray(contour.ContourData, dtype=float).reshape(-1, 3)
            assert np.all(points >= low - 1e-6) and np.all(points <= high + 1e-6)


def test_the_source_reference_is_the_calibration_never_the_export(coarse, tmp_path):
    from ribbonplan.dose.decay import calibration

    _, problem, plan = coarse
    calibrated = calibration(45000.0, "2026-11-20T08:30", "2026-12-05", 73.83)
    dwells = dataclasses.replace(
        dwell_times(problem, plan),
        air_kerma_strength=calibrated.treatment_air_kerma,
        calibration=calibrated,
        treatment_date="2026-12-05",
    )
    export_dicom(problem, plan, tmp_path / "a", dwells=dwells, options=DicomOptions(voxel=VOXEL))
    source = pydicom.dcmread(tmp_path / "a" / "rtplan.dcm").SourceSequence[0]
    assert float(source.ReferenceAirKermaRate) == 45000.0
    assert (source.SourceStrengthReferenceDate, source.SourceStrengthReferenceTime) == (
        "20261120",
        "083000",
    )
    plain = dataclasses.replace(dwell_times(problem, plan), treatment_date="2026-12-01")
    export_dicom(problem, plan, tmp_path / "b", dwells=plain, options=DicomOptions(voxel=VOXEL))
    source = pydicom.dcmread(tmp_path / "b" / "rtplan.dcm").SourceSequence[0]
    assert (source.SourceStrengthReferenceDate, source.SourceStrengthReferenceTime) == (
        "20261201",
        "000000",
    )


def test_without_dwells_no_dose_and_no_weights(tmp_path):
    problem, plan = small_problem(tmp_path)
    options = DicomOptions(voxel=1 / 0.6, air_kerma=40700.123456789)  # DS of 16 characters
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "rtdose.dcm").write_bytes(b"an earlier run's dose")
    report = export_dicom(problem, plan, tmp_path / "out", options=options)
    assert not report.dose and not (tmp_path / "out" / "rtdose.dcm").exists()  # not left stale
    rtstruct = pydicom.dcmread(tmp_path / "out" / "rtstruct.dcm")
    rois = {
        r.ROIName: o.RTROIInterpretedType
        for r, o in zip(
            rtstruct.StructureSetROISequence, rtstruct.RTROIObservationsSequence, strict=True
        )
    }
    assert rois == {
        "implant": "BRACHY_SRC_APP",
        "rectum": "OAR",
        "obstacle 1": "AVOIDANCE",
        "ch01 (r1[0])": "BRACHY_CHANNEL",
        "ch02 (r1[1])": "BRACHY_CHANNEL",
        "ch03 (r1[2])": "BRACHY_CHANNEL",
    }
    rtplan = pydicom.dcmread(tmp_path / "out" / "rtplan.dcm")
    for item in rtplan.ApplicationSetupSequence[0].ChannelSequence:
        assert float(item.ChannelTotalTime) == 0 and "FinalCumulativeTimeWeight" not in item
        assert item.TransferTubeNumber is None
        assert all(p.CumulativeTimeWeight is None for p in item.BrachyControlPointSequence)
        # the step grid of ribbonplan dose from the source's tip offset (vs2000: 4.5 mm)
        assert float(item.SourceApplicatorTipLength) == 4.5
        relative = [float(p.ControlPointRelativePosition) for p in item.BrachyControlPointSequence]
        assert relative[0::2] == pytest.approx(2.5 * np.arange(len(relative) // 2))
    for name in ("rtstruct.dcm", "rtplan.dcm", "ct/ct_0001.dcm"):
        assert unaccepted(dciodvfy(tmp_path / "out" / name)) == []


def run_cli(args: list[str]) -> tuple[int, str]:
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        code = main(args)
    return code, stderr.getvalue()


def test_a_dwell_file_with_a_repeated_dwell_is_refused(study, tmp_path):
    dwells = study["dwells"]
    path = tmp_path / "dwells.json"
    write_dwell_plan(dwells, path)
    document = json.loads(path.read_text())
    document["dwells"].append(dict(document["dwells"][5]))  # its time would count twice
    path.write_text(json.dumps(document))
    with pytest.raises(InputError, match=r"dwells\[\d+\]: repeats ribbon '.*', channel \d+"):
        read_dwell_plan(path)


def test_dwells_of_another_plan_or_scenario_are_refused(study, tmp_path):
    problem, channels, dwells = study["problem"], study["channels"], study["dwells"]
    moved = list(dwells.dwells)
    moved[0] = dataclasses.replace(moved[0], position=tuple(np.add(moved[0].position, [0, 0, 1])))
    fewer = tuple(d for d in dwells.dwells if d.ribbon != "t2a")
    turned = list(dwells.dwells)
    turned[3] = dataclasses.replace(turned[3], direction=tuple(-np.asarray(turned[3].direction)))
    for bad, message in (
        (dataclasses.replace(dwells, dwells=tuple(turned)), "points 180.0 degrees off its"),
        (dataclasses.replace(dwells, scenario="two-walls"), "is for scenario 'two-walls'"),
        (dataclasses.replace(dwells, dwells=fewer), "has dwells in 30 channels, the plan has 36"),
        (dataclasses.replace(dwells, dwells=tuple(moved)), "mm off the channel's centre line"),
    ):
        with pytest.raises(InputError, match=r"^dwells: ") as error:
            check_dwells(problem, channels, bad)
        assert message in str(error.value)
    # on the command line: one line naming --dwells, exit 1, nothing written
    write_dwell_plan(dataclasses.replace(dwells, dwells=fewer), tmp_path / "fewer.json")
    args = ["dicom", "implant-fig8", str(study["out"].parent / "plan.json")]
    args += ["--out", str(tmp_path / "out"), "--dwells", str(tmp_path / "fewer.json")]
    code, err = run_cli(args)
    assert code == 1 and err.count("\n") == 1 and "--dwells" in err, err
    code, err = run_cli([*args, "--source", "vs2000"])
    assert code == 1 and "--source" in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()


def test_bad_options_and_invalid_plans_write_nothing(fig8, study, tmp_path):
    problem, plan = fig8
    for options, option in (
        (DicomOptions(voxel=0.0), "voxel"),
        (DicomOptions(voxel=0.01), "voxel"),  # too many voxels
        (DicomOptions(voxel=1e-300), "voxel"),  # so many that int64 overflowed (a traceback)
        (DicomOptions(voxel=5e-324), "voxel"),  # the box's size in voxels is inf
        (DicomOptions(material_hu=5000), "material_hu"),
        (DicomOptions(transfer_tube=-1.0), "transfer_tube"),
        (DicomOptions(lumen=50.0), "lumen"),
        (DicomOptions(air_kerma=-1.0), "air_kerma"),  # library callers are checked too
        (DicomOptions(source="nope"), "source"),
    ):
        with pytest.raises(InputError, match=rf"^{option}: "):  # its parameter
            export_dicom(problem, plan, tmp_path / "out", options=options)
    plan_file = str(study["out"].parent / "plan.json")
    code, err = run_cli(
        ["dicom", "implant-fig8", plan_file, "--out", str(tmp_path / "out"), "--air-kerma", "nan"]
    )
    assert code == 1 and "--air-kerma" in err and err.count("\n") == 1, err
    for voxel in ("1e-300", "5e-324"):
        out = ["--out", str(tmp_path / "out"), "--voxel", voxel]
        with warnings.catch_warnings():  # numpy once warned of the overflow, a second line
            warnings.simplefilter("error")
            code, err = run_cli(["dicom", "implant-fig8", plan_file, *out])
        assert code == 1 and err.count("\n") == 1 and "inf voxels" in err, err
    code, err = run_cli(["dicom", "two-walls", plan_file, "--out", str(tmp_path / "out")])
    assert code == 1 and "scenario" in err  # another scenario's plan is bad input (issue 18)
    assert not (tmp_path / "out").exists()


def test_readme_documents_every_option():
    text = README.read_text(encoding="utf-8")
    section = text[text.index("### `ribbonplan dicom") :]
    section = section[: section.index("\n### ", 5)]
    options = ["--out", "--dwells", "--patient-id", "--patient-name", "--voxel", "--material-hu"]
    options += ["--transfer-tube", "--lumen", "--source", "--air-kerma", "--channels"]
    for option in options:
        assert f"`{option}" in section, option
    assert "Loading into 3D Slicer" in text


def test_partial_plan_writes_the_solved_ribbons_and_exits_4(tmp_path):
    problem = load_scenario("multi-ribbon")
    plan = plan_of(problem, [steps_to_entry(problem, spec) for spec in problem.ribbons])
    ribbons = (failed_ribbon(problem.ribbons[0], "test"), *plan.ribbons[1:])
    write_plan(dataclasses.replace(plan, ribbons=ribbons), tmp_path / "plan.json")
    out = tmp_path / "out"
    code, _ = run_cli(
        ["dicom", "multi-ribbon", str(tmp_path / "plan.json"), "--out", str(out), "--voxel", "4"]
    )
    assert code == 4
    channels = pydicom.dcmread(out / "rtplan.dcm").ApplicationSetupSequence[0].ChannelSequence
    assert [int(c.ChannelNumber) for c in channels] == list(range(1, 7))


def test_sections_of_a_box_are_its_rectangle_and_a_touching_slice_has_none():
    box = trimesh.creation.box(extents=[4.0, 6.0, 8.0])  # z from -4 to 4
    heights = np.array([-6.0, -4.0, -1.0, 0.0, 3.5, 4.0])
    loops = section_loops(box, heights)
    assert [k for k, _ in loops] == [2, 3, 4]  # -4 and 4 only touch the bottom and top faces
    for _, xy in loops:
        assert len(xy) == 4  # the corners: the triangles' collinear cut points are dropped
        assert np.allclose(np.sort(np.abs(xy), axis=0), [[2, 3]] * 4)


def test_the_vectorised_loops_are_the_loops_the_walk_finds():
    rng = np.random.default_rng(7)
    for count in (3, 10, 200):
        nodes = rng.permutation(count + 5)[:count]  # five nodes without edges
        cuts = np.sort(rng.choice(np.arange(1, count), size=count // 4, replace=False))
        cycles = [c for c in np.split(nodes, cuts) if len(c) >= 2]
        edges = np.concatenate([np.column_stack([c, np.roll(c, -1)]) for c in cycles])
        ends = edges[rng.permutation(len(edges))]
        ends = np.where(rng.random((len(ends), 1)) < 0.5, ends, ends[:, ::-1])
        order, lengths = _cycles(ends, count + 5)
        walked = _chain(ends, count + 5)
        assert np.array_equal(order, np.concatenate(walked))
        assert lengths.tolist() == [len(loop) for loop in walked]
    assert _cycles(np.array([[0, 1], [1, 2]]), 3) is None  # a path, not a cycle


def test_decimal_bytes_are_the_ds_strings_of_the_rounded_values():
    values = np.array([[-12.34567, 0.00004, 100.0], [-0.0, 1e-4, 2.5e9 + 0.12345]])
    text = decimal_bytes("ContourData", values)
    expected = [str(pydicom.valuerep.DS(v)) for v in decimals(values)]
    assert text.decode().rstrip().split("\\") == expected
    assert len(text) % 2 == 0 and max(len(v) for v in expected) <= 16
    with pytest.raises(ValueError, match="ContourData"):
        decimal_bytes("ContourData", [1.0, np.nan])


def encoded(item: Dataset) -> bytes:
    """``item`` as pydicom writes it in Implicit VR Little Endian."""
    buffer = pydicom.filebase.DicomBytesIO()
    buffer.is_little_endian, buffer.is_implicit_VR = True, True
    pydicom.filewriter.write_dataset(buffer, item)
    return buffer.getvalue()


def test_contours_encoded_at_once_are_the_bytes_pydicom_writes():
    """The structure set's contours, encoded as bytes, equal pydicom's own encoding of the
    same contours built as datasets, and read back as them."""
    mesh = trimesh.creation.box((10.0, 8.0, 6.0))
    heights = np.array([-2.0, 0.0, 2.5])
    uids = ["1.2.3.4", "1.2.3.45", "1.2.3.456"]
    roi = Roi(number=3, name="implant", kind="BRACHY_SRC_APP", mesh=mesh)
    item, count = _contours(roi, [_image_reference(uid) for uid in uids], heights)
    expected = Dataset()
    expected.ROIDisplayColor, expected.ReferencedROINumber = [200, 200, 200], 3
    contours = []
    for k, xy in section_loops(mesh, heights):
        contour = Dataset()
        contour.ContourImageSequence = [referenced(CT_IMAGE_STORAGE, uids[k])]
        contour.ContourGeometricType = "CLOSED_PLANAR"
        contour.NumberOfContourPoints = len(xy)
        contour.ContourNumber = len(contours) + 1
        contour.ContourData = decimals(np.column_stack([-xy, np.full(len(xy), heights[k])]))
        contours.append(contour)
    expected.ContourSequence = contours
    assert count == len(contours) == 3
    assert encoded(item) == encoded(expected)
    assert item.get_item(0x30060040).is_raw  # written as our bytes, not re-encoded
    assert CLOSED_PLANAR.endswith(b"CLOSED_PLANAR ")
    back = item.ContourSequence  # the raw sequence parsed
    assert [c.ContourData for c in back] == [c.ContourData for c in contours]
    assert back[2].ContourImageSequence[0].ReferencedSOPInstanceUID == uids[2]


def test_an_organ_named_as_another_structure_of_the_study_is_refused(tmp_path):
    problem, plan = small_problem(tmp_path)
    text = Path(problem.source).read_text().replace('"rectum"', '"Obstacle  1"')
    renamed = tmp_path / "renamed.yaml"
    renamed.write_text(text)
    with pytest.raises(InputError, match=r"^organs\[0\]\.name: 'Obstacle  1' is also the ROI"):
        export_dicom(load_scenario(renamed), plan, tmp_path / "out", options=DicomOptions(voxel=2))
    assert not (tmp_path / "out").exists()
