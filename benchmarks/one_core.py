"""Set-up shared by the benchmark scripts: one BLAS thread and one pinned core, so that times
are comparable from run to run. Import it before numpy (it sets the thread variables)."""

from __future__ import annotations

import os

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
