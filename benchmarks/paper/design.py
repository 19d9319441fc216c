"""The ``design`` experiment: the paper's question in the clinic's terms. Where do ribbons
help, when the dwell groups are placed from the dose instead of by hand?

On design-fig8, design-oar and a design version of implant-crowded (its implant and
tumours, no dwell groups, the design block of design-fig8 with its 10 mm dwell segments),
``ribbonplan design`` with ribbons (the block's 1..6 channels per group, at most 8 groups)
and with single channels only (``channels: [1, 1]``, at most 36: as many groups as fit);
beside them the hand-placed groups of implant-fig8, implant-oar and implant-crowded, planned
by the pipeline and dosed at ``ribbonplan dose``'s defaults. Each design is timed on one core
(the experiment's process, pinned). Doses Gy, volumes cm^3, times s.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

from benchmarks.stages import full_pipeline
from ribbonplan.design import DesignOptions, design
from ribbonplan.evaluation.dose import DoseOptions, plan_dose
from ribbonplan.io.scenario import build_problem, load_scenario
from ribbonplan.problem import Problem
from ribbonplan.schema import Scenario
from ribbonplan.status import SOLVED
from ribbonplan.verifier import verify_plan

from .clinic import records_clean

#: Each design scenario and the hand-placed scenario beside it.
PAIRS = (
    ("design-fig8", "implant-fig8"),
    ("design-oar", "implant-oar"),
    ("design-crowded", "implant-crowded"),
)
#: The single-channel design: one channel per group, as many groups as fit.
SINGLE = {"channels": [1, 1], "max_ribbons": 36}


def crowded_design() -> Problem:
    """implant-crowded's implant and tumours with design-fig8's design block (10 mm dwell
    segments, as implant-crowded's) and no ribbons."""
    document = load_scenario("implant-crowded").scenario.model_dump(mode="json", exclude_none=True)
    block = load_scenario("design-fig8").scenario.design.model_dump(mode="json")
    document.pop("ribbons")
    document |= {"name": "design-crowded", "design": block | {"dwell_length": 10.0}}
    return build_problem(Scenario.model_validate(document), None)


def with_block(problem: Problem, changes: dict[str, Any]) -> Problem:
    """``problem`` with its design block changed."""
    document = problem.scenario.model_dump(mode="json", exclude_none=True)
    document["design"] |= changes
    return replace(problem, scenario=Scenario.model_validate(document))


def summary(problem: Problem, plan, dose, seconds: float) -> dict[str, Any]:
    """One case's figures: validity, ribbons, channels, the dose's report, the time."""
    document = dose.to_dict()
    loading = document["loading"]
    return {
        "valid": verify_plan(problem, plan).valid,
        "solved": sum(r.status == SOLVED for r in plan.ribbons),
        "ribbons": len(plan.ribbons),
        "channels_per_ribbon": [spec.channels for spec in problem.ribbons],
        "statistics": document["statistics"]["all"],
        "normal_tissue": document["normal_tissue"],
        "mucosa": document["mucosa"],
        "indices": document["indices"],
        "organs": document["organs"],
        "loading": {k: v for k, v in loading.items() if k != "unloaded_channels"},
        "ribbons_without_time": sorted(
            {spec.name for spec in problem.ribbons}
            - {d.ribbon for d in dose.dwells.dwells if d.time > 0}
        ),
        "total_time": document["total_time"],
        "seconds": seconds,
    }


def design_case(problem: Problem, options: DesignOptions) -> dict[str, Any]:
    """A design of ``problem``, summarised (or the error that refused it)."""
    started = time.perf_counter()
    try:
        result = design(problem, options)
    except Exception as error:  # recorded as the case's outcome
        return {"error": str(error), "seconds": time.perf_counter() - started}
    seconds = time.perf_counter() - started
    return summary(result.problem, result.plan, result.dose, seconds) | {
        "rounds": len(result.report["rounds"])
    }


def hand_case(name: str, seed: int, time_limit: float) -> dict[str, Any]:
    """The hand-placed groups of ``name``, planned by the pipeline and dosed."""
    problem = load_scenario(name)
    started = time.perf_counter()
    plan = full_pipeline(problem, seed, time_limit).plan
    dose = plan_dose(problem, plan, DoseOptions())
    return summary(problem, plan, dose, time.perf_counter() - started)


def design_experiment(config: Any) -> dict[str, Any]:
    """The experiment of the module docstring."""
    seed = config.seeds[0]
    options = DesignOptions(seed=seed, time_limit=config.time_limit)
    cases = []
    for design_name, hand_name in PAIRS:
        problem = (
            crowded_design() if design_name == "design-crowded" else load_scenario(design_name)
        )
        for method, block in (("ribbons", {}), ("single channels", SINGLE)):
            chosen = with_block(problem, block) if block else problem
            cases.append(
                {"scenario": design_name, "method": method, **design_case(chosen, options)}
            )
        cases.append(
            {
                "scenario": hand_name,
                "method": "hand-placed",
                **hand_case(hand_name, seed, config.time_limit),
            }
        )
    return {
        "scenario": ", ".join(name for pair in PAIRS for name in pair),
        "settings": {"seed": seed, "time_limit": config.time_limit, "single": SINGLE},
        "cases": records_clean(cases),
    }
