"""``ribbonplan design``: the dwell groups placed from the dose, then planned and proven.

A scenario with a ``design`` block and no ribbons (FORMATS.md, "Design") is designed in
rounds:

1. **Candidates** (:mod:`.candidates`): flat dwell groups just under the implant surface
   beside each tumour, tangent to it and heading for the entry face, each at the least depth
   that keeps the clearance, the design's margin and the printable wall; the tumours'
   candidates are made through :func:`ribbonplan.parallel.map_ordered`.
2. **Choice** (:mod:`.select`): the dwell-time LP of ``ribbonplan dose`` over every
   candidate's dwell lines picks the groups one at a time, the most useful first, each
   taking its loaded lines, until the design's most ribbons are placed or no other candidate
   would get time.
3. **Routing** (:mod:`.rounds`): the chosen groups become the ribbons of an ordinary
   scenario, planned by :func:`ribbonplan.starts.plan_starts` (RRT + SQP from
   :data:`STARTS` seeds, through ``map_ordered``; the best verified plan kept). A ribbon no
   start routes is dropped, and its candidate leaves the pool for the next round.
4. **Dose**: ``ribbonplan dose`` on the routed plan; a ribbon that gets no time is dropped
   and the dose made again, so that every placed ribbon carries dwell time.

Rounds repeat while a ribbon could not be routed (at most :data:`ROUNDS`); the design with
the best V100 (then the least normal tissue at the prescription) is kept. The result depends
on the scenario, the seed and the settings, never on the workers or the scheduler (as long
as no RRT time limit binds). Lengths mm, times s, doses Gy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ribbonplan.dose import load_source
from ribbonplan.dose.kernel import DwellKernel
from ribbonplan.errors import InputError
from ribbonplan.evaluation.dose import DEFAULT_MIN_V100, DoseOptions, DoseResult, check_options
from ribbonplan.evaluation.structures import Structures, structures
from ribbonplan.parallel import check_workers, map_ordered
from ribbonplan.planning.rrt import RRTSettings
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.schema import Scenario
from ribbonplan.starts import problem_of

from .candidates import Candidate, tumour_candidates
from .checks import check_design
from .rounds import RoundOutcome, design_round

#: Starts (RRT seeds) of every routing.
STARTS = 4
#: Most rounds of choice and routing.
ROUNDS = 3


@dataclass(frozen=True, kw_only=True)
class DesignOptions:
    """How ``ribbonplan design`` plans (the design block says what it may place).

    Attributes:
        seed: the RRT seed of the first start (the starts use ``seed .. seed + STARTS - 1``).
        time_limit: RRT seconds per ribbon and start.
        workers: processes on this machine (None: every core; 1: in this process).
        scheduler: a Dask scheduler's address to run the tasks on instead.
        min_v100: the least V100 (fraction) acceptable when organ limits bind.
    """

    seed: int = 0
    time_limit: float = 30.0
    workers: int | None = 1
    scheduler: str | None = None
    min_v100: float = DEFAULT_MIN_V100


@dataclass(frozen=True)
class DesignResult:
    """What :func:`design` made.

    Attributes:
        problem: the designed scenario, built (its ribbons the placed groups).
        plan: its verified plan, every ribbon solved.
        dose: its dose (``ribbonplan dose`` at the design's prescription and source).
        report: the candidates tried, the groups chosen and why, round by round.
    """

    problem: Problem
    plan: Plan
    dose: DoseResult
    report: dict[str, Any]


def dose_options(problem: Problem, min_v100: float = DEFAULT_MIN_V100) -> DoseOptions:
    """The dose options of the scenario's design block (``ribbonplan dose``'s otherwise)."""
    block = problem.scenario.design
    return DoseOptions(
        source=block.source,
        prescription=block.prescription,
        air_kerma=block.air_kerma,
        min_v100=min_v100,
    )


@dataclass(frozen=True)
class CandidateTask:
    """One tumour's candidates, as sent to a worker."""

    scenario: Scenario
    source: Path | None
    tumour: int
    surface: np.ndarray
    normals: np.ndarray


def candidates_of(task: CandidateTask) -> list[Candidate]:
    """One tumour's candidates (in whatever process holds the task)."""
    problem = problem_of(task.scenario, task.source)
    design_block = problem.scenario.design
    return tumour_candidates(problem, design_block, task.tumour, task.surface, task.normals)


def make_candidates(problem: Problem, found: Structures, options: DesignOptions) -> list[Candidate]:
    """Every tumour's candidates, through :func:`map_ordered`.

    Raises:
        InputError: naming the tumour no dwell group fits beside.
    """
    tasks = [
        CandidateTask(problem.scenario, problem.source, k, found.mucosa, found.mucosa_normals)
        for k in range(len(problem.tumors))
    ]
    per_tumour = map_ordered(candidates_of, tasks, options.workers, options.scheduler)
    for k, found_here in enumerate(per_tumour):
        if not found_here:
            raise InputError(
                f"tumors[{k}]",
                "no dwell group fits under the implant surface within reach of it "
                "(12 mm): the implant does not come near enough, or is too thin there",
            )
    return [candidate for found_here in per_tumour for candidate in found_here]


def design(
    problem: Problem,
    options: DesignOptions | None = None,
    progress: Callable[[str], None] | None = None,
) -> DesignResult:
    """Design ``problem`` (module docstring); ``progress`` is told of each step.

    Raises:
        InputError: the design block or the scenario cannot be designed (naming the field),
            ``workers`` is below 1 or above the cores, ``min_v100`` is not a fraction, the
            seed or time limit is not one the RRT takes (naming ``options``), or no ribbon
            could be placed and routed.
    """
    options = options or DesignOptions()
    say = progress or (lambda _text: None)
    if options.scheduler is None:
        check_workers(options.workers)
    check_design(problem)
    dosing = dose_options(problem, options.min_v100)
    check_options(dosing)
    try:
        rrt = RRTSettings(seed=options.seed, time_limit=options.time_limit)
    except ValueError as error:  # it names the setting, as plan's options do
        raise InputError("options", str(error)) from None
    found = structures(problem)
    candidates = make_candidates(problem, found, options)
    say(f"{len(candidates)} candidate groups beside {len(problem.tumors)} tumours")
    empty = np.zeros((0, 3))
    kernel = DwellKernel(load_source(dosing.source), empty, empty, dosing.air_kerma)
    pool, outcomes = list(range(len(candidates))), []
    for index in range(ROUNDS):
        outcome = design_round(
            problem,
            found,
            candidates,
            pool,
            kernel,
            dosing,
            rrt,
            STARTS,
            (options.workers, options.scheduler),
        )
        outcomes.append(outcome)
        say(f"round {index + 1}: {outcome.summary()}")
        pool = [k for k in pool if k not in outcome.unroutable]
        if not outcome.unroutable or not pool:
            break
    best = _best(outcomes)
    if best is None:
        raise InputError("design", "no dwell group could be placed, routed and loaded")
    report = design_report(candidates, outcomes, best)
    return DesignResult(best.designed.problem, best.designed.plan, best.designed.dose, report)


def _best(outcomes: list[RoundOutcome]) -> RoundOutcome | None:
    """The round with the best design (the first of equals), or None."""
    made = [o for o in outcomes if o.designed is not None]
    return min(made, key=lambda o: o.designed.key) if made else None


def design_report(
    candidates: list[Candidate], outcomes: list[RoundOutcome], best: RoundOutcome
) -> dict[str, Any]:
    """The report of the candidates tried, the groups chosen and why, and the round kept."""
    return {
        "candidates": [
            {
                "index": k,
                "tumour": c.tumour,
                "depth": c.depth,
                "dwell_length": c.dwell_length,
                "lines": c.lines,
                "start": [float(v) for v in c.start[:3, 3]],
                "tangent": [float(v) for v in c.start[:3, 0]],
                "binormal": [float(v) for v in c.start[:3, 2]],
            }
            for k, c in enumerate(candidates)
        ],
        "rounds": [o.log | {"summary": o.summary()} for o in outcomes],
        "kept_round": outcomes.index(best),
        "how": "each choice: the candidate the dwell-time LP gave the most time of the pool, "
        "its loaded lines as the ribbon's channels; pushed_out: the candidates that would "
        "come too close to it; not_routed: ribbons no start of the RRT + SQP planned; "
        "unloaded: ribbons the final dose gave no time",
    }
