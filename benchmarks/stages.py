"""The planners stage by stage, for benchmarks that need each stage's own result.

:func:`run_stages` is the one place the benchmarks (:mod:`benchmarks.paper`,
:mod:`benchmarks.sqp`) call the RRT, the optimizer and the verifier one by one: one RRT, then
the optimizer in several modes, the RRT's plan and each optimized plan verified on its own.
Where a benchmark only needs the pipeline's verified plan it calls
:func:`ribbonplan.pipeline.run` (:func:`full_pipeline`). Times are the planners' own, in
seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from ribbonplan.pipeline import PipelineResult, run
from ribbonplan.planning.rrt import RRTResult, RRTSettings, plan_rrt
from ribbonplan.planning.sqp import SQPResult, SQPSettings, optimize
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.verifier import VerificationReport, verify_plan


@dataclass(frozen=True)
class Stages:
    """One run of the stages: each stage's result, its plan and the verifier's report on it.

    Attributes:
        rrt: the RRT's result; ``None`` when the optimizer started from straight lines.
        rrt_plan: the RRT's plan (unmarked: what the RRT returned).
        rrt_report: the verifier's report on ``rrt_plan``.
        sqp: the optimizer's result per mode; empty when the RRT did not solve and verify.
        sqp_plans: the optimizer's plan per mode (unmarked).
        sqp_reports: the verifier's report on each of ``sqp_plans``.
    """

    rrt: RRTResult | None
    rrt_plan: Plan | None
    rrt_report: VerificationReport | None
    sqp: dict[str, SQPResult] = field(default_factory=dict)
    sqp_plans: dict[str, Plan] = field(default_factory=dict)
    sqp_reports: dict[str, VerificationReport] = field(default_factory=dict)


def run_stages(
    problem: Problem,
    seed: int | None,
    time_limit: float,
    modes: Sequence[str] = ("simultaneous",),
    sqp: SQPSettings | None = None,
) -> Stages:
    """The RRT with ``seed`` (``time_limit`` s per ribbon, other settings default), then, if it
    solved every ribbon and its plan passed the verifier, the optimizer in every mode of
    ``modes`` from its ribbons (with the other settings of ``sqp``, default if ``None``). With
    ``seed=None`` there is no RRT and the optimizer starts from straight lines (the paper's
    Fig. 6b). Every plan is verified."""
    rrt = rrt_plan = rrt_report = None
    if seed is not None:
        rrt = plan_rrt(problem, RRTSettings(seed=seed, time_limit=time_limit))
        rrt_plan = rrt.to_plan(problem)
        rrt_report = verify_plan(problem, rrt_plan)
        if not (rrt.solved and rrt_report.valid):
            return Stages(rrt, rrt_plan, rrt_report)
    stages = Stages(rrt, rrt_plan, rrt_report)
    for mode in modes:
        result, plan, report = optimized(problem, rrt, replace(sqp or SQPSettings(), mode=mode))
        stages.sqp[mode], stages.sqp_plans[mode], stages.sqp_reports[mode] = result, plan, report
    return stages


def optimized(
    problem: Problem, rrt: RRTResult | None, settings: SQPSettings
) -> tuple[SQPResult, Plan, VerificationReport]:
    """The optimizer's result from ``rrt``'s ribbons (straight lines if ``None``), its plan
    (unmarked) and the verifier's report on it."""
    result = optimize(problem, None if rrt is None else rrt.ribbons, settings)
    plan = result.to_plan(
        problem, earlier_stages={} if rrt is None else {"rrt": rrt.stage_summary()}
    )
    return result, plan, verify_plan(problem, plan)


def full_pipeline(problem: Problem, seed: int, time_limit: float) -> PipelineResult:
    """The pipeline (RRT with ``seed``, ``time_limit`` s per ribbon, then the optimizer); its
    plan is verified, with the ribbons that fail marked failed."""
    return run(problem, rrt=RRTSettings(seed=seed, time_limit=time_limit))


def verified(problem: Problem, plan: Plan) -> bool:
    """The dense verifier's verdict on ``plan``."""
    return verify_plan(problem, plan).valid


def broken_rules(report: VerificationReport) -> list[str]:
    """The rules a report's violations break, e.g. ``rule 6 (obstacles)``, sorted."""
    return sorted({f"rule {v.rule} ({v.rule_name})" for v in report.violations})
