"""The command line: ``python -m benchmarks.paper [options]`` (see :mod:`benchmarks.paper`)."""

from __future__ import annotations

from benchmarks.one_core import pin_one_core  # first: one BLAS thread before numpy loads

# isort: split
import argparse
import time
from collections.abc import Sequence
from pathlib import Path

from benchmarks.paper import __doc__ as package_doc

from .constants import EXPERIMENTS, SECTIONS
from .experiments import Config, progress
from .rawfiles import ROOT, read_results, run_info, write_experiment
from .report import write_report
from .runs import EXPERIMENT_RUNS


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.paper", description=package_doc.splitlines()[0]
    )
    add = parser.add_argument
    add(
        "--seeds",
        type=int,
        default=10,
        help="seeds 0..N-1 of Table I, Figs. 5-7 and the baseline (default 10)",
    )
    add("--limit-seeds", type=int, default=20, help="seeds 0..N-1 of Figs. 10 and 11 (default 20)")
    add("--quick", action="store_true", help="smoke run: 2 seeds and 3 limit seeds")
    add("--time-limit", type=float, default=10.0, help="RRT seconds per ribbon (default 10)")
    add(
        "--out",
        type=Path,
        default=ROOT / "docs",
        help="folder of results.md and figures/ (default docs)",
    )
    add(
        "--results",
        type=Path,
        default=None,
        help="folder of the raw results written (default OUT/results)",
    )
    add(
        "--sections",
        nargs="+",
        choices=list(SECTIONS),
        default=None,
        help="run the experiments of these report sections (default all)",
    )
    add(
        "--experiments",
        nargs="+",
        choices=list(EXPERIMENTS),
        default=None,
        help="run these experiments (default all; overrides --sections)",
    )
    _parallel_arguments(parser)
    return parser


def _parallel_arguments(parser: argparse.ArgumentParser) -> None:
    """``--workers``, ``--scheduler`` and ``--from-results``."""
    add = parser.add_argument
    add(
        "--workers",
        type=int,
        default=1,
        help="processes running the tasks of the protocol and the ablation (default 1: in "
        "this process, pinned to one core; more leave the processes unpinned); results do not "
        "depend on it",
    )
    add(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run those tasks on this Dask scheduler instead",
    )
    add(
        "--from-results",
        type=Path,
        default=None,
        metavar="DIR",
        help="run nothing: make results.md and the figures in OUT from the raw results in DIR",
    )


def chosen(args: argparse.Namespace) -> list[str]:
    """The experiments to run, in report order."""
    if args.experiments:
        names = set(args.experiments)
    elif args.sections:
        names = {name for key in args.sections for name in SECTIONS[key]}
    else:
        names = set(EXPERIMENTS)
    return [name for name in EXPERIMENTS if name in names]


def run_experiments(args: argparse.Namespace, argv: Sequence[str] | None, folder: Path) -> None:
    """Run the chosen experiments, each writing its raw results into ``folder``."""
    seeds, limit_seeds = (2, 3) if args.quick else (args.seeds, args.limit_seeds)
    config = Config(
        tuple(range(seeds)),
        tuple(range(limit_seeds)),
        args.time_limit,
        args.workers,
        args.scheduler,
    )
    local = args.workers == 1 and args.scheduler is None
    info = run_info(pin_one_core() if local else "not pinned (parallel protocol)", argv)
    progress("paper", f"commit {info['commit']}, {info['machine']} ({info['pinned']})")
    for name in chosen(args):
        progress(name, "start")
        begun = time.perf_counter()
        data = EXPERIMENT_RUNS[name](config)
        elapsed = time.perf_counter() - begun
        path = write_experiment(
            folder, {"experiment": name, "run": {**info, "elapsed": elapsed}, **data}
        )
        progress(name, f"done in {elapsed:.0f} s, wrote {path}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiments (or none) and write the report; returns the exit code."""
    args = build_parser().parse_args(argv)
    out = args.out.resolve()
    if args.from_results is not None:
        folder = args.from_results.resolve()
    else:
        folder = (args.results or out / "results").resolve()
        run_experiments(args, argv, folder)
    path = write_report(read_results(folder), out)
    progress("paper", f"wrote {path} and its figures from {folder}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
