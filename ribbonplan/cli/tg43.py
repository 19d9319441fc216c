"""``ribbonplan tg43 --source ID --along-away IN.csv --out OUT.csv``: the TG-43 dose rate of
one source at points given in along-away coordinates.

The source sits at the origin with its axis along +z (tip towards +z). ``IN.csv`` has columns
``z_cm`` (along the axis) and ``y_cm`` (away from it), in cm; ``OUT.csv`` repeats them and adds
``dose_rate_cGy_per_h_per_U`` (cGy h^-1 per U of air-kerma strength), written atomically.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

from ribbonplan.dose import dose_rate, load_source
from ribbonplan.errors import InputError
from ribbonplan.io.files import write_atomically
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
    """The rows of ``path`` as given (z, y text) and z, y as (n,) arrays in cm;
    :class:`InputError` naming the file, row and column of a missing or bad value."""
    field = str(path)
    text = read_text(path)
    reader = csv.DictReader(text.splitlines())
    header = [name.strip() for name in reader.fieldnames or []]
    missing = [name for name in COLUMNS if name not in header]
    if missing:
        raise InputError(field, f"missing column(s) {', '.join(missing)} (needs z_cm,y_cm)")
    reader.fieldnames = header
    rows, values = [], []
    for number, row in enumerate(reader, start=2):
        texts = tuple((row.get(name) or "").strip() for name in COLUMNS)
        values.append(
            [
                _number(text, f"{field}: line {number}: {name}")
                for text, name in zip(texts, COLUMNS, strict=True)
            ]
        )
        rows.append(texts)
    if not rows:
        raise InputError(field, "no points (needs a header z_cm,y_cm and at least one row)")
    array = np.array(values)
    return rows, array[:, 0], array[:, 1]


def _number(text: str, field: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(field, f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise InputError(field, f"must be finite, got {text!r}")
    return value
