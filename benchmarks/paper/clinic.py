"""The ``clinic`` experiment: ``ribbonplan dose`` judged as a physicist judges a plan.

For implant-fig8 (the demo) and implant-oar (a rectum and a bladder with D2cc limits), each
planned by the pipeline from the first seed: the dose at ``ribbonplan dose``'s defaults
(with its robustness table), with no modulation restriction (point-source loading), and with
the tumour terms alone (the LP of earlier versions, without normal tissue and mucosa); for
implant-oar also its rectum limit cut to 3.5 Gy, which the defaults refuse. Then the whole
``ribbonplan dose`` command, and ``dose --robustness``, as a user times them: fresh
processes on one pinned core, the median of :data:`REPEATS` runs and the largest resident
memory. Doses Gy, volumes cm^3, times s.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from benchmarks import records
from benchmarks.one_core import timed_process
from benchmarks.stages import full_pipeline
from ribbonplan.dose.optimize import Weights
from ribbonplan.evaluation.dose import DoseOptions, plan_dose
from ribbonplan.io.plan import write_plan
from ribbonplan.io.scenario import load_scenario
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.schema import Scenario

#: The scenarios, planned from the first seed.
SCENARIOS = ("implant-fig8", "implant-oar")
#: The variants of the objective: name -> the weights' changes from the defaults.
VARIANTS = {
    "defaults": {},
    "no modulation": {"modulation": 0.0},
    "tumour terms alone": {"normal": 0.0, "mucosa": 0.0, "modulation": 0.0, "hot": 0.01},
}
#: implant-oar's rectum limit in the case the defaults refuse (Gy).
TIGHT_RECTUM = 3.5
#: Runs of each timed command.
REPEATS = 3


def dose_case(problem: Problem, plan: Plan, options: DoseOptions) -> dict[str, Any]:
    """The report of one dose: ``dose.json``'s figures, the LP's, and the binding limits
    when they leave V100 below the least asked for."""
    started = time.perf_counter()
    result = plan_dose(problem, plan, options)
    document = result.to_dict()
    keys = ("statistics", "indices", "organs", "normal_tissue", "mucosa", "TRAK", "loading")
    record = {key: document[key] for key in keys}
    record["loading"] = {k: v for k, v in record["loading"].items() if k != "unloaded_channels"}
    record |= {
        "total_time": document["total_time"],
        "missed": result.missed,
        "lp": {k: document["optimizer"][k] for k in ("status", "rounds", "rows", "seconds")},
        "seconds": time.perf_counter() - started,
        "robustness": document.get("robustness"),
    }
    return record


def with_rectum(problem: Problem, limit: float) -> Problem:
    """``problem`` with its rectum's D2cc limit replaced by ``limit`` Gy."""
    document = problem.scenario.model_dump(mode="json", exclude_none=True)
    for organ in document["organs"]:
        if organ["name"] == "rectum":
            organ["d2cc"] = limit
    return replace(problem, scenario=Scenario.model_validate(document))


def clinic(config: Any) -> dict[str, Any]:
    """The experiment of the module docstring; ``config.seeds[0]`` plans the scenarios."""
    seed, cases, commands = config.seeds[0], [], []
    with tempfile.TemporaryDirectory() as folder:
        for name in SCENARIOS:
            problem = load_scenario(name)
            plan = full_pipeline(problem, seed, config.time_limit).plan
            plan_file = write_plan(plan, Path(folder) / f"{name}.json")
            for variant, changes in VARIANTS.items():
                options = DoseOptions(weights=Weights(**changes), robustness=variant == "defaults")
                cases.append(
                    {"scenario": name, "variant": variant, **dose_case(problem, plan, options)}
                )
            if name == "implant-oar":
                tight = with_rectum(problem, TIGHT_RECTUM)
                cases.append(
                    {
                        "scenario": name,
                        "variant": f"rectum D2cc <= {TIGHT_RECTUM:g} Gy",
                        **dose_case(tight, plan, DoseOptions()),
                    }
                )
            for extra in ([], ["--robustness"]):
                out = Path(folder) / f"{name}-dose"
                arguments = ["dose", name, str(plan_file), "--out", str(out), *extra]
                timing = timed_process(lambda _k, a=arguments: a, REPEATS)
                commands.append({"scenario": name, "options": extra, **timing})
    return {
        "scenario": ", ".join(SCENARIOS),
        "settings": {
            "seed": seed,
            "time_limit": config.time_limit,
            "options": vars(DoseOptions()) | {"weights": vars(Weights())},
            "repeats": REPEATS,
        },
        "cases": records_clean(cases),
        "commands": commands,
    }


def records_clean(value: Any) -> Any:
    """``value`` with every non-finite float as None (raw results hold no nan)."""
    if isinstance(value, dict):
        return {k: records_clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [records_clean(v) for v in value]
    if isinstance(value, float):
        return records.number(value)
    return value
