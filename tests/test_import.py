"""``ribbonplan import``: a study we export comes back (volumes within 2 %, positions within
0.5 mm); a CT written by pydicom with an RT Structure Set written by rt-utils (another
program's contours, from masks by OpenCV) imports within 2 % (implant) and 5 % (tumour,
organ) of the true volumes; every bad input is one line, exit 1, nothing written."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pydicom
import pytest
import trimesh
import yaml
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.uid import ExplicitVRLittleEndian, generate_uid

from ribbonplan.cli import main
from ribbonplan.exporters.dicom import DicomOptions, export_dicom
from ribbonplan.geometry.shapes import build_shape
from ribbonplan.io import dicom_study
from ribbonplan.io.dicom_study import self_intersects
from ribbonplan.io.scenario import load_scenario
from ribbonplan.schema import Scenario
from ribbonplan.testing import implant_fig8_plan

from .test_design import check_design_folder

CT_STORAGE = "1.2.840.10008.5.1.4.1.1.2"


def run_import(folder: Path, out: Path, *rois: str) -> tuple[int, str]:
    """``ribbonplan import``: (exit code, stderr)."""
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors), contextlib.redirect_stdout(io.StringIO()):
        code = main(["import", str(folder), "--out", str(out), *rois])
    return code, errors.getvalue()


def meshes(folder: Path, name: str) -> dict[str, trimesh.Trimesh]:
    """The STL files of the scenario ``name`` by stem (``implant``, ...: without the
    ``<name>-`` of their file names), each checked watertight."""
    files = sorted(folder.glob(f"{name}-*.stl"))
    found = {p.stem.removeprefix(f"{name}-"): trimesh.load(p) for p in files}
    assert all(m.is_watertight and m.volume > 0 for m in found.values())
    return found


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """implant-fig8 with an organ, exported by ``export_dicom`` (1 mm voxels): (folder,
    problem)."""
    base = load_scenario("implant-fig8")
    document = base.scenario.model_dump(mode="json", exclude_none=True)
    document["organs"] = [
        {"name": "rectum", "shape": {"sphere": {"center": [0, 0, -12], "radius": 8}}}
    ]
    folder = tmp_path_factory.mktemp("exported")
    path = folder / "small.yaml"
    path.write_text(Scenario.model_validate(document).model_dump_json(exclude_none=True))
    problem = load_scenario(path)
    plan = implant_fig8_plan(problem)
    export_dicom(problem, plan, folder / "study", options=DicomOptions(voxel=1.0))
    return folder / "study", problem


def test_an_exported_study_comes_back(exported, tmp_path):
    study, problem = exported
    code, errors = run_import(
        study, tmp_path, "--implant", "implant", "--tumour", "tumour 1", "--organ", "rectum:7.5"
    )
    assert code == 0, errors
    scenario = load_scenario(tmp_path / "study.yaml")
    assert scenario.scenario.organs[0].d2cc == 7.5 and not scenario.ribbons
    got = meshes(tmp_path, "study")
    truth = {
        "implant": problem.implant.mesh,
        "tumour-1": problem.tumors[0].mesh,
        "organ-1-rectum": build_shape(problem.scenario.organs[0].shape, "o", Path(".")).mesh,
    }
    for name, mesh in truth.items():
        assert got[name].volume == pytest.approx(mesh.volume, rel=0.02), name
        assert np.linalg.norm(got[name].center_mass - mesh.center_mass) < 0.5, name


def test_two_studies_imported_into_one_folder_keep_their_own_meshes(exported, tmp_path):
    study, problem = exported
    imports = {"whole": ("implant", "--tumour", "tumour 1"), "small": ("tumour 1",)}
    for name, (implant, *rois) in imports.items():
        code, errors = run_import(study, tmp_path, "--implant", implant, *rois, "--name", name)
        assert code == 0, errors
    whole, small = load_scenario(tmp_path / "whole.yaml"), load_scenario(tmp_path / "small.yaml")
    assert set(meshes(tmp_path, "whole")) == {"implant", "tumour-1"}
    assert set(meshes(tmp_path, "small")) == {"implant"}
    assert whole.implant.mesh.volume == pytest.approx(problem.implant.mesh.volume, rel=0.02)
    assert small.implant.mesh.volume == pytest.approx(problem.tumors[0].mesh.volume, rel=0.05)


def test_a_name_with_a_path_in_it_stays_in_the_output_folder(exported, tmp_path):
    study, _ = exported
    out = tmp_path / "deep" / "out"
    code, errors = run_import(study, out, "--implant", "implant", "--name", "../../escape")
    assert code == 0, errors
    assert sorted(p.name for p in out.iterdir()) == [
        "_._.._escape-implant.stl",
        "_._.._escape.yaml",
    ]
    assert not list(tmp_path.glob("**/escape*"))
    assert load_scenario(out / "_._.._escape.yaml").name == "../../escape"


@pytest.mark.parametrize(
    "name, problem",
    [("", "must not be empty"), ("a\x1bb", "has the control or unprintable character")],
)
def test_an_unusable_name_is_one_line(exported, tmp_path, name, problem):
    study, _ = exported
    code, errors = run_import(study, tmp_path / "out", "--implant", "implant", "--name", name)
    assert code == 1 and errors.count("\n") == 1, errors
    assert errors.startswith(f"ribbonplan import: error: --name: {problem}")
    assert not (tmp_path / "out").exists()


def write_ct(folder: Path, origin, spacing, shape, **change) -> list[Path]:
    """An axial CT series (pydicom, zero pixels, slices written top first) of ``shape`` (nx,
    ny, nz) voxels at ``spacing`` (mm) from ``origin`` (LPS, mm); ``change`` sets attributes
    of every slice. Its paths."""
    folder.mkdir(parents=True)
    study, series, frame = generate_uid(), generate_uid(), generate_uid()
    paths = []
    for n, k in enumerate(reversed(range(shape[2]))):
        ds = Dataset()
        ds.file_meta = FileMetaDataset()
        ds.file_meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds.file_meta.MediaStorageSOPClassUID = ds.SOPClassUID = CT_STORAGE
        ds.file_meta.MediaStorageSOPInstanceUID = ds.SOPInstanceUID = generate_uid()
        ds.Modality, ds.PatientName, ds.PatientID = "CT", "Phantom^Box", "P1"
        ds.StudyInstanceUID, ds.SeriesInstanceUID, ds.FrameOfReferenceUID = study, series, frame
        ds.StudyDate, ds.StudyTime, ds.StudyID, ds.InstanceNumber = "20261223", "120000", "1", n + 1
        ds.ImagePositionPatient = [origin[0], origin[1], origin[2] + k * spacing[2]]
        ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
        ds.PixelSpacing, ds.SliceThickness = [spacing[1], spacing[0]], spacing[2]
        ds.Rows, ds.Columns, ds.SamplesPerPixel = shape[1], shape[0], 1
        ds.PhotometricInterpretation, ds.PixelRepresentation = "MONOCHROME2", 1
        ds.BitsAllocated = ds.BitsStored = 16
        ds.HighBit, ds.RescaleIntercept, ds.RescaleSlope = 15, -1000, 1
        ds.PixelData = np.zeros(shape[:2], np.int16).tobytes()
        for key, value in change.items():
            setattr(ds, key, value)
        paths.append(folder / f"slice{n:03d}.dcm")
        ds.save_as(paths[-1], enforce_file_format=True)
    return paths


ORIGIN, SPACING, SHAPE = np.array([-30.0, -30.0, -5.0]), np.array([0.25, 0.25, 1.0]), (241, 241, 41)
#: The shapes in LPS (mm): a box whose faces lie halfway between voxel centres, a sphere, an
#: ellipsoid; their true volumes (mm^3).
TRUE_VOLUMES = {
    "implant": 41 * 41 * 31,
    "tumour-1": 4 / 3 * np.pi * 8**3,
    "organ-1-rectum": 4 / 3 * np.pi * 10 * 8 * 8,
}


def masks() -> dict[str, np.ndarray]:
    """rt-utils' masks (rows = y, columns = x, slices by z) of the three shapes."""
    x, y, z = (ORIGIN[i] + SPACING[i] * np.arange(SHAPE[i]) for i in range(3))
    y, x, z = np.meshgrid(y, x, z, indexing="ij")
    return {
        "Applicator": (np.abs(x) <= 20.5) & (np.abs(y) <= 20.5) & (z >= -0.5) & (z <= 30.5),
        "HR-CTV": (x - 5) ** 2 + (y + 3) ** 2 + (z - 15) ** 2 <= 8**2,
        "Rectum": ((x + 10) / 10) ** 2 + ((y - 8) / 8) ** 2 + ((z - 12) / 8) ** 2 <= 1,
    }


@pytest.fixture(scope="module")
def third_party(tmp_path_factory) -> Path:
    """A folder of a pydicom CT and an rt-utils RT Structure Set."""
    from rt_utils import RTStructBuilder

    folder = tmp_path_factory.mktemp("third-party")
    write_ct(folder / "ct", ORIGIN, SPACING, SHAPE)
    rtstruct = RTStructBuilder.create_new(dicom_series_path=str(folder / "ct"))
    for name, mask in masks().items():
        rtstruct.add_roi(mask=mask, name=name)
    with contextlib.redirect_stdout(io.StringIO()):
        rtstruct.save(str(folder / "rtstruct.dcm"))
    return folder


def test_a_study_of_another_program_imports_within_its_volumes(third_party, tmp_path):
    code, errors = run_import(
        third_party,
        tmp_path,
        "--implant",
        "Applicator",
        "--tumour",
        "HR-CTV",
        "--organ",
        "Rectum",
        "--name",
        "phantom",
    )
    assert code == 0, errors
    got = meshes(tmp_path, "phantom")
    for name, volume in TRUE_VOLUMES.items():
        assert got[name].volume == pytest.approx(volume, rel=0.02 if name == "implant" else 0.05)
    # LPS (5, -3, 15) is RAS (-5, 3, 15), as the exporter maps it back
    assert got["tumour-1"].center_mass == pytest.approx([-5, 3, 15], abs=0.2)
    problem = load_scenario(tmp_path / "phantom.yaml")
    entry = problem.scenario.entry.disk
    # auto: the largest flat face (top and bottom tie: either), inset by 0.5 mm from its edge
    assert abs(entry.normal[2]) == pytest.approx(1)
    assert min(abs(entry.center[2] - z) for z in (-0.5, 30.5)) < 0.01
    assert 18.5 <= entry.radius <= 20.0
    assert main(["inspect", str(tmp_path / "phantom.yaml")]) == 0


DESIGN_BUDGET = ["--time-limit", "2", "-q"]


def test_design_runs_on_a_study_of_another_program(third_party, tmp_path):
    rois = ["--implant", "Applicator", "--tumour", "HR-CTV", "--organ", "Rectum:7"]
    code, errors = run_import(third_party, tmp_path / "phantom", *rois, "--name", "phantom")
    assert code == 0, errors
    path = tmp_path / "phantom" / "phantom.yaml"
    document = yaml.safe_load(path.read_text())
    document["design"] |= {"max_ribbons": 2, "channels": [2, 3]}  # a small budget
    # groups under the top face turn 90 degrees to reach the base: room above pi / 2
    document["limits"]["max_total_curvature"] = 2.5
    path.write_text(yaml.safe_dump(document))
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors), contextlib.redirect_stdout(io.StringIO()):
        code = main(["design", str(path), "--out", str(tmp_path / "design"), *DESIGN_BUDGET])
    assert code == 0, errors.getvalue()
    check_design_folder(tmp_path / "design", "phantom")


def test_self_intersection_is_found(monkeypatch):
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert not self_intersects(square)
    assert self_intersects(square[[0, 2, 1, 3]])  # a bow tie
    angle = np.linspace(0, 2 * np.pi, 5000, endpoint=False)  # a contour of 5,000 points
    circle = np.column_stack([np.cos(angle), np.sin(angle)])
    assert not self_intersects(circle)
    crossed = circle.copy()
    crossed[[10, 2500]] = crossed[[2500, 10]]
    assert self_intersects(crossed)
    monkeypatch.setattr(dicom_study, "PAIRS_PER_BLOCK", 7)  # blocks of a row or two
    cases = [(square, False), (square[[0, 2, 1, 3]], True), (circle[::50], False)]
    for points, crossing in [*cases, (crossed[::10], True)]:
        assert self_intersects(points) == crossing


def edit(third_party: Path, tmp_path: Path, change) -> Path:
    """A copy of the third-party study with ``change(rtstruct)`` applied to its structure set."""
    import shutil

    copy = tmp_path / "study"
    shutil.copytree(third_party, copy)
    rtstruct = pydicom.dcmread(copy / "rtstruct.dcm")
    change(rtstruct)
    rtstruct.save_as(copy / "rtstruct.dcm")
    return copy


def _contour(rtstruct, roi=1, k=0):
    return rtstruct.ROIContourSequence[roi].ContourSequence[k]


def _bow_tie(rtstruct):
    contour = _contour(rtstruct)
    points = np.asarray(contour.ContourData, float).reshape(-1, 3)
    points[[0, 1]] = points[[1, 0]]
    points[[0, 2]] = points[[2, 0]]
    contour.ContourData = points.ravel().tolist()


def _open(rtstruct):
    _contour(rtstruct).ContourGeometricType = "OPEN_PLANAR"


def _off_slice(rtstruct):
    points = np.asarray(_contour(rtstruct).ContourData, float).reshape(-1, 3)
    points[:, 2] += 0.4
    _contour(rtstruct).ContourData = points.ravel().tolist()


def _other_frame(rtstruct):
    for item in rtstruct.StructureSetROISequence:
        item.ReferencedFrameOfReferenceUID = generate_uid()


@pytest.mark.parametrize(
    "change, message",
    [
        (_open, "ROI 'HR-CTV' contour 1: is OPEN_PLANAR, not a CLOSED_PLANAR contour"),
        (_off_slice, "on no CT slice"),
        (_other_frame, "another frame of reference than the CT's"),
    ],
)
def test_bad_structure_sets_are_refused(third_party, tmp_path, change, message):
    study = edit(third_party, tmp_path, change)
    code, errors = run_import(
        study, tmp_path / "out", "--implant", "Applicator", "--tumour", "HR-CTV"
    )
    assert code == 1 and message in errors and len(errors.strip().splitlines()) == 1, errors
    assert not (tmp_path / "out").exists()


def test_a_self_intersecting_contour_is_refused(third_party, tmp_path):
    def change(rtstruct):
        contour = _contour(rtstruct, 1, 8)
        points = np.asarray(contour.ContourData, float).reshape(-1, 3)
        points[[0, len(points) // 2]] = points[[len(points) // 2, 0]]
        contour.ContourData = points.ravel().tolist()

    study = edit(third_party, tmp_path, change)
    code, errors = run_import(
        study, tmp_path / "out", "--implant", "Applicator", "--tumour", "HR-CTV"
    )
    assert code == 1 and "intersects itself" in errors, errors


def test_bad_folders_are_refused(third_party, tmp_path):
    code, errors = run_import(third_party, tmp_path / "a", "--implant", "Bladder")
    assert code == 1 and "no ROI 'Bladder'" in errors and "Applicator, HR-CTV, Rectum" in errors
    junk = edit(third_party, tmp_path, lambda rtstruct: None)
    (junk / "notes.txt").write_text("not DICOM")
    code, errors = run_import(junk, tmp_path / "b", "--implant", "Applicator")
    assert code == 1 and "notes.txt: is not a DICOM file" in errors
    code, errors = run_import(
        third_party, tmp_path / "c", "--implant", "Applicator", "--max-grid-points", "1000"
    )
    assert code == 1 and "CT voxels" in errors, errors
    path = sorted((junk / "ct").iterdir())[3]
    ds = pydicom.dcmread(path)
    ds.ImageOrientationPatient = [1, 0, 0, 0, 0, 1]
    ds.save_as(path)
    (junk / "notes.txt").unlink()
    code, errors = run_import(junk, tmp_path / "d", "--implant", "Applicator")
    assert code == 1 and f"{path.name}: is not an axial image" in errors, errors
    assert not any((tmp_path / n).exists() for n in "abcd")


def test_uneven_slices_and_unknown_transfer_syntaxes_are_refused(third_party, tmp_path):
    study = edit(third_party, tmp_path, lambda rtstruct: None)
    paths = sorted((study / "ct").iterdir())
    ds = pydicom.dcmread(paths[0])
    ds.ImagePositionPatient = [ORIGIN[0], ORIGIN[1], float(ds.ImagePositionPatient[2]) + 0.5]
    ds.save_as(paths[0])
    code, errors = run_import(study, tmp_path / "a", "--implant", "Applicator")
    assert code == 1 and "not evenly spaced" in errors, errors
    ds.file_meta.TransferSyntaxUID = "1.2.3.4.5.6"
    ds.save_as(paths[0])
    code, errors = run_import(study, tmp_path / "b", "--implant", "Applicator")
    assert code == 1 and "unknown to pydicom" in errors, errors
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
