"""The RT Plan (Brachy): one application setup, one channel per implant channel.

Each channel (Channel Sequence, 300A,0280) is numbered as on the print and carries, as a
planning system and an afterloader read them (PS3.3 C.8.8.15):

- its **dwell positions** as the control points (Brachy Control Point Sequence, 300A,02D0): the
  positions on the step grid from the distal-most one (``tip_offset`` from the channel's
  closed end) to the last one of the dwell segment, those of the dwell plan when given, each a
  pair of control points (arrival and departure) whose Cumulative Time Weights (s) differ by
  the dwell time there; Control Point Relative Position (300A,02D2) is the distance (mm) from
  the distal-most dwell position, Control Point Orientation (300A,0412) the source's axis
  (towards the tip, the insertion direction). The first and last control points are the first
  and final dwell positions, as PS3.3 C.8.8.15.7 has it; the channel's shape is its lumen ROI
  in the structure set (BRACHY_CHANNEL), referenced by Referenced ROI Number (3006,0084) and
  Applicator Shape Referenced ROI Number (300A,02A1);
- its **lengths** (:mod:`ribbonplan.channels`, ``T`` the transfer tube): Channel Inner Length
  (300A,0272) ``T + length``, to the channel's closed end; Channel Effective Length (300A,0271)
  ``T + length - tip offset``, to the centre of the distal-most dwell position; Source
  Applicator Tip Length (300A,0274) the tip offset; Channel Length (300A,0284), which the
  standard says has been read in different ways, the effective length (the afterloaders'
  "indexer length" to the distal-most dwell position), which is the one length 3D Slicer's
  importer reads;
- its **applicator**: Source Applicator Number the channel's number, ID ``chNN``, type
  FLEXIBLE (a catheter threaded through the printed channel), name the channel's title,
  length the channel's length inside the implant; Afterloader Channel ID the channel's number;
  the transfer tube (300A,02A2/02A4) when one is given.

The source's Reference Air Kerma Rate and its reference date are the calibration's when the
dwell plan has one (the planning system decays it), else the S_K on the dwell plan's treatment
day (midnight), never the export's time. Application Setup Type is OTHER: none of the
standard's defined terms (FLETCHER_SUIT, HENSCHKE, ... SYED_NEBLETT) names a custom printed
applicator (dciodvfy warns of the unrecognised term; the setup's name and manufacturer say
what it is). Without dwells (or for a channel with no time) the weights are left empty, as the
standard allows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydicom.dataset import Dataset
from pydicom.sequence import Sequence
from pydicom.uid import generate_uid

from ribbonplan.channels import Channel, arc_positions
from ribbonplan.dose.data import load_source
from ribbonplan.dose.decay import parse_moment
from ribbonplan.dose.dwells import DEFAULT_STEP, Dwell, DwellPlan, candidate_positions
from ribbonplan.dose.kernel import SECONDS_PER_HOUR

from .common import (
    RT_PLAN_STORAGE,
    RT_STRUCTURE_SET_STORAGE,
    Study,
    base_dataset,
    decimal,
    decimals,
    referenced,
    to_patient,
)

#: The Application Setup Type: no defined term names a custom printed applicator.
SETUP_TYPE = "OTHER"
#: The Source Applicator Type of a catheter threaded through a printed channel.
APPLICATOR_TYPE = "FLEXIBLE"


@dataclass(frozen=True)
class SourceFacts:
    """What the RT Plan says of the source.

    Attributes:
        id: the source id (``vs2000``), written as Source Model ID.
        name: the model's name.
        manufacturer: the source's manufacturer.
        isotope: the isotope, e.g. ``Ir-192``.
        half_life_days: the isotope's half-life (days).
        active_length_mm: active length (mm).
        air_kerma_strength: S_K (U = uGy m^2 h^-1, the Reference Air Kerma Rate in
            uGy h^-1 at 1 m) on ``reference``.
        reference: the moment (ISO 8601) ``air_kerma_strength`` holds.
        tip_offset_mm: the distance (mm) from a channel's closed end to its first dwell
            position, for a plan without dwells.
    """

    id: str
    name: str
    manufacturer: str
    isotope: str
    half_life_days: float
    active_length_mm: float
    air_kerma_strength: float
    reference: str
    tip_offset_mm: float

    @classmethod
    def of(cls, source_id: str, air_kerma_strength: float, reference: str) -> SourceFacts:
        """The facts of the shipped source ``source_id`` with S_K in U on ``reference``."""
        source = load_source(source_id)
        return cls(
            id=source_id,
            name=source.name,
            manufacturer=source.manufacturer,
            isotope=source.isotope,
            half_life_days=source.half_life_days,
            active_length_mm=10.0 * source.active_length_cm,
            air_kerma_strength=float(air_kerma_strength),
            reference=reference,
            tip_offset_mm=source.tip_offset_mm,
        )

    @classmethod
    def of_plan(cls, dwells: DwellPlan, today: str) -> SourceFacts:
        """The source of a dwell plan: its calibration's S_K and date when it has one, else
        its S_K on its treatment day (``today`` when it names none)."""
        if dwells.calibration is not None:
            calibration = dwells.calibration
            return cls.of(dwells.source, calibration.air_kerma, calibration.date)
        return cls.of(dwells.source, dwells.air_kerma_strength, dwells.treatment_date or today)


@dataclass(frozen=True)
class PlanInputs:
    """Everything the RT Plan is made of besides the study.

    Attributes:
        name: the plan's name (the scenario's).
        channels: the implant's channels, numbered as on the print.
        transfer_tube: transfer tube length (mm; 0: not given).
        source: the source.
        dwells: per channel (by ``(ribbon, index)``) its dwells, tip first; ``None`` without
            a dwell plan.
        prescription: the prescribed tumour dose (Gy), or ``None``.
        structure_set_uid: SOP Instance UID of the structure set.
        tumour_rois: ROI numbers of the tumours (the prescription's targets).
        channel_rois: per channel (by ``(ribbon, index)``) its lumen's ROI number.
        dwell_lengths: per ribbon its dwell segment's length (mm).
        machine: the Treatment Machine Name (the afterloader).
    """

    name: str
    channels: list[Channel]
    transfer_tube: float
    source: SourceFacts
    dwells: dict[tuple[str, int], list[Dwell]] | None
    prescription: float | None
    structure_set_uid: str
    tumour_rois: list[int]
    channel_rois: dict[tuple[str, int], int]
    dwell_lengths: dict[str, float]
    machine: str


def channel_dwells(
    channels: list[Channel], dwell_plan: DwellPlan
) -> dict[tuple[str, int], list[Dwell]]:
    """The dwells of ``dwell_plan`` by channel ``(ribbon, index)`` (every channel present)."""
    found: dict[tuple[str, int], list[Dwell]] = {(c.ribbon, c.index): [] for c in channels}
    for dwell in dwell_plan.dwells:
        found[(dwell.ribbon, dwell.channel)].append(dwell)
    return found


@dataclass(frozen=True)
class Stops:
    """Where the source stops in one channel, distal first.

    Attributes:
        from_tip: (n,) each stop's distance (mm) from the channel's closed end, ascending.
        points: (n, 3) the stops (mm, scenario coordinates).
        directions: (n, 3) the source's axis at each (towards the tip).
        times: (n,) the dwell time (s) at each.
    """

    from_tip: np.ndarray
    points: np.ndarray
    directions: np.ndarray
    times: np.ndarray

    @property
    def relative(self) -> np.ndarray:
        """(n,) each stop's distance (mm) from the distal-most one."""
        return self.from_tip - self.from_tip[0]


def dwell_stops(
    channel: Channel, dwells: list[Dwell], dwell_length: float, source: SourceFacts
) -> Stops:
    """The channel's dwell positions: those of ``dwells`` (every candidate of the dwell
    plan, with its time), else the step grid of ``ribbonplan dose`` from the source's tip
    offset (no times)."""
    if not dwells:
        arc, points, directions = candidate_positions(
            channel.points, source.tip_offset_mm, dwell_length, DEFAULT_STEP
        )
        return Stops(arc, points, directions, np.zeros(len(arc)))
    points = np.array([d.position for d in dwells], dtype=float)
    arc = arc_positions(channel.points, points)
    order = np.argsort(arc, kind="stable")
    directions = np.array([d.direction for d in dwells], dtype=float)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    times = np.array([d.time for d in dwells], dtype=float)
    return Stops(arc[order], points[order], directions[order], times[order])


def rt_plan(inputs: PlanInputs, study: Study) -> Dataset:
    """The RT Plan dataset of ``inputs``."""
    ds = base_dataset(study, "RTPLAN", RT_PLAN_STORAGE, generate_uid(), "ribbonplan brachy plan")
    ds.InstanceNumber = 1
    ds.RTPlanLabel = "ribbonplan"
    ds.RTPlanName = inputs.name[:64]
    ds.RTPlanDate, ds.RTPlanTime = study.date, study.time
    ds.RTPlanGeometry = "PATIENT"
    ds.PlanIntent = "RESEARCH"
    ds.ReferencedStructureSetSequence = Sequence(
        [referenced(RT_STRUCTURE_SET_STORAGE, inputs.structure_set_uid)]
    )
    if inputs.prescription is not None and inputs.tumour_rois:
        ds.DoseReferenceSequence = Sequence(
            [
                _dose_reference(i + 1, roi, inputs.prescription)
                for i, roi in enumerate(inputs.tumour_rois)
            ]
        )
    ds.FractionGroupSequence = Sequence([_fraction_group()])
    ds.BrachyTreatmentTechnique, ds.BrachyTreatmentType = "INTRACAVITARY", "HDR"
    machine = Dataset()
    machine.TreatmentMachineName = inputs.machine[:16]
    ds.TreatmentMachineSequence = Sequence([machine])
    ds.SourceSequence = Sequence([_source(inputs.source, study)])
    ds.ApplicationSetupSequence = Sequence([_application_setup(inputs)])
    ds.ApprovalStatus = "UNAPPROVED"
    return ds


def _dose_reference(number: int, roi: int, prescription: float) -> Dataset:
    item = Dataset()
    item.DoseReferenceNumber = number
    item.DoseReferenceUID = generate_uid()
    item.DoseReferenceStructureType = "VOLUME"
    item.ReferencedROINumber = roi
    item.DoseReferenceType = "TARGET"
    item.TargetPrescriptionDose = decimal(prescription)
    return item


def _fraction_group() -> Dataset:
    setup = Dataset()
    setup.ReferencedBrachyApplicationSetupNumber = 1
    group = Dataset()
    group.FractionGroupNumber = 1
    group.NumberOfFractionsPlanned = 1
    group.NumberOfBeams = 0
    group.NumberOfBrachyApplicationSetups = 1
    group.ReferencedBrachyApplicationSetupSequence = Sequence([setup])
    return group


def _source(source: SourceFacts, study: Study) -> Dataset:
    item = Dataset()
    item.SourceNumber = 1
    item.SourceType = "LINE"
    item.SourceManufacturer = source.manufacturer[:64]
    item.SourceModelID = source.id
    item.SourceDescription = source.name[:64]
    item.ActiveSourceLength = decimals([source.active_length_mm])[0]
    item.SourceIsotopeName = source.isotope
    item.SourceIsotopeHalfLife = decimal(source.half_life_days)
    item.ReferenceAirKermaRate = decimal(source.air_kerma_strength)
    moment = parse_moment(source.reference, "source reference date")
    item.SourceStrengthReferenceDate = moment.strftime("%Y%m%d")
    item.SourceStrengthReferenceTime = moment.strftime("%H%M%S")
    return item


def _application_setup(inputs: PlanInputs) -> Dataset:
    items = [_channel(channel, inputs) for channel in inputs.channels]
    total = sum(float(item.ChannelTotalTime) for item in items)
    setup = Dataset()
    setup.ApplicationSetupType = SETUP_TYPE
    setup.ApplicationSetupNumber = 1
    setup.ApplicationSetupName = f"{inputs.name} (3D printed applicator)"[:64]
    setup.ApplicationSetupManufacturer = "ribbonplan"
    setup.TotalReferenceAirKerma = decimal(
        inputs.source.air_kerma_strength * total / SECONDS_PER_HOUR
    )
    setup.ChannelSequence = Sequence(items)
    return setup


def _channel(channel: Channel, inputs: PlanInputs) -> Dataset:
    """One Channel Sequence item: lengths, applicator, source movement and control points."""
    key = (channel.ribbon, channel.index)
    dwells = [] if inputs.dwells is None else inputs.dwells[key]
    stops = dwell_stops(channel, dwells, inputs.dwell_lengths[channel.ribbon], inputs.source)
    total = float(stops.times.sum())
    inner = channel.inner_length(inputs.transfer_tube)
    effective = inner - float(stops.from_tip[0])
    item = Dataset()
    item.ChannelNumber = channel.number
    item.ChannelLength = decimals([effective])[0]
    item.ChannelTotalTime = decimal(total)
    item.SourceMovementType = "STEPWISE"
    item.SourceApplicatorNumber = channel.number
    item.SourceApplicatorID = f"ch{channel.number:02d}"
    item.SourceApplicatorType = APPLICATOR_TYPE
    item.SourceApplicatorName = channel.title[:64]
    item.SourceApplicatorLength = decimals([channel.length])[0]
    item.SourceApplicatorTipLength = decimals([float(stops.from_tip[0])])[0]
    item.SourceApplicatorStepSize = decimals([_step(stops)])[0]
    item.ApplicatorShapeReferencedROINumber = inputs.channel_rois[key]
    item.ReferencedROINumber = inputs.channel_rois[key]
    item.ChannelEffectiveLength = decimals([effective])[0]
    item.ChannelInnerLength = decimals([inner])[0]
    item.AfterloaderChannelID = str(channel.number)
    item.ReferencedSourceNumber = 1
    if inputs.transfer_tube > 0:
        item.TransferTubeNumber = channel.number
        item.TransferTubeLength = decimals([inputs.transfer_tube])[0]
    else:
        item.TransferTubeNumber = None
    _control_points(item, stops, total)
    return item


def _control_points(item: Dataset, stops: Stops, total: float) -> None:
    """The channel's control points: a pair (arrival, departure) per stop."""
    item.NumberOfControlPoints = 2 * len(stops.times)
    leave = np.cumsum(stops.times)
    weights = np.stack([leave - stops.times, leave], axis=1).ravel() if total > 0 else None
    if weights is not None:
        item.FinalCumulativeTimeWeight = decimal(total)
    relative = stops.relative
    item.BrachyControlPointSequence = Sequence(
        [
            _control_point(2 * i + j, relative[i], stops.points[i], stops.directions[i], weights)
            for i in range(len(relative))
            for j in (0, 1)
        ]
    )


def _step(stops: Stops) -> float:
    """The distance (mm) between neighbouring dwell positions: their median spacing along the
    channel; :data:`~ribbonplan.dose.dwells.DEFAULT_STEP` with fewer than two."""
    if len(stops.from_tip) < 2:
        return DEFAULT_STEP
    return float(np.median(np.diff(stops.from_tip)))


def _control_point(
    index: int,
    relative: float,
    point: np.ndarray,
    direction: np.ndarray,
    weights: np.ndarray | None,
) -> Dataset:
    """Control point ``index`` at ``point`` (mm, scenario coordinates), ``relative`` mm from
    the distal-most dwell position, the source's axis ``direction`` (unit, towards the tip),
    with the cumulative time weight ``weights[index]`` (s)."""
    item = Dataset()
    item.ControlPointIndex = index
    item.CumulativeTimeWeight = None if weights is None else decimal(weights[index])
    item.ControlPointRelativePosition = decimals([relative])[0]
    item.ControlPoint3DPosition = decimals(to_patient(point))
    item.ControlPointOrientation = [float(v) for v in to_patient(direction)]
    return item
