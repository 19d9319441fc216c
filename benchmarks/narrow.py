"""Benchmark of narrow passages (issue 17): the full pipeline on narrowed slots, per seed.

The process runs on one pinned core with one BLAS thread. For each scenario file and seed the
full pipeline (:func:`ribbonplan.pipeline.run`: RRT, SQP, dense verification) plans the
scenario with the RRT's time limit per ribbon set to the scenario's budget; a run succeeds
when the verified plan is solved and the pipeline's wall time is within the budget. Times are
seconds: the pipeline's wall clock and the process's CPU time (which a machine shared with
other work inflates much less). A failed ribbon's reason is printed.

Run from the repository root, e.g.::

    .venv/bin/python -m benchmarks.narrow --seeds 10
"""

from __future__ import annotations

from benchmarks.one_core import command, machine, pin_one_core  # first: one BLAS thread

# isort: split
import argparse
import time
from collections.abc import Sequence

from benchmarks.stages import full_pipeline
from ribbonplan.io.scenario import load_scenario
from ribbonplan.parallel import map_ordered
from ribbonplan.status import SOLVED

#: The issue's scenarios and their budgets (s per seed, full pipeline).
SCENARIOS = {
    "benchmarks/scenarios/narrow-slot-5mm.yaml": 10.0,
    "benchmarks/scenarios/narrow-slot-4.25mm.yaml": 30.0,
}


def run_seed(path: str, seed: int, budget: float) -> tuple[bool, float, float, str]:
    """One full pipeline run: success (solved within ``budget`` s), wall and CPU seconds,
    and the reason of the first failed ribbon (empty when none failed)."""
    problem = load_scenario(path)
    wall, cpu = time.perf_counter(), time.process_time()
    result = full_pipeline(problem, seed, budget)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    reasons = [r.reason for r in result.plan.ribbons if r.status != SOLVED]
    solved = result.plan.status == SOLVED
    return solved and wall <= budget, wall, cpu, reasons[0] if reasons else ""


def seed_task(task: tuple[str, int, float]) -> tuple[bool, float, float, str]:
    """:func:`run_seed` of ``(path, seed, budget)``, for :func:`map_ordered`."""
    return run_seed(*task)


def scenario_rows(
    path: str, seeds: int, budget: float, workers: int = 1, scheduler: str | None = None
) -> None:
    """Print one row per seed and the scenario's summary; the seeds run on ``workers``
    processes or the Dask ``scheduler`` (:func:`ribbonplan.parallel.map_ordered`)."""
    print(f"\n{path} (budget {budget:g} s)")
    print(f"{'seed':>4s} {'ok':>3s} {'wall s':>7s} {'cpu s':>7s}  reason")
    tasks = [(path, seed, budget) for seed in range(seeds)]
    results = []
    for seed, (ok, wall, cpu, reason) in enumerate(
        map_ordered(seed_task, tasks, workers, scheduler)
    ):
        results.append((ok, wall, cpu))
        print(f"{seed:4d} {'yes' if ok else 'no':>3s} {wall:7.2f} {cpu:7.2f}  {reason}", flush=True)
    walls = sorted(wall for _, wall, _ in results)
    cpus = sorted(cpu for _, _, cpu in results)
    solved = sum(ok for ok, _, _ in results)
    print(
        f"solved {solved}/{seeds}; wall median {walls[len(walls) // 2]:.2f} worst "
        f"{walls[-1]:.2f} s; cpu median {cpus[len(cpus) // 2]:.2f} worst {cpus[-1]:.2f} s"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns the exit code."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.narrow", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    parser.add_argument(
        "--scenarios",
        nargs="*",
        default=list(SCENARIOS),
        metavar="PATH",
        help="scenario files (default: the 5 mm and 4.25 mm slots)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes running the seeds (default 1: this process, pinned to one core; "
        "parallel runs share the machine, so their times are a loaded machine's)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the seeds on this Dask scheduler instead (needs ribbonplan[dask])",
    )
    args = parser.parse_args(argv)
    local = args.workers == 1 and args.scheduler is None
    pinned = pin_one_core() if local else f"{args.workers} workers / {args.scheduler}"
    print(f"command: {command('benchmarks.narrow')}")
    print(f"machine: {machine()} ({pinned})")
    for path in args.scenarios:
        budget = SCENARIOS.get(path, 30.0)
        scenario_rows(path, args.seeds, budget, args.workers, args.scheduler)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
