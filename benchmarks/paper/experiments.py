"""The paper's experiments, run: each returns its raw results (see :mod:`.rawfiles`).

``fig5``, ``fig6``, ``fig7`` (no-obstacle, two-walls, multi-ribbon), ``table1`` (Fig. 8 and
Table I, implant-fig8 with 1..6 channels per ribbon), ``coverage`` (the ribbons' coverage,
Sec. VII-B), ``baseline`` (single channels, Fig. 9), ``narrow`` and ``slots`` (Fig. 10),
``homotopy`` and ``multistart`` (Fig. 11); the protocol and its ablation are in
:mod:`.protocol`, and :data:`.runs.EXPERIMENT_RUNS` names them all.
Every run's record holds the raw numbers; the plans are kept for the runs the figures draw
(:func:`.aggregate.figure_seeds`). Lengths mm, angles rad, times s.
"""

from __future__ import annotations

import itertools
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import records
from benchmarks.narrow import SCENARIOS as SLOT_SCENARIOS
from benchmarks.narrow import run_seed as run_slot_seed
from benchmarks.stages import Stages, broken_rules, full_pipeline, run_stages, verified
from ribbonplan.dose.dwells import (
    DEFAULT_AIR_KERMA,
    DEFAULT_PRESCRIPTION,
    DEFAULT_SOURCE,
    DEFAULT_STEP,
)
from ribbonplan.errors import ScenarioError
from ribbonplan.evaluation.baseline import run_baseline
from ribbonplan.evaluation.coverage import coverage
from ribbonplan.evaluation.dose import plan_dose
from ribbonplan.geometry.ribbon import SOURCE_LENGTH
from ribbonplan.io.plan import plan_to_dict
from ribbonplan.io.scenario import load_scenario
from ribbonplan.planning.rrt import RRTSettings
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.starts import plan_starts
from ribbonplan.tolerances import SINGLE_CHANNEL_MARGIN

from .aggregate import figure_seeds
from .constants import (
    BASELINE_CHANNELS,
    EPS_CURVE,
    HOMOTOPY_Z,
    MAIN_MODE,
    MODES,
    MULTISTART_STARTS,
    ORDERS,
    TABLE_CHANNELS,
)

#: The dose settings of the coverage and baseline plans (``ribbonplan dose``'s defaults).
DOSE_SETTINGS = {
    "source": DEFAULT_SOURCE,
    "prescription": DEFAULT_PRESCRIPTION,
    "air_kerma_strength": DEFAULT_AIR_KERMA,
    "step": DEFAULT_STEP,
}


@dataclass(frozen=True)
class Config:
    """What the experiments are run with.

    Attributes:
        seeds: RRT seeds of Table I, Figs. 5-7 and the baseline.
        limit_seeds: RRT seeds of Figs. 10 and 11.
        time_limit: RRT seconds per ribbon.
        workers: processes running the protocol's tasks (1: in this process).
        scheduler: address of a Dask scheduler to run the protocol's tasks on instead.
    """

    seeds: tuple[int, ...]
    limit_seeds: tuple[int, ...]
    time_limit: float
    workers: int = 1
    scheduler: str | None = None


def progress(experiment: str, message: str) -> None:
    """One progress line on stderr."""
    print(f"[{time.strftime('%H:%M:%S')}] {experiment}: {message}", file=sys.stderr, flush=True)


def settings(config: Config, seeds: Sequence[int], **more: Any) -> dict[str, Any]:
    """An experiment's settings: seeds, the RRT's time limit (s per ribbon) and attempts."""
    return {
        "seeds": list(seeds),
        "time_limit": config.time_limit,
        "rrt_attempts": RRTSettings().attempts,
        **more,
    }


# --------------------------------------------------------------------------- seed runs


def run_record(problem: Problem, seed: int, stages: Stages) -> dict[str, Any]:
    """One seed's raw record: the RRT's and, if it ran, every mode's optimizer record."""
    record: dict[str, Any] = {
        "seed": seed,
        "rrt": records.rrt_record(problem, stages.rrt, stages.rrt_report.valid),
    }
    if stages.sqp:
        record["sqp"] = {
            mode: records.sqp_record(
                result, stages.sqp_reports[mode].valid, broken_rules(stages.sqp_reports[mode])
            )
            for mode, result in stages.sqp.items()
        }
    return record


def seed_runs(
    experiment: str,
    problem: Problem,
    seeds: Sequence[int],
    time_limit: float,
    modes: Sequence[str],
    label: str = "",
) -> tuple[list[dict[str, Any]], list[Stages]]:
    """The stages for every seed, with a progress line each (naming ``label``, default the
    scenario): raw records and the stages."""
    found, stages_list = [], []
    for seed in seeds:
        stages = run_stages(problem, seed, time_limit, modes)
        record = run_record(problem, seed, stages)
        found.append(record)
        stages_list.append(stages)
        rrt = record["rrt"]
        done = ", ".join(
            f"{mode} {r['status']} {r['objective']:.4f}"
            for mode, r in record.get("sqp", {}).items()
        )
        progress(
            experiment,
            f"{label or problem.name} seed {seed}: RRT "
            f"{rrt['time']:.2f} s {'ok' if rrt['solved'] and rrt['verified'] else 'failed'}; "
            f"{done or 'no optimization'}",
        )
    return found, stages_list


def keep_plans(experiment: str, found: list[dict], stages_list: Sequence[Stages]) -> None:
    """Add the plans (``ribbonplan/plan-1``) to the records of the runs the figure draws."""
    shown = figure_seeds(experiment, found)
    for record, stages in zip(found, stages_list, strict=True):
        if record["seed"] in shown:
            plans = {"rrt": stages.rrt_plan, **stages.sqp_plans}
            record["plans"] = {key: plan_to_dict(plan) for key, plan in plans.items()}


def seeds_experiment(
    experiment: str,
    problem: Problem,
    config: Config,
    seeds: Sequence[int],
    modes: Sequence[str] = (MAIN_MODE,),
    annotate: Callable[[dict, Stages], None] | None = None,
) -> dict[str, Any]:
    """Every seed through the stages on ``problem``; ``annotate`` adds to each record."""
    found, stages_list = seed_runs(experiment, problem, seeds, config.time_limit, modes)
    if annotate is not None:
        for record, stages in zip(found, stages_list, strict=True):
            annotate(record, stages)
    keep_plans(experiment, found, stages_list)
    return {
        "experiment": experiment,
        "scenario": problem.name,
        "settings": settings(config, seeds, modes=list(modes)),
        "runs": found,
    }


def straight(experiment: str, problem: Problem, keep_plan: bool) -> dict[str, Any]:
    """The optimizer from straight lines (no RRT, no seed): its raw record (and plan)."""
    stages = run_stages(problem, None, 0.0)
    report = stages.sqp_reports[MAIN_MODE]
    record = records.sqp_record(stages.sqp[MAIN_MODE], report.valid, broken_rules(report))
    if keep_plan:
        record["plan"] = plan_to_dict(stages.sqp_plans[MAIN_MODE])
    progress(
        experiment,
        f"{problem.name} straight initialisation: {record['status']}, "
        f"verified {record['verified']}",
    )
    return record


# ------------------------------------------------------------------ the experiments


def fig5(config: Config) -> dict[str, Any]:
    """Fig. 5, no-obstacle: the optimized ribbon should be straight."""
    return seeds_experiment("fig5", load_scenario("no-obstacle"), config, config.seeds)


def fig6(config: Config) -> dict[str, Any]:
    """Fig. 6, two-walls: RRT + optimization, and the optimizer from a straight line."""
    problem = load_scenario("two-walls")
    data = seeds_experiment("fig6", problem, config, config.seeds)
    data["straight"] = straight("fig6", problem, keep_plan=True)
    return data


def fig7(config: Config) -> dict[str, Any]:
    """Fig. 7, multi-ribbon: sequential and simultaneous optimization of the same RRT plans."""
    return seeds_experiment("fig7", load_scenario("multi-ribbon"), config, config.seeds, MODES)


def too_many_channels() -> dict[str, Any]:
    """Whether implant-fig8 loads with one channel more than Table I's largest count (the
    error without the scenario file's path, which depends on the checkout)."""
    channels = max(TABLE_CHANNELS) + 1
    try:
        load_scenario("implant-fig8", channels=channels)
    except ScenarioError as error:
        return {"channels": channels, "error": error.without_file}
    return {"channels": channels, "error": None}


def table1(config: Config) -> dict[str, Any]:
    """Fig. 8 and Table I: every seed on implant-fig8 with 1..6 channels per ribbon."""
    counts = []
    for channels in TABLE_CHANNELS:
        problem = load_scenario("implant-fig8", channels=channels)
        found, stages_list = seed_runs(
            "table1", problem, config.seeds, config.time_limit, [MAIN_MODE], f"{channels} channels"
        )
        if channels == max(TABLE_CHANNELS):
            keep_plans("table1", found, stages_list)
        counts.append({"channels": channels, "runs": found})
    return {
        "experiment": "table1",
        "scenario": "implant-fig8",
        "settings": settings(config, config.seeds, modes=[MAIN_MODE]),
        "counts": counts,
        "too_many_channels": too_many_channels(),
    }


def coverage_record(problem: Problem, plan: Plan) -> dict[str, Any]:
    """A plan's coverage: dwell and tumour points, ``eps_100`` (mm) and the tumour points
    covered at every radius of :data:`EPS_CURVE`."""
    measured = coverage(problem, plan)
    ordered = np.sort(measured.nearest)
    return {
        "dwell_points": measured.dwell_points,
        "tumour_points": measured.tumour_points,
        "eps_100": records.number(measured.eps_100),
        "covered": np.searchsorted(ordered, EPS_CURVE, side="right").tolist(),
    }


def dose_record(problem: Problem, plan: Plan) -> dict[str, Any]:
    """A plan's dose after dwell-time optimization at the defaults of ``ribbonplan dose``
    (vs2000, 7 Gy, 40700 U, 2.5 mm steps): V100, V150 (fractions), D90, D98 (Gy), the total
    time (s), the dwells with a time, the candidates, the LP's status and seconds."""
    result = plan_dose(problem, plan)
    every = result.statistics["all"]
    return {
        **{key: records.number(every[key]) for key in ("V100", "V150", "D90", "D98")},
        "total_time": result.dwells.total_time,
        "active_dwells": int(np.count_nonzero(result.dwells.times > 0)),
        "dwells": len(result.dwells.dwells),
        "status": result.optimized.status,
        "seconds": result.seconds,
    }


def tumours(problem: Problem) -> list[dict[str, Any]]:
    """The scenario's tumours, as in the scenario file."""
    return [shape.model_dump(mode="json", exclude_none=True) for shape in problem.scenario.tumors]


def coverage_plans(config: Config) -> dict[str, Any]:
    """Sec. VII-B: implant-fig8 with 3 and 6 channels per ribbon through the pipeline (the
    first seed), measured."""
    seed, plans = config.seeds[0], []
    for channels in BASELINE_CHANNELS:
        problem = load_scenario("implant-fig8", channels=channels)
        result = full_pipeline(problem, seed, config.time_limit)
        solved = sum(records.solved(r) for r in result.plan.ribbons)
        progress("coverage", f"ribbons, {channels} channels, seed {seed}: {solved} solved")
        plans.append(
            {
                "channels": channels,
                "seed": seed,
                "solved": solved,
                "ribbons": len(problem.ribbons),
                "verified": verified(problem, result.plan),
                "seconds": result.rrt.time + result.sqp.time,
                "coverage": coverage_record(problem, result.plan),
                "dose": dose_record(problem, result.plan),
                "plan": plan_to_dict(result.plan),
            }
        )
    problem = load_scenario("implant-fig8")
    return {
        "experiment": "coverage",
        "scenario": "implant-fig8",
        "settings": settings(config, [seed], eps=EPS_CURVE.tolist(), dose=DOSE_SETTINGS),
        "grid": problem.coverage_grid,
        "source_length": SOURCE_LENGTH,
        "tumours": tumours(problem),
        "plans": plans,
    }


def baseline_run(
    config: Config, folder: Path, channels: int, order: str, seed: int
) -> dict[str, Any]:
    """The single-channel baseline of implant-fig8 with ``channels`` per group, measured; the
    plan kept for Fig. 9 (the first seed, :data:`BASELINE_CHANNELS` [0] per group)."""
    problem = load_scenario("implant-fig8", channels=channels)
    run = run_baseline(problem, folder, order=order, seed=seed, time_limit=config.time_limit)
    solved = records.solved_count(run.rrt)
    progress(
        "baseline",
        f"single channels, {channels} per group, {order} first, seed {seed}: "
        f"{solved}/{len(run.problem.ribbons)} solved, {run.rrt.time:.1f} s",
    )
    record = {
        "channels": channels,
        "order": order,
        "seed": seed,
        "groups": len(problem.ribbons),
        "solved": solved,
        "ribbons": len(run.problem.ribbons),
        "verified": verified(run.problem, run.plan),
        "seconds": run.rrt.time,
        "coverage": coverage_record(run.problem, run.plan),
        "dose": dose_record(run.problem, run.plan),
    }
    if channels == BASELINE_CHANNELS[0] and seed == config.seeds[0]:
        record["plan"] = plan_to_dict(run.plan)
    return record


def baseline(config: Config) -> dict[str, Any]:
    """Fig. 9: single channels (Garg et al.'s baseline), farthest- and nearest-first."""
    with tempfile.TemporaryDirectory(prefix="ribbonplan-baseline-") as folder:
        runs = [
            baseline_run(config, Path(folder), channels, order, seed)
            for channels in BASELINE_CHANNELS
            for order in ORDERS
            for seed in config.seeds
        ]
    return {
        "experiment": "baseline",
        "scenario": "implant-fig8",
        "settings": settings(config, config.seeds, attempts=1, margin=SINGLE_CHANNEL_MARGIN),
        "runs": runs,
    }


def narrow(config: Config) -> dict[str, Any]:
    """Fig. 10: the RRT and the optimizer over seeds on the narrow passage, and the optimizer
    from a straight line."""
    problem = load_scenario("narrow-passage")
    data = seeds_experiment("narrow", problem, config, config.limit_seeds)
    data["straight"] = straight("narrow", problem, keep_plan=False)
    return data


def slots(config: Config) -> dict[str, Any]:
    """Fig. 10 with narrower slots (issue 17): the full pipeline on narrow-passage with 5 and
    4.25 mm slots (``benchmarks/scenarios``), each seed within its budget."""
    runs = []
    for path, budget in SLOT_SCENARIOS.items():
        for seed in config.limit_seeds:
            ok, wall, cpu, reason = run_slot_seed(path, seed, budget)
            progress("slots", f"{Path(path).stem}, seed {seed}: {'solved' if ok else reason}")
            runs.append(
                {
                    "scenario": Path(path).stem,
                    "budget": budget,
                    "seed": seed,
                    "solved": ok,
                    "seconds": wall,
                    "cpu_seconds": cpu,
                    "reason": reason,
                }
            )
    return {
        "experiment": "slots",
        "scenario": "narrow-passage",
        "settings": settings(config, config.limit_seeds),
        "runs": runs,
    }


def side(poses: np.ndarray) -> str:
    """``left``/``right``: the sign of x (mm) where a ribbon's centre line first crosses
    z = :data:`HOMOTOPY_Z` going down; ``none`` if it never does (or is not solved)."""
    points = np.asarray(poses)[:, :3, 3]
    for a, b in itertools.pairwise(points):
        if (a[2] - HOMOTOPY_Z) * (b[2] - HOMOTOPY_Z) <= 0 and a[2] != b[2]:
            t = (a[2] - HOMOTOPY_Z) / (a[2] - b[2])
            return "left" if a[0] + t * (b[0] - a[0]) < 0 else "right"
    return "none"


def add_sides(record: dict[str, Any], stages: Stages) -> None:
    """Each ribbon's homotopy class, in the RRT's and the optimizer's ribbon records."""
    stage_plans = [(record["rrt"], stages.rrt_plan)]
    stage_plans += [(record["sqp"][mode], plan) for mode, plan in stages.sqp_plans.items()]
    for stage, plan in stage_plans:
        for ribbon, planned in zip(stage["ribbons"], plan.ribbons, strict=True):
            ribbon["side"] = side(planned.poses)


def homotopy(config: Config) -> dict[str, Any]:
    """Fig. 11: the homotopy classes the two ribbons end in, over seeds."""
    problem = load_scenario("homotopy")
    data = seeds_experiment("homotopy", problem, config, config.limit_seeds, annotate=add_sides)
    data["plane_z"] = HOMOTOPY_Z
    return data


def multistart_run(problem: Problem, config: Config, seed: int) -> dict[str, Any]:
    """``plan homotopy --seed SEED --starts K`` in this process: every start's sides and
    objective, and the kept plan's."""
    begun = time.perf_counter()
    rrt = RRTSettings(seed=seed, time_limit=config.time_limit)
    plan, outcomes = plan_starts(problem, MULTISTART_STARTS, rrt=rrt, workers=1)
    sides = [side(r.poses) for r in plan.ribbons]
    progress("multistart", f"seed {seed}: kept start {plan.extra['chosen_start']}, {sides}")
    return {
        "seed": seed,
        "seconds": time.perf_counter() - begun,
        "verified": verified(problem, plan),
        "chosen_start": plan.extra["chosen_start"],
        "sides": sides,
        "objective": outcomes[plan.extra["chosen_start"]].objective,
        "starts": [
            {**o.summary(), "sides": [side(r.poses) for r in o.plan.ribbons]} for o in outcomes
        ],
    }


def multistart(config: Config) -> dict[str, Any]:
    """Fig. 11 with multi-start: the homotopy scenario planned with ``--starts K`` per seed."""
    problem = load_scenario("homotopy")
    return {
        "experiment": "multistart",
        "scenario": "homotopy",
        "settings": settings(config, config.limit_seeds, starts=MULTISTART_STARTS),
        "plane_z": HOMOTOPY_Z,
        "runs": [multistart_run(problem, config, seed) for seed in config.limit_seeds],
    }
