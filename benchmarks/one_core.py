"""Set-up shared by the benchmark scripts: one BLAS thread and one pinned core, so that times
are comparable from run to run, the description of the machine they ran on and their command
line. Import it (``from benchmarks.one_core import ...``) before numpy: it sets the thread
variables."""

from __future__ import annotations

import os
import platform
import shlex
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")


def pin_one_core() -> str:
    """Pin the process to one CPU if the OS allows; a note saying which."""
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):
        return "not pinned"


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo, else ``platform.processor()``."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    """Platform, CPU, CPU count and Python version."""
    return (
        f"{platform.platform()}, {cpu_model()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}"
    )


def command(module: str) -> str:
    """The command line of this run as typed from the repository root:
    ``python -m <module> <arguments>``."""
    return shlex.join(["python", "-m", module, *sys.argv[1:]])


def timed_process(
    arguments: Callable[[int], Sequence[str]], repeats: int, tree: Path | None = None
) -> dict[str, float | list[float]]:
    """The median wall time (s) of ``repeats`` fresh ``ribbonplan`` processes (run ``k``
    given ``arguments(k)``), on this process's cores (one, once :func:`pin_one_core` ran),
    every run's time and the largest resident memory (MiB) of any of them. With ``tree``
    (a checkout's root), the processes run its ``ribbonplan`` package: first on the path,
    and the working directory not on it (``PYTHONSAFEPATH``), which ``-m`` would put first.

    Raises:
        RuntimeError: a run exits non-zero (naming the command and its last line of stderr).
    """
    return timed_python(lambda k: ["-m", "ribbonplan.cli", *arguments(k)], repeats, tree)


def timed_python(
    arguments: Callable[[int], Sequence[str]], repeats: int, tree: Path | None = None
) -> dict[str, float | list[float]]:
    """:func:`timed_process` of fresh ``python`` processes given ``arguments(k)``, e.g.
    ``["-c", "import numpy"]``."""
    seconds, memory = [], 0.0
    for k in range(repeats):
        command_line = [sys.executable, *arguments(k)]
        started = time.perf_counter()
        process = subprocess.Popen(
            command_line,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env=environment_of(tree),
        )
        errors = process.stderr.read().decode(errors="replace") if process.stderr else ""
        _, status, usage = os.wait4(process.pid, 0)
        seconds.append(time.perf_counter() - started)
        memory = max(memory, usage.ru_maxrss / 1024.0)
        if os.waitstatus_to_exitcode(status) != 0:
            last = (errors.strip().splitlines() or [""])[-1]
            raise RuntimeError(f"python {shlex.join(arguments(k))} failed: {last}")
    return {"seconds": statistics.median(seconds), "runs": seconds, "memory_mib": memory}


def environment_of(tree: Path | None) -> dict[str, str]:
    """This process's environment, for a child that imports the ``ribbonplan`` of ``tree``
    (a checkout's root; None: the installed one)."""
    environment = dict(os.environ)
    if tree is not None:
        environment |= {"PYTHONPATH": str(tree), "PYTHONSAFEPATH": "1"}
    return environment
