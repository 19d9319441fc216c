"""The dense verifier: does a plan obey every rule of the plan contract (``FORMATS.md``)?

Each solved ribbon is re-integrated from its controls and swept densely (cross-sections at
most :data:`~ribbonplan.tolerances.VERIFY_SAMPLE_SPACING` apart, dwell segment included) into
a closed tube mesh; the tube is checked against the implant's extended boundary, every
obstacle and every other solved ribbon with coal's BVH queries. This shares the kinematics
with the planner but none of its collision approximations. Lengths are millimetres, angles
radians; tolerances are those of :mod:`ribbonplan.tolerances`.

Rules (numbered as in ``FORMATS.md``; rule 0 is that the plan matches the scenario):
0 the plan's ribbons are the scenario's, with the same channels, width, thickness, dwell;
1 ``poses[0]`` is the start pose; 2 every step follows the kinematic model; 3 step bounds;
4 total curvature and torsion; 5 inside the implant with clearance; 6 clear of obstacles;
7 clear of other solved ribbons; 8 the entry rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from ribbonplan.geometry.collision import near_contacts, solid_distance
from ribbonplan.geometry.ribbon import (
    TUBE_FACES_PER_GAP,
    RibbonSpec,
    cross_section_corners,
    dense_sweep,
    sweep_counts,
    tube_mesh,
)
from ribbonplan.geometry.solids import Solid, mesh_solid
from ribbonplan.kinematics import propagate
from ribbonplan.limits import check_work
from ribbonplan.plans import Plan, RibbonPlan, shape_mismatches
from ribbonplan.problem import Problem
from ribbonplan.schema import Limits
from ribbonplan.status import SOLVED
from ribbonplan.tolerances import (
    DISTANCE_TOLERANCE,
    POSE_TOLERANCE,
    RELATIVE_BOUND_TOLERANCE,
    VERIFY_SAMPLE_SPACING,
    verifier_floor,
)

RULES = {
    0: "matches scenario",
    1: "start pose",
    2: "kinematics",
    3: "step bounds",
    4: "totals",
    5: "implant",
    6: "obstacles",
    7: "other ribbons",
    8: "entry",
}

DWELL_STEP = -1  # the step index reported for the dwell segment


@dataclass(frozen=True)
class Violation:
    """One broken rule.

    Attributes:
        rule: rule number (see :data:`RULES`).
        ribbon: the ribbon's name.
        step: the step where it happens (``-1`` the dwell segment), ``None`` for the ribbon.
        message: what is wrong, with the numbers.
    """

    rule: int
    ribbon: str
    step: int | None
    message: str

    @property
    def rule_name(self) -> str:
        """The rule's short name."""
        return RULES[self.rule]


@dataclass(frozen=True)
class RibbonReport:
    """What the verifier found for one ribbon (figures in mm and rad; ``nan`` if unchecked).

    Attributes:
        name, status: the plan's ribbon name and status.
        steps: number of steps T.
        length: curve length, the sum of step lengths (mm).
        total_curvature, total_torsion: sums of |turn| and |twist| angles (rad).
        clearance_implant: least distance to the implant's extended boundary (negative outside).
        clearance_obstacles: least signed distance to any obstacle (inf when there are none).
        clearance_ribbons: least distance to another solved ribbon (inf when there are none).
        violations: every broken rule.
    """

    name: str
    status: str
    steps: int
    length: float
    total_curvature: float
    total_torsion: float
    clearance_implant: float = math.nan
    clearance_obstacles: float = math.inf
    clearance_ribbons: float = math.inf
    violations: tuple[Violation, ...] = ()

    @property
    def valid(self) -> bool:
        """True when the ribbon is failed (nothing to check) or breaks no rule."""
        return not self.violations


@dataclass(frozen=True)
class VerificationReport:
    """The verdict on a whole plan."""

    ribbons: tuple[RibbonReport, ...]
    plan_violations: tuple[Violation, ...] = ()

    @property
    def valid(self) -> bool:
        """True exactly when every solved ribbon is valid and the plan matches the scenario."""
        return not self.plan_violations and all(report.valid for report in self.ribbons)

    @property
    def violations(self) -> list[Violation]:
        """Every violation, plan-level first."""
        return list(self.plan_violations) + [v for r in self.ribbons for v in r.violations]

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON data (``ribbonplan verify --json``): the verdict, each ribbon's
        figures (mm, rad; an infinite clearance, nothing near, as None) and every violation."""

        def finite(value: float) -> float | None:
            return value if math.isfinite(value) else None

        ribbons = [
            {
                "name": r.name,
                "status": r.status,
                "valid": r.valid,
                "steps": r.steps,
                "length": r.length,
                "total_curvature": r.total_curvature,
                "total_torsion": r.total_torsion,
                "clearance_implant": finite(r.clearance_implant),
                "clearance_obstacles": finite(r.clearance_obstacles),
                "clearance_ribbons": finite(r.clearance_ribbons),
            }
            for r in self.ribbons
        ]
        violations = [
            {
                "rule": v.rule,
                "rule_name": v.rule_name,
                "ribbon": v.ribbon,
                "step": v.step,
                "message": v.message,
            }
            for v in self.violations
        ]
        return {"valid": self.valid, "ribbons": ribbons, "violations": violations}


@dataclass
class _Sweep:
    """A solved ribbon's dense tube and the step index of each tube face and vertex."""

    spec: RibbonSpec
    tube: trimesh.Trimesh
    solid: Solid
    face_step: np.ndarray
    vertex_step: np.ndarray
    violations: list[Violation] = field(default_factory=list)


def verify_plan(problem: Problem, plan: Plan) -> VerificationReport:
    """Check every solved ribbon of ``plan`` against every rule; see the module docstring."""
    plan_violations = scenario_violations(problem, plan)
    checked = [r for r in plan.ribbons if r.status == SOLVED and _known(problem, r)]
    longest = _longest_swept_step(problem.limits)
    _check_sweep_work(checked, longest)
    sweeps = {r.name: _sweep(problem.ribbon(r.name), r, longest) for r in checked}
    for ribbon in checked:
        sweep = sweeps[ribbon.name]
        sweep.violations += _check_kinematics(problem, sweep.spec, ribbon)
        sweep.violations += _check_entry(problem, sweep.spec, ribbon)
    implant = _check_implant(problem, sweeps)
    obstacles = _check_obstacles(problem, sweeps)
    between = _check_between_ribbons(problem, sweeps)
    reports = []
    for ribbon in plan.ribbons:
        sweep = sweeps.get(ribbon.name)
        reports.append(_report(ribbon, sweep, implant, obstacles, between))
    return VerificationReport(tuple(reports), tuple(plan_violations))


def _known(problem: Problem, ribbon: RibbonPlan) -> bool:
    return any(spec.name == ribbon.name for spec in problem.ribbons)


def scenario_violations(problem: Problem, plan: Plan) -> list[Violation]:
    """Rule 0: the plan's ribbons are the scenario's, once each, with its channels, width,
    thickness and dwell length."""
    found: list[Violation] = []
    names = [ribbon.name for ribbon in plan.ribbons]
    for spec in problem.ribbons:
        if spec.name not in names:
            found.append(Violation(0, spec.name, None, "the plan has no ribbon of this name"))
    for ribbon in plan.ribbons:
        if not _known(problem, ribbon):
            found.append(Violation(0, ribbon.name, None, "the scenario has no ribbon of this name"))
            continue
        for label, planned, wanted in shape_mismatches(ribbon, problem.ribbon(ribbon.name)):
            found.append(
                Violation(0, ribbon.name, None, f"{label} is {planned}, the scenario's {wanted}")
            )
    if len(set(names)) != len(names):
        found.append(Violation(0, "", None, "a ribbon name appears twice in the plan"))
    return found


#: A step longer than this many ``max_step`` breaks rule 3 by far; it is swept only over that
#: length (and never more than 10^4 cross-sections), so that a wild plan costs no more than a
#: long one. Rule 3 reports it; rules 5-8 see its first part only.
SWEPT_STEP_FACTOR = 10.0


def _longest_swept_step(limits: Limits) -> float:
    """The longest step (mm) swept over its whole length (see :data:`SWEPT_STEP_FACTOR`)."""
    return min(1e4 * VERIFY_SAMPLE_SPACING, SWEPT_STEP_FACTOR * limits.max_step)


def _swept_steps(ribbon: RibbonPlan, longest: float) -> np.ndarray:
    """The steps ``(s, k, w)`` as swept: lengths clipped to ``longest`` (mm)."""
    steps = ribbon.steps
    lengths = np.clip(steps[:, 0], -longest, longest)
    return np.column_stack([lengths, steps[:, 1:]])


def _check_sweep_work(ribbons: list[RibbonPlan], longest: float) -> None:
    """Refuse, before sweeping, a plan whose sweep is past the ``sweep_samples`` work limit
    (:mod:`ribbonplan.limits`; the memory of a cross-section is in README.md's table of the
    work limits)."""
    spacing = VERIFY_SAMPLE_SPACING
    total = sum(2 + int(sweep_counts(_swept_steps(r, longest), spacing).sum()) for r in ribbons)
    check_work(
        "sweep_samples",
        total,
        "ribbons",
        f"cross-sections to sweep (one every {VERIFY_SAMPLE_SPACING} mm of the solved ribbons)",
        "fewer or shorter steps",
    )


def _sweep(spec: RibbonSpec, ribbon: RibbonPlan, longest: float) -> _Sweep:
    counted = _swept_steps(ribbon, longest)
    sweep = dense_sweep(spec, ribbon.poses, counted, VERIFY_SAMPLE_SPACING)
    tube = tube_mesh(sweep.poses, spec.width, spec.thickness)
    gap_step = sweep.step
    caps = [DWELL_STEP, DWELL_STEP, gap_step[-1], gap_step[-1]]
    face_step = np.concatenate([np.repeat(gap_step, TUBE_FACES_PER_GAP), caps])
    # Corner vertices first (4 per cross-section), then the side-quad centres (4 per gap).
    section_step = np.concatenate([[DWELL_STEP], gap_step])
    vertex_step = np.concatenate([np.repeat(section_step, 4), np.repeat(gap_step, 4)])
    return _Sweep(spec, tube, mesh_solid(tube), face_step, vertex_step)


def _check_kinematics(problem: Problem, spec: RibbonSpec, ribbon: RibbonPlan) -> list[Violation]:
    """Rules 1-4: start pose, step model, per-step bounds, totals."""
    found: list[Violation] = []
    name = ribbon.name
    if len(ribbon.poses) == 0:
        return [Violation(1, name, None, "a solved ribbon has no poses")]
    start_error = float(np.max(np.abs(ribbon.poses[0] - spec.start)))
    if start_error > POSE_TOLERANCE:
        found.append(
            Violation(1, name, 0, f"poses[0] differs from the start pose by {start_error:.3g}")
        )
    steps = ribbon.steps
    if len(steps) == 0:
        return found
    predicted = propagate(ribbon.poses[:-1], steps)
    error = np.max(np.abs(predicted - ribbon.poses[1:]), axis=(1, 2))
    for t in np.flatnonzero(error > POSE_TOLERANCE):
        found.append(Violation(2, name, int(t), f"pose {t + 1} is {error[t]:.3g} off its control"))
    limits = problem.limits
    return found + _check_step_bounds(limits, ribbon) + _check_totals(limits, ribbon)


def _check_step_bounds(limits: Limits, ribbon: RibbonPlan) -> list[Violation]:
    """Rule 3: every step's length (mm), curvature and torsion (1/mm) within its bound."""
    grow = 1.0 + RELATIVE_BOUND_TOLERANCE
    length, (kappa, tau) = ribbon.steps[:, 0], ribbon.curvatures()
    bad_length = (length <= 0) | (length > limits.max_step * grow)
    found = [
        Violation(
            3,
            ribbon.name,
            int(t),
            f"step length {length[t]:.6g} mm is outside (0, {limits.max_step}]",
        )
        for t in np.flatnonzero(bad_length)
    ]
    for values, bound, what in (
        (kappa, limits.max_curvature, "curvature"),
        (tau, limits.max_torsion, "torsion"),
    ):
        found += [
            Violation(3, ribbon.name, int(t), f"|{what}| {abs(values[t]):.6g} exceeds {bound} 1/mm")
            for t in np.flatnonzero(np.abs(values) > bound * grow)
        ]
    return found


def _check_totals(limits: Limits, ribbon: RibbonPlan) -> list[Violation]:
    """Rule 4: total curvature and total torsion (rad) within their bounds."""
    grow = 1.0 + RELATIVE_BOUND_TOLERANCE
    totals = ribbon.totals()
    return [
        Violation(4, ribbon.name, None, f"total {what} {total:.6g} rad exceeds {bound}")
        for total, bound, what in (
            (totals.total_curvature, limits.max_total_curvature, "curvature"),
            (totals.total_torsion, limits.max_total_torsion, "torsion"),
        )
        if total > bound * grow
    ]


def _check_entry(problem: Problem, spec: RibbonSpec, ribbon: RibbonPlan) -> list[Violation]:
    """Rule 8: the last pose on the entry plane, its cross-section inside, tangent outward."""
    if len(ribbon.poses) == 0:
        return []
    entry, last = problem.entry, ribbon.poses[-1]
    step = len(ribbon.poses) - 2
    found: list[Violation] = []
    offset = float(entry.plane_offset(last[:3, 3]))
    if abs(offset) > DISTANCE_TOLERANCE:
        found.append(
            Violation(8, ribbon.name, step, f"the last pose is {offset:.4f} mm off the entry plane")
        )
    margin = float(
        entry.inside_margin(cross_section_corners(last, spec.width, spec.thickness)).min()
    )
    if margin < verifier_floor(problem.clearance):
        found.append(
            Violation(
                8,
                ribbon.name,
                step,
                f"the last cross-section is {margin:.4f} mm "
                f"inside the entry region's edge, less than {problem.clearance}",
            )
        )
    cosine = float(last[:3, 0] @ entry.normal)
    angle = float(entry.exit_angle(last[:3, 0]))
    if cosine <= 0 or angle > entry.max_exit_angle * (1 + RELATIVE_BOUND_TOLERANCE):
        found.append(
            Violation(
                8,
                ribbon.name,
                step,
                f"the last tangent is {angle:.4f} rad from "
                f"the entry normal (at most {entry.max_exit_angle:.4f}, pointing out)",
            )
        )
    return found


def _contact_violations(
    sweep: _Sweep, faces: np.ndarray, distance: np.ndarray, need: float, rule: int, what: str
) -> None:
    """Record, per step, the least distance of the tube faces closer than ``need``."""
    close = distance < verifier_floor(need)
    steps = sweep.face_step[faces[close]]
    for step in np.unique(steps):
        least = float(distance[close][steps == step].min())
        text = "intersects" if least <= 0 else f"is {least:.4f} mm from"
        sweep.violations.append(
            Violation(rule, sweep.spec.name, int(step), f"{text} {what} (clearance {need})")
        )


def _check_implant(problem: Problem, sweeps: dict[str, _Sweep]) -> dict[str, float]:
    """Rule 5; returns each ribbon's least clearance to the extended implant boundary."""
    if not sweeps:
        return {}
    boundary = problem.extended_implant
    boundary_solid = problem.wall
    least: dict[str, float] = {}
    for name, sweep in sweeps.items():
        inside = boundary.contains(sweep.tube.vertices)
        if not inside.all():
            outside = np.flatnonzero(~inside)
            for step in np.unique(sweep.vertex_step[outside]):
                sweep.violations.append(Violation(5, name, int(step), "leaves the implant"))
            least[name] = float(
                trimesh.proximity.signed_distance(boundary, sweep.tube.vertices[outside]).min()
            )
            continue
        faces, _, distance = near_contacts(sweep.solid, boundary_solid, problem.clearance)
        _contact_violations(sweep, faces, distance, problem.clearance, 5, "the implant wall")
        least[name] = solid_distance(sweep.solid, boundary_solid)
    return least


def _check_obstacles(problem: Problem, sweeps: dict[str, _Sweep]) -> dict[str, float]:
    """Rule 6; returns each ribbon's least signed distance to any obstacle."""
    least = dict.fromkeys(sweeps, math.inf)
    for obstacle in problem.obstacles:
        for solid in obstacle.solids:
            for name, sweep in sweeps.items():
                faces, _, distance = near_contacts(sweep.solid, solid, problem.clearance)
                _contact_violations(sweep, faces, distance, problem.clearance, 6, obstacle.label)
                gap = solid_distance(sweep.solid, solid)
                if solid.is_mesh and gap > 0 and _nested(sweep.tube, obstacle.mesh):
                    sweep.violations.append(
                        Violation(6, name, None, f"lies inside {obstacle.label}")
                    )
                    gap = -gap
                least[name] = min(least[name], gap)
    return least


def _check_between_ribbons(problem: Problem, sweeps: dict[str, _Sweep]) -> dict[str, float]:
    """Rule 7; returns each ribbon's least distance to another solved ribbon."""
    least = dict.fromkeys(sweeps, math.inf)
    names = list(sweeps)
    for i, first in enumerate(names):
        for second in names[i + 1 :]:
            a, b = sweeps[first], sweeps[second]
            faces_a, faces_b, distance = near_contacts(a.solid, b.solid, problem.clearance)
            _contact_violations(a, faces_a, distance, problem.clearance, 7, f"ribbon {second}")
            _contact_violations(b, faces_b, distance, problem.clearance, 7, f"ribbon {first}")
            gap = solid_distance(a.solid, b.solid)
            if gap > 0 and _nested(a.tube, b.tube):
                for sweep, other in ((a, second), (b, first)):
                    sweep.violations.append(
                        Violation(
                            7,
                            sweep.spec.name,
                            None,
                            f"one of it and ribbon {other} holds the other",
                        )
                    )
                gap = -gap
            least[first], least[second] = min(least[first], gap), min(least[second], gap)
    return least


def _nested(first: trimesh.Trimesh, second: trimesh.Trimesh) -> bool:
    """Whether one of two closed meshes whose surfaces do not meet lies inside the other."""
    return bool(second.contains(first.vertices[:1])[0] or first.contains(second.vertices[:1])[0])


def _report(
    ribbon: RibbonPlan,
    sweep: _Sweep | None,
    implant: dict[str, float],
    obstacles: dict[str, float],
    between: dict[str, float],
) -> RibbonReport:
    figures = dict(name=ribbon.name, status=ribbon.status, **ribbon.totals()._asdict())
    if sweep is None:
        return RibbonReport(**figures)
    ordered = sorted(sweep.violations, key=lambda v: (v.rule, -2 if v.step is None else v.step))
    return RibbonReport(
        **figures,
        clearance_implant=implant[ribbon.name],
        clearance_obstacles=obstacles[ribbon.name],
        clearance_ribbons=between[ribbon.name],
        violations=tuple(ordered),
    )
