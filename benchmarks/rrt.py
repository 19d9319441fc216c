"""Benchmark of the stage-1 RRT: success and time on every built-in scenario, and Table I.

The process runs on one pinned core with one BLAS thread (the paper's times are for one core).
For each scenario and seed the pipeline's first stage (as :func:`ribbonplan.pipeline.run` with
``stage="rrt"``) plans every ribbon; a run succeeds when every ribbon is solved and the plan
passes the dense verifier (no ribbon marked failed). Times are the planner's own
(verification excluded), in seconds: wall clock, and the process's CPU time, which a machine
shared with other work inflates much less. The paper's Table I row for the
RRT is the mean time over the seeds on ``implant-fig8`` with 1..6 channels per ribbon.

Run from the repository root, e.g.::

    .venv/bin/python -m benchmarks.rrt --seeds 10
    .venv/bin/python -m benchmarks.rrt --scenarios narrow-passage --seeds 20 --table-channels
"""

from __future__ import annotations

from benchmarks.one_core import command, machine, pin_one_core  # first: one BLAS thread

# isort: split
import argparse
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass

from benchmarks import records
from benchmarks.paper_table import PAPER_RRT
from ribbonplan.io.scenario import builtin_scenarios, load_scenario
from ribbonplan.parallel import map_ordered
from ribbonplan.pipeline import mark_failed
from ribbonplan.planning.rrt import RRTSettings, plan_rrt
from ribbonplan.problem import Problem
from ribbonplan.status import SOLVED


@dataclass(frozen=True)
class Run:
    """One planner run: whether it succeeded, its wall and CPU times (s), its iterations."""

    success: bool
    time: float
    cpu: float
    iterations: int


def run_once(problem: Problem, seed: int, time_limit: float) -> Run:
    """Plan ``problem`` with ``seed`` (the RRT stage, verified)."""
    started = time.process_time()
    rrt = plan_rrt(problem, RRTSettings(seed=seed, time_limit=time_limit))
    cpu = time.process_time() - started
    success = mark_failed(problem, rrt.to_plan(problem)).status == SOLVED
    return Run(success, rrt.time, cpu, records.rrt_iterations(rrt))


@dataclass(frozen=True)
class Sweep:
    """Where the runs go: ``workers`` processes on this machine (1: this process, pinned to
    one core), or the Dask scheduler at ``scheduler`` (:func:`ribbonplan.parallel.map_ordered`).
    Parallel runs share the machine, so their wall times are those of a loaded machine."""

    workers: int = 1
    scheduler: str | None = None


@dataclass(frozen=True)
class SeedTask:
    """One run: a built-in scenario (with ``channels`` per ribbon, or its own), a seed and the
    time limit per ribbon (s)."""

    scenario: str
    channels: int | None
    seed: int
    time_limit: float


def run_task(task: SeedTask) -> Run:
    """Load the task's scenario and run it (in whatever process holds the task)."""
    problem = load_scenario(task.scenario, channels=task.channels)
    return run_once(problem, task.seed, task.time_limit)


def run_seeds(
    name: str, seeds: int, time_limit: float, sweep: Sweep, channels: int | None = None
) -> list[Run]:
    """One run per seed 0..seeds-1 of scenario ``name``, in seed order."""
    tasks = [SeedTask(name, channels, seed, time_limit) for seed in range(seeds)]
    return map_ordered(run_task, tasks, sweep.workers, sweep.scheduler)


def scenario_table(names: Sequence[str], seeds: int, time_limit: float, sweep: Sweep) -> None:
    """Print success, median and worst time of every scenario."""
    print(
        f"\n{'scenario':16s} {'success':>8s} {'median s':>9s} {'worst s':>8s} {'iters':>7s} "
        f"{'cpu s':>8s} {'cpu ms/it':>9s}"
    )
    for name in names:
        runs = run_seeds(name, seeds, time_limit, sweep)
        times = [run.time for run in runs]
        ok = sum(run.success for run in runs)
        iterations = statistics.median(run.iterations for run in runs)
        cpu = statistics.median(run.cpu for run in runs)
        per = statistics.median(1e3 * run.cpu / max(run.iterations, 1) for run in runs)
        print(
            f"{name:16s} {f'{ok}/{seeds}':>8s} {statistics.median(times):9.3f} "
            f"{max(times):8.3f} {iterations:7.0f} {cpu:8.3f} {per:9.3f}",
            flush=True,
        )


def table_one(channels: Sequence[int], seeds: int, time_limit: float, sweep: Sweep) -> None:
    """Print the RRT row of Table I: mean time over the seeds per channel count."""
    print(f"\nTable I (implant-fig8), RRT time over {seeds} seeds")
    print(f"{'channels':>8s} {'success':>8s} {'mean s':>8s} {'median s':>9s} {'paper s':>8s}")
    for count in channels:
        runs = run_seeds("implant-fig8", seeds, time_limit, sweep, channels=count)
        times = [run.time for run in runs]
        ok = sum(run.success for run in runs)
        print(
            f"{count:8d} {f'{ok}/{seeds}':>8s} {statistics.mean(times):8.3f} "
            f"{statistics.median(times):9.3f} {PAPER_RRT.get(count, float('nan')):8.1f}",
            flush=True,
        )


def parse_channels(text: str) -> list[int]:
    """``"1..6"``, ``"1-6"`` or ``"1,3,6"`` as a list of channel counts."""
    for separator in ("..", "-"):
        if separator in text:
            first, last = text.split(separator)
            return list(range(int(first), int(last) + 1))
    return [int(part) for part in text.split(",") if part]


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's command line."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.rrt", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    parser.add_argument(
        "--scenarios",
        nargs="*",
        default=None,
        metavar="NAME",
        help="built-in scenarios to run (default: all; give none to skip)",
    )
    parser.add_argument(
        "--table-channels",
        nargs="?",
        const="1..6",
        default="1..6",
        metavar="RANGE",
        help="channel counts of the Table I row, e.g. 1..6 or 1,3,6 (default 1..6; "
        "'none' skips it)",
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=RRTSettings().time_limit,
        help=f"seconds per ribbon (default {RRTSettings().time_limit:g}, the planner's)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes running the seeds (default 1: this process, pinned to one core)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the seeds on this Dask scheduler instead (needs ribbonplan[dask])",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns the exit code."""
    args = build_parser().parse_args(argv)
    sweep = Sweep(args.workers, args.scheduler)
    local = sweep.workers == 1 and sweep.scheduler is None
    pinned = pin_one_core() if local else f"{sweep.workers} workers / {sweep.scheduler}"
    print(f"command: {command('benchmarks.rrt')}")
    print(f"machine: {machine()} ({pinned})")
    names = builtin_scenarios() if args.scenarios is None else args.scenarios
    if names:
        scenario_table(names, args.seeds, args.time_limit, sweep)
    if args.table_channels != "none":
        table_one(parse_channels(args.table_channels), args.seeds, args.time_limit, sweep)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
