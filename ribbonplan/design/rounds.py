"""One round of ``ribbonplan design``: choose the groups from the pool, route them, dose them
(see :mod:`ribbonplan.design`). Lengths mm, times s, doses Gy."""

from __future__ import annotations

import string
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from ribbonplan.dose.kernel import DwellKernel
from ribbonplan.errors import ScenarioError
from ribbonplan.evaluation.dose import DoseOptions, DoseResult, plan_dose
from ribbonplan.evaluation.structures import Structures
from ribbonplan.geometry.ribbon import RibbonSpec
from ribbonplan.planning.rrt import RRTSettings
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.starts import plan_starts
from ribbonplan.status import SOLVED

from .candidates import Candidate
from .scenario import designed_problem, without_ribbons
from .select import Group, choose_groups


@dataclass(frozen=True)
class Designed:
    """A routed and dosed design: the designed scenario, its plan (every ribbon solved) and
    its dose (every ribbon with dwell time)."""

    problem: Problem
    plan: Plan
    dose: DoseResult

    @property
    def key(self) -> tuple[float, float]:
        """What ranks designs, the better first: V100 (higher), then the normal tissue at
        the prescription (lower)."""
        report = self.dose.report
        return (-report["statistics"]["all"]["V100"], report["normal_tissue"]["V100_cc"])


@dataclass(frozen=True)
class RoundOutcome:
    """What one round made.

    Attributes:
        designed: the routed and dosed design, or None when no group was chosen or routed.
        unroutable: candidates whose ribbon no start routed.
        log: the round's record for the design report.
    """

    designed: Designed | None
    unroutable: set[int] = field(default_factory=set)
    log: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        """One line on the round."""
        not_routed = f", {len(self.unroutable)} not routed" if self.unroutable else ""
        if self.designed is None:
            return "no group placed" + not_routed
        report = self.designed.dose.report
        return (
            f"{len(self.designed.problem.ribbons)} ribbons placed, V100 "
            f"{report['statistics']['all']['V100']:.1%}, normal tissue "
            f"{report['normal_tissue']['V100_cc']:.1f} cm^3 at the prescription" + not_routed
        )


def ribbon_specs(candidates: Sequence[Candidate], groups: Sequence[Group]) -> list[RibbonSpec]:
    """The groups as ribbons, named by tumour (``t1a``, ``t1b``, ... for the first tumour)."""
    specs, count = [], {}
    for group in groups:
        candidate = candidates[group.candidate]
        k = count.get(candidate.tumour, 0)
        count[candidate.tumour] = k + 1
        name = f"t{candidate.tumour + 1}{string.ascii_lowercase[k % 26]}"
        specs.append(candidate.spec(name, group.first, group.channels))
    return specs


def design_round(
    problem: Problem,
    found: Structures,
    candidates: Sequence[Candidate],
    pool: Sequence[int],
    kernel: DwellKernel,
    dosing: DoseOptions,
    rrt: RRTSettings,
    starts: int,
    parallel: tuple[int | None, str | None],
) -> RoundOutcome:
    """Choose groups from the candidates ``pool`` (indices), route them from ``starts``
    RRT seeds (``parallel``: workers and scheduler) and dose them."""
    offered = [candidates[k] for k in pool]
    most = problem.scenario.design.max_ribbons
    groups, choices = choose_groups(problem, found, offered, kernel, dosing, most)
    groups = [replace(g, candidate=pool[g.candidate]) for g in groups]
    log: dict[str, Any] = {
        "choices": [
            c | {key: _global(pool, c[key]) for key in ("candidate", "pushed_out", "narrowed")}
            for c in choices
        ]
    }
    if not groups:
        return RoundOutcome(None, set(), log)
    specs = ribbon_specs(candidates, groups)
    owner = {spec.name: group.candidate for spec, group in zip(specs, groups, strict=True)}
    try:
        placed = designed_problem(problem, specs)
    except ScenarioError as error:  # a placement the loader refuses: a bug, said plainly
        log["refused"] = str(error)
        return RoundOutcome(None, set(), log)
    plan, _ = plan_starts(placed, starts, rrt=rrt, workers=parallel[0], scheduler=parallel[1])
    failed = {r.name for r in plan.ribbons if r.status != SOLVED}
    log |= {"ribbons": [spec.name for spec in specs], "not_routed": sorted(failed)}
    designed = dosed(placed, plan, failed, dosing, log)
    return RoundOutcome(designed, {owner[name] for name in failed}, log)


def _global(pool: Sequence[int], local: int | list[int]) -> int | list[int]:
    """Indices into the pool as indices of the candidates."""
    return pool[local] if isinstance(local, int) else [pool[k] for k in local]


def dosed(
    placed: Problem, plan: Plan, drop: set[str], dosing: DoseOptions, log: dict[str, Any]
) -> Designed | None:
    """The design without the ribbons ``drop`` and without every ribbon that then gets no
    dwell time (dosed again until none is left without), or None when no ribbon is left."""
    unloaded: list[str] = []
    while True:
        log["unloaded"] = unloaded
        if {spec.name for spec in placed.ribbons} <= drop:
            return None
        problem = without_ribbons(placed, drop) if drop else placed
        kept = replace(plan, ribbons=tuple(r for r in plan.ribbons if r.name not in drop))
        dose = plan_dose(problem, kept, dosing)
        loaded = {d.ribbon for d in dose.dwells.dwells if d.time > 0}
        empty = {spec.name for spec in problem.ribbons} - loaded
        if not empty:
            return Designed(problem, kept, dose)
        unloaded += sorted(empty)
        drop = drop | empty
