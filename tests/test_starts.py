"""Many independent starts: ``ribbonplan.parallel.map_ordered`` (in process, in worker
processes, on a Dask LocalCluster) and ``plan --starts K`` (:mod:`ribbonplan.starts`)."""

from __future__ import annotations

import json
import multiprocessing
import time
from pathlib import Path

import pytest

from ribbonplan import parallel
from ribbonplan.cli import main
from ribbonplan.errors import InputError
from ribbonplan.io.plan import plan_to_dict
from ribbonplan.io.scenario import load_scenario
from ribbonplan.planning.rrt import ORDERS, RRTSettings
from ribbonplan.starts import best_start, plan_starts, start_settings
from ribbonplan.status import SOLVED


def square(value: int) -> int:
    """``value ** 2``."""
    return value**2


def square_in_turn(task: tuple[int, str, int | None]) -> int:
    """``value ** 2`` of ``task = (value, folder, after)``, once the task ``after`` (when not
    None) has left its mark in ``folder`` (waiting at most a minute); then leaves its own."""
    value, folder, after = task
    deadline = time.monotonic() + 60.0
    while after is not None and not (Path(folder) / str(after)).exists():
        assert time.monotonic() < deadline, f"task {after} never finished"
        time.sleep(0.01)
    (Path(folder) / str(value)).touch()
    return value**2


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as local:
        yield local


@pytest.mark.parametrize("workers", [1, 2])
def test_map_ordered_keeps_the_items_order(workers, tmp_path):
    # with two workers, task 0 waits for task 4, which the other worker reaches after 1 to 3
    tasks = [(k, str(tmp_path), 4 if k == 0 and workers == 2 else None) for k in range(5)]
    finished = []
    results = parallel.map_ordered(
        square_in_turn, tasks, workers, on_result=lambda i, r: finished.append(i)
    )
    assert results == [0, 1, 4, 9, 16]
    assert finished == ([1, 2, 3, 4, 0] if workers == 2 else [0, 1, 2, 3, 4])


def squares_in_a_worker(count: int) -> list[int]:
    """:func:`parallel.map_ordered` of :func:`square` with two workers, called in a daemonic
    worker of a multiprocessing pool (which may start no processes)."""
    return parallel.map_ordered(square, range(count), workers=2)


def test_map_ordered_in_a_daemonic_worker_runs_in_it():
    with multiprocessing.Pool(1) as pool:
        assert pool.map(squares_in_a_worker, [4]) == [[0, 1, 4, 9]]


def test_map_ordered_on_a_dask_cluster(cluster):
    assert parallel.map_ordered(square, range(5), scheduler=cluster.scheduler_address) == [
        0,
        1,
        4,
        9,
        16,
    ]


def test_bad_worker_count_and_unreachable_scheduler(monkeypatch):
    with pytest.raises(InputError, match=r"^workers: "):
        parallel.map_ordered(square, range(3), workers=0)
    monkeypatch.setattr(parallel, "SCHEDULER_TIMEOUT", 1.0)
    with pytest.raises(InputError, match=r"^scheduler: cannot reach"):
        parallel.map_ordered(square, range(3), scheduler="tcp://127.0.0.1:9")


def test_start_settings_vary_seed_and_order():
    base = RRTSettings(seed=7, order="farthest")
    assert [start_settings(base, k, True).seed for k in range(4)] == [7, 8, 9, 10]
    orders = [start_settings(base, k, True).order for k in range(4)]
    assert orders == ["farthest", "nearest", "given", "farthest"] and set(orders) == set(ORDERS)
    assert start_settings(base, 2, False).order == "farthest"


@pytest.fixture(scope="module")
def no_obstacle():
    return load_scenario("no-obstacle")


@pytest.fixture(scope="module")
def in_process(no_obstacle):
    return plan_starts(no_obstacle, 3, workers=1)


def test_the_best_start_is_kept_and_every_start_recorded(in_process):
    plan, outcomes = in_process
    assert [o.index for o in outcomes] == [0, 1, 2] and [o.seed for o in outcomes] == [0, 1, 2]
    chosen = best_start(outcomes)
    assert plan.extra["chosen_start"] == chosen.index and plan.status == SOLVED
    assert chosen.objective == min(o.objective for o in outcomes if o.solved == chosen.solved)
    assert [s["objective"] for s in plan.extra["starts"]] == [o.objective for o in outcomes]
    assert plan.ribbons == chosen.plan.ribbons


def test_the_plan_does_not_depend_on_the_workers(no_obstacle, in_process, cluster):
    expected = plan_to_dict(in_process[0])
    assert plan_to_dict(plan_starts(no_obstacle, 3, workers=2)[0]) == expected
    dask_plan, _ = plan_starts(no_obstacle, 3, scheduler=cluster.scheduler_address)
    assert plan_to_dict(dask_plan) == expected


def test_plan_command_with_starts(tmp_path, capsys):
    out = tmp_path / "plan.json"
    code = main(["plan", "no-obstacle", "--out", str(out), "--starts", "2", "--workers", "1"])
    assert code == 0
    written = json.loads(out.read_text())
    assert [s["start"] for s in written["starts"]] == [0, 1] and written["chosen_start"] in (0, 1)
    assert "kept start" in capsys.readouterr().err
    assert main(["plan", "no-obstacle", "--out", str(out), "--starts", "0"]) == 1
    error = capsys.readouterr().err.strip()
    assert "--starts" in error and "\n" not in error
