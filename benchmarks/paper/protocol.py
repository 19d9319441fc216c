"""The paper's protocol (ribbons against both single-channel baselines on two implants, 1..7
channels per group, every task through :func:`ribbonplan.parallel.map_ordered`) and the
ablation of its Garg baseline (what keeps plain Algorithm 1 from the entry where nothing is
crowded). Each returns its raw results (see :mod:`.rawfiles`). Lengths mm, angles rad,
times s.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from benchmarks import records
from benchmarks.stages import verified
from ribbonplan.errors import ScenarioError
from ribbonplan.evaluation.baseline import (
    BASELINE_METHODS,
    plan_baseline,
    run_baseline,
    write_single_channel_scenario,
)
from ribbonplan.io.plan import plan_to_dict
from ribbonplan.io.scenario import load_scenario
from ribbonplan.parallel import map_ordered
from ribbonplan.pipeline import mark_failed
from ribbonplan.pipeline import run as run_pipeline
from ribbonplan.planning.rrt import RRTSettings
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.tolerances import SINGLE_CHANNEL_MARGIN

from .constants import (
    ABLATION_CHANNELS,
    ABLATION_ORDER,
    ABLATION_VARIANTS,
    LIFTED_TOTAL_CURVATURE,
    ORDERS,
    PROTOCOL_CHANNELS,
    PROTOCOL_FIGURE_CHANNELS,
    PROTOCOL_ITERATIONS,
    PROTOCOL_METHODS,
    PROTOCOL_SCENARIOS,
)
from .experiments import (
    DOSE_SETTINGS,
    Config,
    coverage_record,
    dose_record,
    progress,
    settings,
    tumours,
)


@dataclass(frozen=True)
class ProtocolTask:
    """One run of the protocol: a method on a scenario with ``channels`` per dwell group.

    Attributes:
        scenario: a built-in scenario's name.
        channels: channels per dwell group.
        method: one of :data:`PROTOCOL_METHODS`.
        order: the baselines' planning order (``None`` for the ribbons).
        seed: the RRT's seed.
        keep_plan: whether the record keeps the plan (for Fig. 9).
    """

    scenario: str
    channels: int
    method: str
    order: str | None
    seed: int
    keep_plan: bool


def protocol_tasks(seeds: Sequence[int]) -> list[ProtocolTask]:
    """Every task of the protocol, the single-channel ones (the costlier) first."""
    cases = [(method, order) for method in BASELINE_METHODS for order in ORDERS]
    cases.append(("ribbons", None))
    return [
        ProtocolTask(
            name,
            channels,
            method,
            order,
            seed,
            seed == seeds[0] and channels in PROTOCOL_FIGURE_CHANNELS,
        )
        for method, order in cases
        for name in PROTOCOL_SCENARIOS
        for channels in reversed(PROTOCOL_CHANNELS)
        for seed in seeds
    ]


def protocol_plan(task: ProtocolTask, problem: Problem, folder: Path) -> tuple[Problem, Plan]:
    """The task's planned scenario (the derived one for a baseline) and its verified plan
    (ribbons that fail the verifier marked failed), with :data:`PROTOCOL_ITERATIONS` RRT
    iterations per ribbon or channel and no time limit.

    Raises:
        ScenarioError: a baseline's derived scenario does not load (it does not fit).
    """
    budget = dict(seed=task.seed, time_limit=math.inf, max_iterations=PROTOCOL_ITERATIONS)
    if task.method == "ribbons":
        return problem, run_pipeline(problem, rrt=RRTSettings(**budget)).plan
    single = run_baseline(problem, folder, order=task.order, method=task.method, **budget)
    return single.problem, mark_failed(single.problem, single.plan)


def protocol_task(task: ProtocolTask) -> dict[str, Any]:
    """One task's raw record: whether the scenario fits (and why not), the channels reached
    (dwell segments of solved ribbons) of all, coverage, dose and the planning seconds."""
    record: dict[str, Any] = {
        "scenario": task.scenario,
        "channels": task.channels,
        "method": task.method,
        "order": task.order,
        "seed": task.seed,
    }
    begun = time.perf_counter()
    try:
        original = load_scenario(task.scenario, channels=task.channels)
        with tempfile.TemporaryDirectory(prefix="ribbonplan-protocol-") as folder:
            problem, plan = protocol_plan(task, original, Path(folder))
    except ScenarioError as error:
        # without the file: the derived scenario is a temporary one
        return {**record, "fits": False, "reason": error.without_file}
    widths = {spec.name: spec.channels for spec in problem.ribbons}
    reached = sum(widths[r.name] for r in plan.ribbons if records.solved(r))
    record.update(
        fits=True,
        segments=sum(widths.values()),
        reached=reached,
        verified=verified(problem, plan),
        seconds=time.perf_counter() - begun,
        coverage=coverage_record(problem, plan),
        dose=dose_record(problem, plan) if reached else None,
    )
    if task.keep_plan:
        record["plan"] = plan_to_dict(plan)
    return record


def protocol_line(task: ProtocolTask, record: dict[str, Any]) -> str:
    """The progress line of one finished task."""
    case = f"{task.method}{f' {task.order}-first' if task.order else ''}"
    where = f"{task.scenario}, {task.channels} per group, seed {task.seed}"
    if not record["fits"]:
        return f"{case}, {where}: does not fit"
    return (
        f"{case}, {where}: {record['reached']}/{record['segments']} dwell segments reached, "
        f"{record['seconds']:.0f} s"
    )


def protocol(config: Config) -> dict[str, Any]:
    """The paper's protocol and its control: ribbons and both single-channel baselines (both
    orders) on :data:`PROTOCOL_SCENARIOS` with :data:`PROTOCOL_CHANNELS` per group, every
    seed; the tasks run through :func:`ribbonplan.parallel.map_ordered` (``config.workers``
    processes or ``config.scheduler``), so the records do not depend on where they ran."""
    tasks = protocol_tasks(config.seeds)

    def report(index: int, record: dict[str, Any]) -> None:
        progress("protocol", f"[{index + 1}/{len(tasks)}] {protocol_line(tasks[index], record)}")

    found = map_ordered(protocol_task, tasks, config.workers, config.scheduler, on_result=report)
    return {
        "experiment": "protocol",
        "scenarios": list(PROTOCOL_SCENARIOS),
        "settings": {
            **settings(
                config,
                config.seeds,
                attempts_baselines=1,
                margin=SINGLE_CHANNEL_MARGIN,
                dose=DOSE_SETTINGS,
            ),
            "time_limit": None,
            "max_iterations": PROTOCOL_ITERATIONS,
            "channels": list(PROTOCOL_CHANNELS),
            "methods": list(PROTOCOL_METHODS),
            "workers": config.workers,
            "scheduler": config.scheduler,
        },
        "tumours": {name: tumours(load_scenario(name)) for name in PROTOCOL_SCENARIOS},
        "runs": found,
    }


# --------------------------------------------------------------------------- ablation


@dataclass(frozen=True)
class AblationTask:
    """One run of the ablation: the Garg baseline on a scenario with
    :data:`ABLATION_CHANNELS` per group, in one of :data:`ABLATION_VARIANTS`, one seed."""

    scenario: str
    variant: str
    seed: int


def ablation_tasks(seeds: Sequence[int]) -> list[AblationTask]:
    """Every task of the ablation, the costliest variant (most iterations) first."""
    variants = sorted(ABLATION_VARIANTS, key=lambda v: -ABLATION_VARIANTS[v][0])
    return [
        AblationTask(name, variant, seed)
        for variant in variants
        for name in PROTOCOL_SCENARIOS
        for seed in seeds
    ]


def lift_total_curvature(path: Path, iterations: int) -> None:
    """Rewrite the scenario file at ``path`` with the total curvature bound
    :data:`LIFTED_TOTAL_CURVATURE` (rad).

    Raises:
        ValueError: ``iterations`` steps at the scenario's largest turn per step could reach
            the lifted bound (it would bind).
    """
    document = yaml.safe_load(path.read_text("utf-8"))
    limits = document["limits"]
    if iterations * limits["max_curvature"] * limits["max_step"] >= LIFTED_TOTAL_CURVATURE:
        raise ValueError(f"{iterations} iterations could reach the lifted total curvature bound")
    limits["max_total_curvature"] = LIFTED_TOTAL_CURVATURE
    path.write_text(yaml.safe_dump(document, sort_keys=False), "utf-8")


def net_turn(poses: np.ndarray) -> float:
    """The angle (rad) between a ribbon's first and last tangent: the least total curvature
    that could join them. ``poses``: (T+1, 4, 4)."""
    first, last = poses[0, :3, 0], poses[-1, :3, 0]
    return float(np.arccos(np.clip(first @ last, -1.0, 1.0)))


def ablation_task(task: AblationTask) -> dict[str, Any]:
    """One task's raw record: dwell segments reached (channels solved and verified against
    the planned scenario's own limits), the total curvature (rad) each solved channel spends
    and its net turn (:func:`net_turn`), how many stay within the original scenario's
    bound, and the planning seconds."""
    iterations, lifted = ABLATION_VARIANTS[task.variant]
    original = load_scenario(task.scenario, channels=ABLATION_CHANNELS)
    begun = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ribbonplan-ablation-") as folder:
        path = write_single_channel_scenario(original, folder, method="garg")
        if lifted:
            lift_total_curvature(path, iterations)
        single = load_scenario(path)
        planned = plan_baseline(
            single, ABLATION_ORDER, task.seed, math.inf, max_iterations=iterations, method="garg"
        )
        plan = mark_failed(single, planned.plan)
    bound = original.scenario.limits.max_total_curvature
    reached = [r for r in plan.ribbons if records.solved(r)]
    spent = [r.totals().total_curvature for r in reached]
    return {
        "scenario": task.scenario,
        "variant": task.variant,
        "seed": task.seed,
        "iterations": iterations,
        "lifted": lifted,
        "segments": len(plan.ribbons),
        "reached": len(spent),
        "verified": verified(single, plan),
        "bound": bound,
        "total_curvature": spent,
        "net_turn": [net_turn(r.poses) for r in reached],
        "within_bound": int(np.count_nonzero(np.asarray(spent) <= bound)),
        "seconds": time.perf_counter() - begun,
    }


def ablation(config: Config) -> dict[str, Any]:
    """The ablation of the Garg baseline at :data:`ABLATION_CHANNELS` per group on the
    protocol's scenarios, every variant and seed, through
    :func:`ribbonplan.parallel.map_ordered` as the protocol."""
    tasks = ablation_tasks(config.seeds)

    def report(index: int, record: dict[str, Any]) -> None:
        task = tasks[index]
        progress(
            "ablation",
            f"[{index + 1}/{len(tasks)}] {task.variant}, {task.scenario}, seed {task.seed}: "
            f"{record['reached']}/{record['segments']} reached, {record['seconds']:.0f} s",
        )

    found = map_ordered(ablation_task, tasks, config.workers, config.scheduler, on_result=report)
    return {
        "experiment": "ablation",
        "scenarios": list(PROTOCOL_SCENARIOS),
        "settings": {
            **settings(config, config.seeds, attempts_baselines=1, margin=SINGLE_CHANNEL_MARGIN),
            "time_limit": None,
            "channels": ABLATION_CHANNELS,
            "order": ABLATION_ORDER,
            "variants": {name: list(v) for name, v in ABLATION_VARIANTS.items()},
            "lifted_total_curvature": LIFTED_TOTAL_CURVATURE,
        },
        "runs": found,
    }
