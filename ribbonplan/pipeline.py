"""The pipeline: RRT (stage 1) -> SQP (stage 2) -> dense verification -> failed ribbons marked.

This is the one place where the stages are put together; the command line, the benchmarks
and the package face (:mod:`ribbonplan`) call it. Each function imports what it uses when it
is called, so that a command that only writes (``dose``, ``view``) loads no planner. Every
plan it returns has passed the verifier: a ribbon that does not (a planner bug, logged as an
error) is marked ``failed`` with the rule it breaks as its reason. The optimizer verifies the
ribbons it returns (:attr:`~ribbonplan.planning.sqp.SQPResult.valid`); when they passed, the
plan made of them is not verified a second time. Lengths are millimetres, angles radians,
times seconds.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ribbonplan.errors import InputError, RibbonplanError
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.status import FAILED
from ribbonplan.verifier import VerificationReport, verify_plan

if TYPE_CHECKING:
    from ribbonplan.dose.dwells import DwellPlan
    from ribbonplan.evaluation.coverage import Coverage
    from ribbonplan.evaluation.dose import DoseOptions, DoseResult
    from ribbonplan.exporters import ExportOptions, ExportReport
    from ribbonplan.exporters.dicom import DicomOptions, DicomReport
    from ribbonplan.planning.rrt import Progress, RRTResult, RRTSettings
    from ribbonplan.planning.sqp import SQPResult, SQPSettings

__all__ = [
    "INITS",
    "STAGES",
    "InvalidPlanError",
    "PipelineResult",
    "coverage",
    "export",
    "export_dicom",
    "export_dose",
    "mark_failed",
    "plan",
    "run",
    "verify",
    "view",
]

log = logging.getLogger(__name__)

#: ``"full"``: RRT then SQP; ``"rrt"``: stage 1 only.
STAGES = ("full", "rrt")
#: Where the SQP starts: the RRT's ribbons, or straight lines along the start tangents.
INITS = ("rrt", "straight")


class InvalidPlanError(RibbonplanError):
    """A plan breaks a rule of the contract, so it may not be exported.

    Attributes:
        report: the verifier's report, with every violation.
    """

    def __init__(self, report: VerificationReport) -> None:
        self.report = report
        super().__init__(f"the plan breaks {len(report.violations)} rule(s) of the contract")


@dataclass(frozen=True)
class PipelineResult:
    """What :func:`run` produced.

    Attributes:
        plan: the verified plan (ribbons that broke a rule are marked failed).
        rrt: the RRT's result, or ``None`` when it was not run (``init="straight"``).
        sqp: the optimizer's result, or ``None`` for ``stage="rrt"``.
    """

    plan: Plan
    rrt: RRTResult | None
    sqp: SQPResult | None

    def stage_lines(self) -> list[str]:
        """One line per stage run: its time (s), and for the SQP its iterations, objective
        (rad^2) and status."""
        lines = [] if self.rrt is None else [f"RRT {self.rrt.time:.2f} s"]
        if self.sqp is not None:
            sqp = self.sqp
            lines.append(
                f"SQP {sqp.time:.2f} s, {sqp.iterations} iterations, objective "
                f"{sqp.objective_before:.4g} -> {sqp.objective:.4g} rad^2 ({sqp.status})"
            )
        return lines


def run(
    problem: Problem,
    *,
    stage: str = "full",
    init: str = "rrt",
    rrt: RRTSettings | None = None,
    sqp: SQPSettings | None = None,
    progress: Progress | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> PipelineResult:
    """Plan every ribbon of ``problem`` and verify the plan.

    Args:
        problem: the loaded scenario (:func:`ribbonplan.load_scenario`).
        stage: one of :data:`STAGES`.
        init: one of :data:`INITS`; ``"straight"`` starts the SQP from straight lines and
            skips the RRT (the paper's Fig. 6b); ``stage="rrt"`` always runs the RRT.
        rrt: the RRT's settings (seed, time limit per ribbon in s, ...); defaults if ``None``.
        sqp: the optimizer's settings; defaults if ``None``.
        progress: called as ``progress(ribbon, iteration, tree_size)`` during the RRT.
        on_stage: called with ``"rrt"`` and ``"sqp"`` as each stage starts.

    Raises:
        ValueError: ``stage`` or ``init`` is unknown.
    """
    from ribbonplan.planning.rrt import RRTSettings, plan_rrt
    from ribbonplan.planning.sqp import SQPSettings, optimize

    if stage not in STAGES or init not in INITS:
        raise ValueError(f"stage must be one of {STAGES} and init one of {INITS}")
    if not problem.ribbons:
        raise InputError(
            "ribbons", "the scenario has none, only a design block: ribbonplan design places them"
        )
    announce = on_stage or (lambda _stage: None)
    rrt_result = None
    if init == "rrt" or stage == "rrt":
        announce("rrt")
        rrt_result = plan_rrt(problem, rrt or RRTSettings(), progress=progress)
    if stage == "rrt":
        return PipelineResult(mark_failed(problem, rrt_result.to_plan(problem)), rrt_result, None)
    announce("sqp")
    initial = None if rrt_result is None else rrt_result.ribbons
    optimized = optimize(problem, initial, sqp or SQPSettings())
    for message in optimized.messages:
        log.warning("%s", message)
    earlier = {} if rrt_result is None else {"rrt": rrt_result.stage_summary()}
    plan = optimized.to_plan(problem, earlier_stages=earlier)
    if optimized.valid is not True:  # else the optimizer verified these very ribbons
        plan = mark_failed(problem, plan)
    return PipelineResult(plan, rrt_result, optimized)


def plan(
    problem: Problem,
    *,
    stage: str = "full",
    seed: int = 0,
    rrt: RRTSettings | None = None,
    sqp: SQPSettings | None = None,
) -> Plan:
    """The verified plan of ``problem``: RRT with ``seed``, then (``stage="full"``) the SQP.

    The same seed gives the same plan. ``rrt`` overrides every RRT setting (its own seed
    included); see :func:`run` for progress reports, straight-line starts and the stages'
    results. Lengths in the plan are millimetres, angles radians.
    """
    from ribbonplan.planning.rrt import RRTSettings

    return run(problem, stage=stage, rrt=rrt or RRTSettings(seed=seed), sqp=sqp).plan


def verify(problem: Problem, plan: Plan) -> VerificationReport:
    """Check ``plan`` densely against every rule of the plan contract (``FORMATS.md``).

    The report holds per ribbon its steps, length (mm), total curvature and torsion (rad) and
    least clearances (mm), and every violation with its rule and step.
    """
    return verify_plan(problem, plan)


def coverage(problem: Problem, plan: Plan) -> Coverage:
    """Tumour coverage by the dwell points of the solved ribbons: ``.fraction(eps)`` is the
    fraction of tumour grid points within ``eps`` mm of a dwell point, ``.eps_100`` (mm) the
    least radius that covers them all."""
    from ribbonplan.evaluation.coverage import coverage as plan_coverage

    return plan_coverage(problem, plan)


def plan_dose(
    problem: Problem, plan: Plan, options: DoseOptions | None = None, **changes: Any
) -> DoseResult:
    """Candidate dwells along the channels of ``plan``'s solved ribbons, their dwell times
    (s) optimized for the tumours' prescription with the normal tissue, the mucosa and every
    organ's D2cc limit in the LP, and the clinic's report of the dose (TG-43):
    ``.statistics["all"]["V100"]``, ``["D90"]`` in Gy, ``.organs``, ``.report`` and
    ``.dwells``, the dwell plan.

    ``options`` (:class:`ribbonplan.evaluation.dose.DoseOptions`) sets the source, the
    prescription (Gy), the air-kerma strength (U) and its calibration date, the step and tip
    offset (mm), the least dwell time (s) and the LP's weights; ``changes`` replace some of
    its fields, e.g. ``plan_dose(problem, plan, prescription=6.0)``.

    Raises:
        InputError: an option is unusable, naming the parameter.
    """
    from ribbonplan.evaluation.dose import DoseOptions
    from ribbonplan.evaluation.dose import plan_dose as dose_of_plan

    chosen = replace(options or DoseOptions(), **changes)
    return dose_of_plan(problem, plan, chosen)


def export(
    problem: Problem, plan: Plan, out_dir: str | Path, *, options: ExportOptions | None = None
) -> ExportReport:
    """Verify ``plan``, then write every output (STL to print, lumens, ribbon solids, 3D
    Slicer markups, ``channels.csv``, viewer) of its solved ribbons into ``out_dir`` (created;
    replaced atomically). ``options`` (:class:`ribbonplan.exporters.ExportOptions`) sets the
    printing profile (mm), whether thin walls are allowed and the transfer tube (mm).

    Raises:
        InvalidPlanError: the plan breaks a rule; nothing is written.
        ThinWallError: a wall would be thinner than the profile's ``min_wall``; nothing is written.
    """
    from ribbonplan.exporters import ExportOptions, check_export, export_plan

    chosen = options or ExportOptions()
    check_export(problem, chosen.printing or problem.scenario.printing, chosen.transfer_tube)
    report = verify_plan(problem, plan)
    if not report.valid:
        raise InvalidPlanError(report)
    return export_plan(problem, plan, out_dir, options)


def export_dose(
    problem: Problem,
    plan: Plan,
    out_dir: str | Path,
    *,
    options: DoseOptions | None = None,
    allow_missed_limits: bool = False,
    nrrd: bool = False,
) -> DoseResult:
    """:func:`plan_dose`, then its folder written into ``out_dir`` (all or nothing; see
    :mod:`ribbonplan.exporters.dose_folder`): ``dwells.json``, ``dose.json``, the DVH, the
    viewer and, with ``nrrd``, ``dose.nrrd``. Units: mm, s, Gy, U.

    Raises:
        LimitsMissedError: the organ limits leave V100 below ``options.min_v100`` and not
            ``allow_missed_limits``; nothing is written.
        InputError: an option is unusable, naming the parameter.
    """
    from ribbonplan.evaluation.dose import check_limits_met
    from ribbonplan.exporters.dose_folder import write_dose_folder

    result = plan_dose(problem, plan, options)
    check_limits_met(result, allow_missed_limits)
    tumours_and_organs = result.dvh_samples()
    document = result.to_dict()
    write_dose_folder(problem, plan, result.dwells, document, tumours_and_organs, out_dir, nrrd)
    return result


def export_dicom(
    problem: Problem,
    plan: Plan,
    out_dir: str | Path,
    *,
    dwells: DwellPlan | None = None,
    options: DicomOptions | None = None,
) -> DicomReport:
    """Verify ``plan``, then write its DICOM-RT study into ``out_dir``: a synthetic CT of the
    printed implant, the RT Structure Set, the RT Plan (Brachy) with one channel per implant
    channel and, with ``dwells`` (``ribbonplan dose``'s ``dwells.json``, read by
    :func:`ribbonplan.dose.dwells.read_dwell_plan`), its dwell times and the RT Dose.
    ``options`` (:class:`ribbonplan.exporters.dicom.DicomOptions`) sets the patient, voxel
    size (mm), material HU, transfer tube (mm) and lumen (mm).

    Raises:
        InvalidPlanError: the plan breaks a rule; nothing is written.
        InputError: an option is unusable or ``dwells`` is not of this scenario and plan.
    """
    from ribbonplan.exporters.dicom import DicomOptions, check_names, check_options
    from ribbonplan.exporters.dicom import export_dicom as write_study

    check_options(options or DicomOptions())  # before the plan is verified
    check_names(problem)
    report = verify_plan(problem, plan)
    if not report.valid:
        raise InvalidPlanError(report)
    return write_study(problem, plan, out_dir, dwells, options)


def view(
    problem: Problem,
    plan: Plan,
    *,
    html: str | Path | None = None,
    png: str | Path | None = None,
    dwells: DwellPlan | None = None,
) -> list[Path]:
    """Write the viewer outputs of ``plan`` (not verified; unsolved ribbons are left out):
    the interactive page ``html`` and the picture ``png``, each when given, each written
    atomically; with ``dwells``, the page also shows their isodose surfaces at 100 % and
    150 % of their prescription. The paths written.

    Raises:
        InputError: ``dwells`` are not of this scenario and these channels (field
            ``dwells``).
    """
    from ribbonplan.dose.dwells import check_dwells
    from ribbonplan.dose.grid import plan_dose_grid
    from ribbonplan.exporters.view import ISODOSE_SPACING, IsodoseView, ribbon_views, write_html
    from ribbonplan.io.files import write_atomically

    views = ribbon_views(problem, plan)
    isodose = None
    if dwells is not None:
        check_dwells(problem, [c for one in views for c in one.channels], dwells)
        grid = plan_dose_grid(problem, dwells, ISODOSE_SPACING, dwells_field="dwells")
        isodose = IsodoseView(grid, dwells.prescription)
    written = []
    if html is not None:
        written.append(
            write_atomically(
                Path(html), lambda path: write_html(problem, plan, path, views, isodose)
            )
        )
    if png is not None:
        from ribbonplan.exporters.picture import write_png

        written.append(
            write_atomically(Path(png), lambda path: write_png(problem, plan, path, views))
        )
    return written


def mark_failed(problem: Problem, plan: Plan) -> Plan:
    """``plan`` with every solved ribbon that fails the verifier marked failed, with the rule
    it breaks as its reason. Planner output should always pass, so each such ribbon is also
    logged as an error. Marking one failed removes it as an obstacle, so the plan is checked
    again until every solved ribbon passes."""
    while True:
        report = verify_plan(problem, plan)
        broken = {r.name: r.violations[0] for r in report.ribbons if r.violations}
        if not broken:
            return plan
        for name, violation in broken.items():
            log.error("planner bug: ribbon %s fails verification: %s", name, violation.message)
        plan = replace(
            plan,
            ribbons=tuple(
                replace(
                    r,
                    status=FAILED,
                    reason=f"failed verification: rule {broken[r.name].rule} "
                    f"({broken[r.name].rule_name}): {broken[r.name].message}",
                )
                if r.name in broken
                else r
                for r in plan.ribbons
            ),
        )
