"""Benchmark: the stage-2 optimizer (SQP) on every built-in scenario, against the RRT.

Sections (all with RRT seed 0; the optimizer runs when the RRT solved every ribbon and its plan
verified, through :func:`benchmarks.stages.run_stages`):

1. every built-in scenario: RRT vs optimized objective and totals, optimizer time and
   iterations, the verifier's verdict;
2. simultaneous vs sequential optimization on ``multi-ribbon`` and ``implant-fig8``;
3. straight-line vs RRT initialisation on ``two-walls`` (the paper's Fig. 6);
4. the paper's Table I optimizer row: channels 1..6 per ribbon on ``implant-fig8``;
5. the QP solvers side by side (:data:`~ribbonplan.planning.sqp.QP_SOLVERS`): the same RRT
   ribbons of implant-fig8 optimized by each, for 1..6 channels per ribbon (``--seeds`` seeds)
   and for ``max_step`` 2, 1 and 0.5 mm (6 channels, seed 0): SQP and QP time, iterations,
   objective and validity, with each solver's time as a ratio to the first's on the same
   ribbons (the machine is shared: ratios of interleaved runs are steadier than times);
6. Clarabel with its iterative refinement and without (``SQPSettings.clarabel_refinement``,
   off by default) on the same RRT ribbons of every built-in scenario.

Runs on one core (BLAS threads 1, the process pinned to one CPU where the OS allows). Run from
the repository root::

    .venv/bin/python -m benchmarks.sqp [--sections 123456] [--rrt-time-limit 60] [--seeds 5]
"""

from __future__ import annotations

from benchmarks.one_core import command, machine, pin_one_core  # first: one BLAS thread

# isort: split
import argparse
import statistics
import time
from collections.abc import Sequence
from dataclasses import replace

from benchmarks import records
from benchmarks.paper_table import PAPER_OPT, PAPER_RRT
from benchmarks.stages import Stages, optimized, run_stages
from ribbonplan.io.scenario import builtin_scenarios, load_scenario
from ribbonplan.planning.rrt import RRTSettings, plan_rrt
from ribbonplan.planning.sqp import QP_SOLVERS, SQPSettings
from ribbonplan.problem import Problem

#: Target: RRT + optimization of implant-fig8 at 6 channels, on one core (s).
TARGET_SECONDS = 20.0


def worst(values: list[float]) -> str:
    return f"{max(values):.4f}" if values else "-"


def row(label: str, problem: Problem, stages: Stages, mode: str = "simultaneous") -> str:
    """One table line: RRT and optimized figures (largest per-ribbon totals)."""
    result, valid = stages.sqp[mode], stages.sqp_reports[mode].valid
    solved = records.sqp_solved_ribbons(result)
    k_opt = worst([r["curvature"] for r in solved])
    w_opt = worst([r["torsion"] for r in solved])
    if stages.rrt is not None:
        rrt_totals = records.rrt_ribbon_totals(stages.rrt)
        k_rrt = worst([k for k, _ in rrt_totals])
        w_rrt = worst([w for _, w in rrt_totals])
        before = f"{records.rrt_totals(problem, stages.rrt)['objective']:9.4f}"
        rrt_time = stages.rrt.time
    else:
        k_rrt = w_rrt = "-"
        before = f"{result.objective_before:9.4f}"
        rrt_time = 0.0
    return (
        f"{label:<26}{rrt_time:7.2f}{before}{k_rrt:>8}{w_rrt:>8}"
        f"{result.objective:10.5f}{k_opt:>8}{w_opt:>8}{result.time:8.2f}{result.iterations:6d}"
        f"  {result.status:<16}{'valid' if valid else 'INVALID'}"
    )


def failed(label: str, stages: Stages) -> str:
    """The line of a run whose RRT did not solve and verify (so nothing was optimized)."""
    statuses = records.rrt_statuses(stages.rrt)
    verdict = "valid" if stages.rrt_report.valid else "INVALID"
    return f"{label:<26}{stages.rrt.time:7.2f}  RRT failed: {statuses}, plan {verdict}"


HEADER = (
    f"{'case':<26}{'rrt s':>7}{'rrt obj':>9}{'rrt K':>8}{'rrt W':>8}"
    f"{'opt obj':>10}{'opt K':>8}{'opt W':>8}{'opt s':>8}{'its':>6}  {'status':<16}verify"
)
NOTE = "(K, W: the largest total curvature / torsion of a ribbon, rad; obj in rad^2)"


def stages_of(problem: Problem, time_limit: float, modes: Sequence[str] = ("simultaneous",)):
    """RRT seed 0 with ``time_limit`` s per ribbon, then the optimizer in ``modes``."""
    return run_stages(problem, 0, time_limit, modes)


def section_scenarios(time_limit: float) -> None:
    print("\n1. Every built-in scenario, RRT seed 0, then SQP (simultaneous)")
    print(NOTE)
    print(HEADER)
    for name in builtin_scenarios():
        problem = load_scenario(name)
        stages = stages_of(problem, time_limit)
        print(row(name, problem, stages) if stages.sqp else failed(name, stages), flush=True)


def section_modes(time_limit: float) -> None:
    print("\n2. Simultaneous vs sequential optimization (same RRT ribbons)")
    print(HEADER)
    for name in ("multi-ribbon", "implant-fig8"):
        problem = load_scenario(name)
        stages = stages_of(problem, time_limit, ("simultaneous", "sequential"))
        if not stages.sqp:
            print(failed(name, stages), flush=True)
        for mode in stages.sqp:
            print(row(f"{name} {mode}", problem, stages, mode), flush=True)


def section_initialisation(time_limit: float) -> None:
    print("\n3. Straight-line vs RRT initialisation on two-walls (paper Fig. 6b, 6c)")
    print(HEADER)
    problem = load_scenario("two-walls")
    print(row("two-walls straight", problem, run_stages(problem, None, 0.0)), flush=True)
    stages = stages_of(problem, time_limit)
    print(row("two-walls rrt", problem, stages) if stages.sqp else failed("two-walls rrt", stages))


def table_line(channels: int, problem: Problem, stages: Stages) -> str:
    """One channel count's line of section 4."""
    rrt, result = stages.rrt, stages.sqp["simultaneous"]
    valid = stages.sqp_reports["simultaneous"].valid
    total = rrt.time + result.time
    return (
        f"{channels:<10}{rrt.time:8.2f}{result.time:8.2f}{total:9.2f}{result.iterations:6d}"
        f"{records.rrt_totals(problem, rrt)['objective']:10.4f}{result.objective:10.5f}  "
        f"{result.status:<16}{'valid' if valid else 'INVALID':<9}"
        f"{PAPER_RRT[channels]:10.1f}{PAPER_OPT[channels]:10.1f}"
    )


def section_table_one(time_limit: float) -> None:
    print("\n4. Table I, implant-fig8, channels per ribbon 1..6 (RRT seed 0, one run each)")
    print(
        f"{'channels':<10}{'rrt s':>8}{'opt s':>8}{'total s':>9}{'its':>6}{'obj rrt':>10}"
        f"{'obj opt':>10}  {'status':<16}{'verify':<9}{'paper rrt':>10}{'paper opt':>10}"
    )
    for channels in range(1, 7):
        problem = load_scenario("implant-fig8", channels=channels)
        stages = stages_of(problem, time_limit)
        if not stages.sqp:
            print(failed(str(channels), stages), flush=True)
            continue
        print(table_line(channels, problem, stages), flush=True)
        if channels == 6:
            total = stages.rrt.time + stages.sqp["simultaneous"].time
            verdict = "meets" if total < TARGET_SECONDS else "MISSES"
            print(
                f"6 channels: RRT + optimization {total:.2f} s, {verdict} the target of "
                f"{TARGET_SECONDS:.0f} s on one core"
            )


SOLVER_COLUMNS = "".join(
    f"{solver + ' s':>12}{'qp s':>8}{'its':>5}{'objective':>12}{'ok':>4}" for solver in QP_SOLVERS
)
SOLVER_HEADER = f"{'case':<22}{'rrt s':>7}{SOLVER_COLUMNS}{'ratio':>8}{'rrt+sqp s':>11}"


def solver_line(label: str, problem: Problem, seed: int, time_limit: float) -> tuple[str, float]:
    """One RRT, then the optimizer with each QP solver from its ribbons; the table line and
    the first solver's RRT + SQP time (s)."""
    rrt = plan_rrt(problem, RRTSettings(seed=seed, time_limit=time_limit))
    if not rrt.solved:
        return f"{label:<22}{rrt.time:7.2f}  RRT failed: {records.rrt_statuses(rrt)}", float("nan")
    cells, times = [], []
    for solver in QP_SOLVERS:
        result, _, report = optimized(problem, rrt, SQPSettings(qp_solver=solver))
        times.append(result.time)
        ok = "ok" if report.valid else "NO"
        cells.append(
            f"{result.time:12.2f}{result.qp_time:8.2f}{result.iterations:5d}"
            f"{result.objective:12.7f}{ok:>4}"
        )
    line = f"{label:<22}{rrt.time:7.2f}{''.join(cells)}{times[0] / times[1]:8.2f}"
    return f"{line}{rrt.time + times[0]:11.2f}", rrt.time + times[0]


def with_max_step(problem: Problem, max_step: float) -> Problem:
    """``problem`` with its scenario's ``max_step`` (mm) replaced."""
    limits = problem.scenario.limits.model_copy(update={"max_step": max_step})
    return replace(problem, scenario=problem.scenario.model_copy(update={"limits": limits}))


def section_solvers(time_limit: float, seeds: int) -> None:
    print(
        f"\n5. QP solvers side by side on implant-fig8 (ratio: {QP_SOLVERS[0]} / "
        f"{QP_SOLVERS[1]} SQP time on the same RRT ribbons; rrt+sqp with {QP_SOLVERS[0]})"
    )
    print(SOLVER_HEADER)
    for channels in range(1, 7):
        problem = load_scenario("implant-fig8", channels=channels)
        totals = []
        for seed in range(seeds):
            line, total = solver_line(f"{channels} ch, seed {seed}", problem, seed, time_limit)
            totals.append(total)
            print(line, flush=True)
        print(
            f"{channels} channels: RRT + SQP median {statistics.median(totals):.2f} s "
            f"over {seeds} seeds (paper {PAPER_RRT[channels] + PAPER_OPT[channels]:.1f} s)"
        )
    problem = load_scenario("implant-fig8")
    for max_step in (2.0, 1.0, 0.5):
        line, _ = solver_line(
            f"max_step {max_step:g} mm", with_max_step(problem, max_step), 0, time_limit
        )
        print(line, flush=True)


def section_refinement(time_limit: float) -> None:
    print(
        "\n6. Clarabel with iterative refinement and without (the default), on the same RRT "
        "ribbons (seed 0) of every built-in scenario: SQP and QP time (s), iterations, objective"
    )
    print(
        f"{'case':<18}{'with: sqp s':>12}{'qp s':>7}{'its':>5}{'objective':>14}{'ok':>4}"
        f"{'without':>10}{'qp s':>7}{'its':>5}{'objective':>14}{'ok':>4}{'change':>10}"
    )
    for name in builtin_scenarios():
        problem = load_scenario(name)
        if not problem.ribbons:  # a design's input
            continue
        rrt = plan_rrt(problem, RRTSettings(seed=0, time_limit=time_limit))
        if not rrt.solved:
            print(f"{name:<18}  RRT failed: {records.rrt_statuses(rrt)}", flush=True)
            continue
        cells, objectives = [], []
        for refinement in (True, False):
            settings = SQPSettings(clarabel_refinement=refinement)
            result, _, report = optimized(problem, rrt, settings)
            objectives.append(result.objective)
            ok = "ok" if report.valid else "NO"
            cells.append(
                f"{result.time:{12 if refinement else 10}.2f}{result.qp_time:7.2f}"
                f"{result.iterations:5d}{result.objective:14.10f}{ok:>4}"
            )
        change = objectives[1] - objectives[0]
        print(f"{name:<18}{''.join(cells)}{change:10.1e}", flush=True)


SECTIONS = {
    "1": section_scenarios,
    "2": section_modes,
    "3": section_initialisation,
    "4": section_table_one,
    "6": section_refinement,
}


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.sqp", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--sections", default="123456", help="which sections to run (123456)")
    parser.add_argument("--seeds", type=int, default=5, help="seeds per channel count in 5 (5)")
    parser.add_argument(
        "--rrt-time-limit",
        type=float,
        default=60.0,
        help="RRT seconds per ribbon (60; generous, so seed 0 decides)",
    )
    args = parser.parse_args()
    pinned = pin_one_core()
    print(f"machine: {machine()} ({pinned})")
    print(f"command: {command('benchmarks.sqp')}")
    started = time.perf_counter()
    if set(args.sections) - set(SECTIONS) - {"5"}:
        parser.error(f"--sections: each of 1..6, got {args.sections!r}")
    for key in args.sections:
        if key == "5":
            section_solvers(args.rrt_time_limit, args.seeds)
        else:
            SECTIONS[key](args.rrt_time_limit)
    print(f"\nbenchmark wall time {time.perf_counter() - started:.1f} s")


if __name__ == "__main__":
    main()
