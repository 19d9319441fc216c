"""DICOM-RT out: the implant, its channels and the plan as a planning system reads them.

:func:`export_dicom` writes one study with one frame of reference into a folder (README,
"Outputs"; pydicom):

- ``ct/ct_NNNN.dcm``: a synthetic CT series of the printed implant (:mod:`.ct`);
- ``rtstruct.dcm``: the RT Structure Set on it (:mod:`.structures`);
- ``rtplan.dcm``: the RT Plan (Brachy) with one channel per implant channel (:mod:`.rtplan`);
- ``rtdose.dcm``: with a dwell plan, the RT Dose of ``ribbonplan dose``'s grid (:mod:`.rtdose`).

Everything is written into a temporary folder beside the output folder and moved in at the
end (``ct/`` replaces an old ``ct/`` as a whole), so a failed run leaves the folder as it was.
Lengths are millimetres, times seconds, dose Gy, air-kerma strength U.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from datetime import date
from pathlib import Path

import trimesh
from pydicom.dataset import Dataset

from ribbonplan import checks
from ribbonplan.channels import (
    Channel,
    check_transfer_tube,
    plan_channels,
)
from ribbonplan.dose.decay import parse_moment
from ribbonplan.dose.dwells import (
    DEFAULT_AIR_KERMA,
    DEFAULT_SOURCE,
    DwellPlan,
    check_dwells,
    check_source,
)
from ribbonplan.dose.grid import dose_grid_axes, plan_dose_grid
from ribbonplan.errors import InputError
from ribbonplan.geometry.shapes import from_manifold, shape_mesh, to_manifold
from ribbonplan.io.files import staged_directory
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.status import SOLVED

from ..stl import check_lumen, corner_radius, lumen_mesh
from .common import PHANTOM, PHANTOM_NAME, Study, check_text, write_dataset
from .ct import DEFAULT_MATERIAL_HU, CTVolume, ct_box, ct_datasets, synthetic_ct
from .rtdose import rt_dose
from .rtplan import PlanInputs, SourceFacts, channel_dwells, rt_plan
from .structures import Roi, structure_set

__all__ = [
    "DEFAULT_MATERIAL_HU",
    "DEFAULT_VOXEL",
    "DicomOptions",
    "DicomReport",
    "check_dwells",
    "export_dicom",
    "output_names",
]

#: Default voxel size of the synthetic CT (mm).
DEFAULT_VOXEL = 0.5
#: The Treatment Machine Name written unless one is given (SH: at most 16 characters).
DEFAULT_MACHINE = "HDR afterloader"
#: Most voxels of a synthetic CT (about 200 MB of HU and 100 MB per mask).
MAX_VOXELS = 100_000_000
#: CT numbers a CT image can hold (HU).
HU_RANGE = (-1024, 3071)

CT_DIR = "ct"
RTSTRUCT = "rtstruct.dcm"
RTPLAN = "rtplan.dcm"
RTDOSE = "rtdose.dcm"


def output_names(dose: bool) -> tuple[str, ...]:
    """The entries :func:`export_dicom` writes into its folder (``ct/`` replaces an old
    ``ct/`` as a whole), with ``dose`` (a dwell plan given) the RT Dose too."""
    return (f"{CT_DIR}/", RTSTRUCT, RTPLAN) + ((RTDOSE,) if dose else ())


@dataclass(frozen=True)
class DicomOptions:
    """How :func:`export_dicom` writes.

    Attributes:
        patient_id: Patient ID (default :data:`~.common.PHANTOM`).
        patient_name: Patient's Name (default :data:`~.common.PHANTOM_NAME`).
        voxel: voxel size of the synthetic CT (mm).
        material_hu: CT number of the printing material (HU).
        transfer_tube: transfer tube length (mm; 0: not given), as ``export``'s.
        lumen: lumen diameter (mm) of the channel ROIs and the CT's air; the scenario's
            printing profile's when ``None``.
        source: source id when there is no dwell plan (the dwell plan's otherwise).
        air_kerma: S_K (U) when there is no dwell plan.
        source_date: the day (ISO 8601) ``air_kerma`` holds when there is no dwell plan;
            ``None``: today (a dwell plan gives its calibration's or treatment's day).
        machine: the Treatment Machine Name, the afterloader the plan is for.
    """

    patient_id: str = PHANTOM
    patient_name: str = PHANTOM_NAME
    voxel: float = DEFAULT_VOXEL
    material_hu: int = DEFAULT_MATERIAL_HU
    transfer_tube: float = 0.0
    lumen: float | None = None
    source: str = DEFAULT_SOURCE
    air_kerma: float = DEFAULT_AIR_KERMA
    source_date: str | None = None
    machine: str = DEFAULT_MACHINE


@dataclass(frozen=True)
class DicomReport:
    """What :func:`export_dicom` wrote.

    Attributes:
        out_dir: the output folder.
        files: every file written, in the output folder.
        ct_shape: (nx, ny, nz) voxels of the synthetic CT.
        rois: number of ROIs in the structure set.
        contours: number of contours in the structure set.
        channels: number of channels in the plan.
        control_points: number of brachy control points over all channels.
        dose: whether an RT Dose was written.
        seconds: wall-clock time.
        bytes: total size of the files.
        skipped: names of the plan's ribbons that were not solved (not written).
    """

    out_dir: Path
    files: tuple[Path, ...]
    ct_shape: tuple[int, int, int]
    rois: int
    contours: int
    channels: int
    control_points: int
    dose: bool
    seconds: float
    bytes: int = 0
    skipped: tuple[str, ...] = ()


def check_options(options: DicomOptions) -> None:
    """Raise InputError naming the option for a voxel size that is not a finite length > 0,
    a material HU outside :data:`HU_RANGE`, a bad transfer tube length, an air-kerma strength
    that is not a finite number > 0, an unknown source, or a patient ID, patient name or
    machine DICOM cannot hold as given (:func:`~.common.check_text`)."""
    checks.positive(options.voxel, "voxel", "mm")
    low, high = HU_RANGE
    if not low <= options.material_hu <= high:
        raise InputError(
            "material_hu", f"must be an integer in [{low}, {high}] HU, got {options.material_hu}"
        )
    check_transfer_tube(options.transfer_tube)
    check_source(options.source, options.air_kerma)
    if options.source_date is not None:
        parse_moment(options.source_date, "source_date")
    check_text(options.patient_id, "LO", "patient_id")
    check_text(options.patient_name, "PN", "patient_name")
    if not check_text(options.machine, "SH", "machine"):
        raise InputError("machine", "must be 1 to 16 characters, got none")


def check_names(problem: Problem) -> None:
    """Raise InputError naming the scenario's field for a scenario, organ or ribbon name with
    a backslash, which DICOM would read as two values (its other characters the scenario's
    schema checks; a name longer than a DICOM value is cut to it)."""
    file = None if problem.source is None else str(problem.source)
    named = [("name", problem.name)]
    named += [(f"organs[{i}].name", organ.name) for i, organ in enumerate(problem.scenario.organs)]
    named += [(f"ribbons[{i}].name", spec.name) for i, spec in enumerate(problem.ribbons)]
    for field, name in named:
        if "\\" in name:
            raise InputError(field, "has a backslash, which DICOM reads as a second value", file)


def export_dicom(
    problem: Problem,
    plan: Plan,
    out_dir: str | Path,
    dwells: DwellPlan | None = None,
    options: DicomOptions | None = None,
) -> DicomReport:
    """Write the DICOM-RT study of ``plan``'s solved ribbons into ``out_dir`` (see the module
    docstring), with the dwell times and dose of ``dwells`` when given. The plan is not
    verified here (``ribbonplan dicom`` verifies it first).

    Raises:
        InputError: an option is unusable, the plan has no solved ribbon or does not match
            the scenario, or ``dwells`` is not of this scenario and plan.
        WorkLimitError: the RT Dose of ``dwells`` would be past a work limit (checked
            before anything is built).
    """
    started = time.perf_counter()
    options = options or DicomOptions()
    check_options(options)
    check_names(problem)
    lumen = options.lumen or problem.scenario.printing.lumen
    check_lumen(problem, lumen)
    if not any(ribbon.status == SOLVED for ribbon in plan.ribbons):
        raise InputError("ribbons", "the plan has no solved ribbon to export")
    channels = plan_channels(problem, plan, corner_radius(lumen))
    if dwells is not None:
        check_dwells(problem, channels, dwells)
        dose_grid_axes(problem, dwells, dwells_field="dwells")  # the RT Dose's work
    study = Study(options.patient_id, options.patient_name, problem.name)
    rois = _rois(problem, channels, lumen)
    volume, images = _ct(rois, options, study)
    structures, contours = structure_set(rois, images, volume.axis(2), study)
    rtplan = rt_plan(_plan_inputs(problem, channels, rois, dwells, options, structures), study)
    datasets = {f"{CT_DIR}/ct_{k + 1:04d}.dcm": image for k, image in enumerate(images)}
    datasets |= {RTSTRUCT: structures, RTPLAN: rtplan}
    if dwells is not None:
        datasets[RTDOSE] = _dose(problem, dwells, rtplan, study)
    size = _write(datasets, Path(out_dir))
    setup = rtplan.ApplicationSetupSequence[0]
    return DicomReport(
        out_dir=Path(out_dir),
        files=tuple(Path(out_dir) / name for name in datasets),
        ct_shape=volume.shape,
        rois=len(rois),
        contours=contours,
        channels=len(channels),
        control_points=sum(len(c.BrachyControlPointSequence) for c in setup.ChannelSequence),
        dose=dwells is not None,
        seconds=time.perf_counter() - started,
        bytes=size,
        skipped=tuple(r.name for r in plan.ribbons if r.status != SOLVED),
    )


def _ct(rois: list[Roi], options: DicomOptions, study: Study) -> tuple[CTVolume, list[Dataset]]:
    """The synthetic CT over every ROI (the implant first) and its images; InputError naming
    ``voxel`` when it would have more than :data:`MAX_VOXELS` voxels."""
    box = ct_box([roi.mesh for roi in rois], options.voxel, MAX_VOXELS)
    lumens = [roi.mesh for roi in rois if roi.kind == "BRACHY_CHANNEL"]
    volume = synthetic_ct(rois[0].mesh, lumens, box, options.voxel, options.material_hu)
    return volume, ct_datasets(volume, study, options.material_hu)


def _plan_inputs(
    problem: Problem,
    channels: list[Channel],
    rois: list[Roi],
    dwells: DwellPlan | None,
    options: DicomOptions,
    structures: Dataset,
) -> PlanInputs:
    """What the RT Plan says: the source and dwells of ``dwells`` (else of ``options``)."""
    today = date.today().isoformat()
    if dwells is not None:
        source = SourceFacts.of_plan(dwells, today)
    else:
        source = SourceFacts.of(options.source, options.air_kerma, options.source_date or today)
    by_title = {roi.name: roi.number for roi in rois if roi.kind == "BRACHY_CHANNEL"}
    return PlanInputs(
        name=problem.name,
        channels=channels,
        transfer_tube=options.transfer_tube,
        source=source,
        dwells=channel_dwells(channels, dwells) if dwells else None,
        prescription=dwells.prescription if dwells else None,
        structure_set_uid=structures.SOPInstanceUID,
        tumour_rois=[roi.number for roi in rois if roi.kind == "CTV"],
        channel_rois={(c.ribbon, c.index): by_title[c.title] for c in channels},
        dwell_lengths={spec.name: spec.dwell_length for spec in problem.ribbons},
        machine=options.machine,
    )


def _dose(problem: Problem, dwells: DwellPlan, rtplan: Dataset, study: Study) -> Dataset:
    """The RT Dose of ``dwells`` on ``ribbonplan dose``'s grid, referencing ``rtplan``."""
    comment = f"TG-43 in water, {dwells.source}, S_K {dwells.air_kerma_strength:g} U"
    return rt_dose(plan_dose_grid(problem, dwells), rtplan.SOPInstanceUID, study, comment)


def _write(datasets: dict[str, Dataset], target: Path) -> int:
    """Write every dataset under its name into ``target``, all or nothing; the bytes written."""
    with staged_directory(target, owned=output_names(dose=True)) as staging:
        (staging / CT_DIR).mkdir()
        for name, ds in datasets.items():
            write_dataset(ds, staging / name)
        return sum(path.stat().st_size for path in staging.rglob("*.dcm"))


def _check_organ_names(names: list[str], channel_titles: list[str], problem: Problem) -> None:
    """:class:`InputError` naming ``organs[i].name`` when an organ would share its ROI Name
    (case and spaces aside, as a planning system may compare them) with another structure
    of the study (``implant``, ``tumour 1``, ``obstacle 2``, a channel's title)."""
    every = [_roi_key(name) for name in [*names, *channel_titles]]
    for i, organ in enumerate(problem.scenario.organs):
        if every.count(_roi_key(organ.name)) > 1:
            raise InputError(
                f"organs[{i}].name",
                f"{organ.name!r} is also the ROI Name of another structure of the DICOM study "
                "(the implant, a tumour, an obstacle or a channel); rename the organ",
            )


def _roi_key(name: str) -> str:
    return " ".join(name.casefold().split())


def _rois(problem: Problem, channels: list[Channel], lumen: float) -> list[Roi]:
    """The structures, implant first, then tumours, organs, obstacles and channel lumens
    (each lumen's part inside the implant: not the 1 mm past the entry face the cut needs)."""
    base_dir = problem.source.parent if problem.source is not None else Path.cwd()
    named: list[tuple[str, str, trimesh.Trimesh]] = [
        ("implant", "BRACHY_SRC_APP", problem.implant.mesh)
    ]
    named += [(f"tumour {i + 1}", "CTV", t.mesh) for i, t in enumerate(problem.tumors)]
    named += [
        (organ.name, "OAR", shape_mesh(organ.shape, f"organs[{i}] ({organ.name})", base_dir))
        for i, organ in enumerate(problem.scenario.organs)
    ]
    named += [(f"obstacle {i + 1}", "AVOIDANCE", o.mesh) for i, o in enumerate(problem.obstacles)]
    _check_organ_names([name for name, _, _ in named], [c.title for c in channels], problem)
    implant = to_manifold(problem.implant.mesh)
    for channel in channels:
        tube = to_manifold(lumen_mesh(channel, lumen, problem.entry))
        named.append((channel.title, "BRACHY_CHANNEL", from_manifold(tube ^ implant)))
    return [Roi(i + 1, name, kind, mesh) for i, (name, kind, mesh) in enumerate(named)]
