"""``ribbonplan tg43 --source ID --along-away IN.csv --out OUT.csv``: the TG-43 dose rate of
one source at points given in along-away coordinates.

The source sits at the origin with its axis along +z (tip towards +z). ``IN.csv`` has columns
``z_cm`` (along the axis) and ``y_cm`` (away from it), in cm; ``OUT.csv`` repeats them and adds
``dose_rate_cGy_per_h_per_U`` (cGy h^-1 per U of air-kerma strength), written atomically.
``IN.csv`` is refused in one line when it has more lines than the work limit ``tg43_points``
(``--max-tg43-points``), a column twice, a line of more or fewer fields than its header, or a
value that is not a decimal number of magnitude at most 10^6 (:func:`read_along_away`).
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
from pathlib import Path

import numpy as np

from ribbonplan import checks
from ribbonplan.dose import dose_rate, load_source
from ribbonplan.errors import InputError
from ribbonplan.io.files import write_atomically
from ribbonplan.limits import check_work
from ribbonplan.reading import read_text

from .common import EXIT_OK, check_output, flags_of

COLUMNS = ("z_cm", "y_cm")
DOSE_COLUMN = "dose_rate_cGy_per_h_per_U"


#: The options of the library parameters its errors may name.
FLAGS = flags_of("source")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--source``, ``--along-away`` and ``--out`` (all required)."""
    parser.add_argument("--source", required=True, metavar="ID", help="source id, e.g. vs2000")
    parser.add_argument(
        "--along-away",
        required=True,
        type=Path,
        metavar="IN.csv",
        help="points: CSV with columns z_cm (along the axis, tip +z) and y_cm (away), in cm",
    )
    parser.add_argument(
        "--out",
        required=True,
        type=Path,
        metavar="OUT.csv",
        help=f"output CSV: z_cm, y_cm and {DOSE_COLUMN}",
    )


def run(args: argparse.Namespace) -> int:
    """Read the points, compute the dose rate per U and write ``--out``."""
    source = load_source(args.source)
    check_output(args, None, args.out)
    rows, z, y = read_along_away(args.along_away)
    rates = dose_rate(source, np.hypot(z, y), np.degrees(np.arctan2(np.abs(y), z)))

    def write(path: Path) -> None:
        with path.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow([*COLUMNS, DOSE_COLUMN])
            for (z_text, y_text), rate in zip(rows, rates, strict=True):
                writer.writerow([z_text, y_text, f"{rate:.10g}"])

    write_atomically(args.out, write)
    return EXIT_OK


def read_along_away(path: Path) -> tuple[list[tuple[str, str]], np.ndarray, np.ndarray]:
    """The rows of ``path`` as given (z, y text) and z, y as (n,) arrays in cm; one
    :class:`InputError` naming the file (and the line and column) for more lines than the
    work limit ``tg43_points`` (counted before parsing), a header without ``z_cm`` and
    ``y_cm`` or with a column twice, a line with more or fewer fields than the header, a
    value that is not a decimal number within the readers' bound
    (:func:`ribbonplan.checks.decimal`: ``1_0`` is refused, not read as 10; 10^7 cm is past
    10^6)."""
    field = str(path)
    text = read_text(path)
    count = text.count("\n") + text.count("\r") - text.count("\r\n")
    count += bool(text) and not text.endswith(("\n", "\r"))  # the last line without a break
    check_work("tg43_points", count - 1, field, "points (one a line)", "fewer lines")
    reader = csv.reader(io.StringIO(text, newline=""))
    header = [name.strip() for name in next(reader, [])]
    _check_header(header, field)
    rows = list(filter(None, reader))  # blank lines skipped
    if not rows:
        raise InputError(field, "no points (needs a header z_cm,y_cm and at least one row)")

    def line(i: int) -> str:
        """``field`` and the line of ``rows[i]`` (found again: only an error needs it)."""
        again = csv.reader(io.StringIO(text, newline=""))
        next(itertools.islice(filter(None, again), i + 1, None))
        return f"{field}: line {again.line_num}"

    uneven = next((i for i, row in enumerate(rows) if len(row) != len(header)), None)
    if uneven is not None:
        raise InputError(line(uneven), f"has {len(rows[uneven])} fields, the header {len(header)}")
    texts, values = [], []
    for name in COLUMNS:
        at = header.index(name)
        column = [row[at].strip() for row in rows]
        values.append(checks.decimals(column, lambda i, n=name: f"{line(i)}: {n}", "cm"))
        texts.append(column)
    return list(zip(*texts, strict=True)), values[0], values[1]


def _check_header(header: list[str], field: str) -> None:
    """InputError naming ``field`` for a header without z_cm and y_cm or with a name twice."""
    missing = [name for name in COLUMNS if name not in header]
    if missing:
        raise InputError(field, f"missing column(s) {', '.join(missing)} (needs z_cm,y_cm)")
    twice = sorted({name for name in header if header.count(name) > 1})
    if twice:
        raise InputError(field, f"the header names {', '.join(twice)} twice")
