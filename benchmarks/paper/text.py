"""Markdown and number formatting shared by the report's sections."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .aggregate import median


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(str, row)) + " |" for row in rows]
    return "\n".join(lines)


def seconds(value: float) -> str:
    """Seconds with a precision that suits them."""
    if math.isnan(value):
        return "-"
    return f"{value:.2f}" if value < 10 else f"{value:.1f}"


def count(flags: Sequence[bool]) -> str:
    """``k/n``."""
    return f"{sum(flags)}/{len(flags)}"


def percent(value: float) -> str:
    """A fraction as a percentage."""
    return f"{100 * value:.1f}%"


def words(value: int) -> str:
    """A count up to ten in words (``six``), else in digits."""
    names = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")
    return names[value] if 0 <= value < len(names) else str(value)


def yes(flag: bool) -> str:
    """``yes`` or ``no``."""
    return "yes" if flag else "no"


def range_text(values: Sequence[float], digits: int = 3) -> str:
    """``a-b`` of the values (``-`` when empty)."""
    values = [v for v in values if not math.isnan(v)]
    if not values:
        return "-"
    return f"{min(values):.{digits}f}-{max(values):.{digits}f}"


def spread(values: Sequence[float], text: Callable[[float], str]) -> str:
    """``median (min-max)`` of the values, or the value when they are all equal."""
    low, mid, high = min(values), median(values), max(values)
    return text(mid) if low == high else f"{text(mid)} ({text(low)}-{text(high)})"


def seed_text(seeds: Sequence[int]) -> str:
    """``seeds 0-9`` (or the list)."""
    seeds = list(seeds)
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"seeds {seeds[0]}-{seeds[-1]}"
    return "seed " + ", ".join(map(str, seeds)) if len(seeds) == 1 else f"seeds {seeds}"


def short_stamp(raw: dict[str, Any]) -> str:
    """The run of an experiment's raw results, for the line under its tables."""
    run = raw["run"]
    return (
        f"{run['cpu']}, {run['cpus']} CPUs ({run['pinned']}), Python {run['python']}, "
        f"commit {run['commit']}, {run['date']}; `{run['command']}`"
    )


def stamp(run: dict[str, Any]) -> str:
    """A run in one line: date, commit, machine, pinning and command, for the header."""
    return (
        f"run {run['date']}, commit {run['commit']}, {run['machine']} ({run['pinned']}); "
        f"`{run['command']}`"
    )


def same_run(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two experiments' raw results come from one run (their run records but the
    times agree)."""
    return run_key(a) == run_key(b)


def run_key(raw: dict[str, Any]) -> tuple:
    """What identifies the run an experiment came from: its run record but the time."""
    return tuple(sorted((k, str(v)) for k, v in raw["run"].items() if k != "elapsed"))


def run_note(raw: dict[str, Any], seeds: str) -> str:
    """The line under a table: its seeds and the run of its raw results."""
    return f"*{seeds}; {short_stamp(raw)}*"


def figure_link(out: Path, path: Path, alt: str) -> str:
    """Markdown image of ``path`` relative to ``out``, the folder of ``results.md``."""
    return f"![{alt}]({path.relative_to(out).as_posix()})"


def minutes(raws: Sequence[dict[str, Any]]) -> float:
    """The experiments' wall time, in minutes."""
    return sum(raw["run"]["elapsed"] for raw in raws) / 60


def ran_in(raws: Sequence[dict[str, Any]]) -> str:
    """A section's closing line: how long its experiments ran, each on its own when they
    came from several runs (which may have overlapped)."""
    if len({run_key(raw) for raw in raws}) <= 1:
        return f"*This section ran in {minutes(raws):.1f} min.*"
    each = ", ".join(f"{raw['experiment']} {minutes([raw]):.1f} min" for raw in raws)
    return f"*This section's experiments ran in separate runs: {each}.*"
