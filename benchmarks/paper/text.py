"""Markdown and number formatting shared by the report's sections, and the templates that
hold the report's words.

The words of ``results.md`` are in ``templates/<section>.md`` beside this module (the report
is made from the checkout, so they are found from it). In such a file every template begins
at a line ``<!-- template NAME -->`` and runs to the next one, the blank lines around it
dropped; text before the first is a note to the reader. A template is a
:class:`string.Template`: ``$name`` (or ``${name}``) is a value the Python computes, already
formatted (numbers by the helpers below, tables by :func:`table`), and ``$$`` a dollar sign.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from string import Template
from typing import Any

from .aggregate import median

#: The folder of the report's templates.
TEMPLATES = Path(__file__).with_name("templates")
#: The line that begins a template, and its name.
TEMPLATE_START = re.compile(r"^<!-- template (\S+) -->\n", re.MULTILINE)


@functools.cache
def templates(section: str) -> dict[str, Template]:
    """The templates of ``templates/<section>.md`` by name.

    Raises:
        ValueError: a name is given twice, or a template has a ``$`` that is no placeholder.
    """
    path = TEMPLATES / f"{section}.md"
    pieces = TEMPLATE_START.split(path.read_text("utf-8"))[1:]
    found: dict[str, Template] = {}
    for name, body in zip(pieces[::2], pieces[1::2], strict=True):
        template = Template(body.strip("\n"))
        if name in found or not template.is_valid():
            problem = "is given twice" if name in found else "has a $ that is no placeholder"
            raise ValueError(f"{path}: template {name} {problem}")
        found[name] = template
    return found


def fill(section: str, name: str, **values: str | int) -> str:
    """Template ``name`` of ``templates/<section>.md`` with its placeholders replaced by
    ``values`` (text, or counts).

    Raises:
        KeyError: there is no such template.
        ValueError: a placeholder has no value, or a value no placeholder.
        TypeError: a value is a float (format it first: its digits are the caller's choice).
    """
    template = templates(section)[name]
    wanted, given = set(template.get_identifiers()), set(values)
    if wanted != given:
        raise ValueError(
            f"template {section}/{name}: no value for {sorted(wanted - given)}, "
            f"no placeholder for {sorted(given - wanted)}"
        )
    floats = sorted(key for key, value in values.items() if isinstance(value, float))
    if floats:
        raise TypeError(f"template {section}/{name}: unformatted numbers {floats}")
    return template.substitute(values)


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
    keys = ("cpu", "cpus", "pinned", "python", "commit", "date", "command")
    return fill("report", "short-stamp", **{key: run[key] for key in keys})


def stamp(run: dict[str, Any]) -> str:
    """A run in one line: date, commit, machine, pinning and command, for the header."""
    keys = ("date", "commit", "machine", "pinned", "command")
    return fill("report", "stamp", **{key: run[key] for key in keys})


def same_run(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two experiments' raw results come from one run (their run records but the
    times agree)."""
    return run_key(a) == run_key(b)


def run_key(raw: dict[str, Any]) -> tuple:
    """What identifies the run an experiment came from: its run record but the time."""
    return tuple(sorted((k, str(v)) for k, v in raw["run"].items() if k != "elapsed"))


def run_note(raw: dict[str, Any], seeds: str) -> str:
    """The line under a table: its seeds and the run of its raw results."""
    return fill("report", "run-note", seeds=seeds, run=short_stamp(raw))


def figure_link(out: Path, path: Path, section: str, name: str) -> str:
    """Template ``name`` of ``templates/<section>.md`` (a markdown image) showing ``path``,
    relative to ``out``, the folder of ``results.md``."""
    return fill(section, name, path=path.relative_to(out).as_posix())


def minutes(raws: Sequence[dict[str, Any]]) -> float:
    """The experiments' wall time, in minutes."""
    return sum(raw["run"]["elapsed"] for raw in raws) / 60


def ran_in(raws: Sequence[dict[str, Any]]) -> str:
    """A section's closing line: how long its experiments ran, each on its own when they
    came from several runs (which may have overlapped)."""
    if len({run_key(raw) for raw in raws}) <= 1:
        return fill("report", "ran-in", minutes=f"{minutes(raws):.1f}")
    each = [
        fill(
            "report",
            "experiment-minutes",
            experiment=raw["experiment"],
            minutes=f"{minutes([raw]):.1f}",
        )
        for raw in raws
    ]
    return fill("report", "ran-in-separately", experiments=", ".join(each))
