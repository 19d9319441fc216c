"""The protocol's raw records, grouped and summarised for its report section and figures.

A record (see :func:`.protocol.protocol_task`) is one method on one scenario with some
channels per dwell group and one seed. A *case* is a method with its planning order:
the ribbons, and each single-channel baseline farthest- and nearest-first. Coverage is a
fraction, eps_100 mm, V100 a fraction, D90 Gy.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from .aggregate import fraction, median, num
from .constants import EPS_HEADLINE, ORDERS, PROTOCOL_METHODS

#: The cases in report order: (method, order), order ``None`` for the ribbons.
CASES: tuple[tuple[str, str | None], ...] = (
    (PROTOCOL_METHODS[0], None),
    *((method, order) for method in PROTOCOL_METHODS[1:] for order in ORDERS),
)
#: How the report names each method.
METHOD_NAMES = {
    "ribbons": "ribbons",
    "ribbonplan": "single, ribbonplan RRT",
    "garg": "single, Garg",
}

Case = tuple[str, str | None]
Records = dict[int, list[dict[str, Any]]]


def case_label(case: Case) -> str:
    """A case's name in tables and legends."""
    method, order = case
    return METHOD_NAMES[method] + (f", {order} first" if order else "")


def by_case(raw: dict[str, Any], scenario: str) -> dict[Case, Records]:
    """The records of ``scenario`` by case, then by channels per group (a list over seeds,
    in seed order)."""
    grouped: dict[Case, Records] = {case: {} for case in CASES}
    for record in sorted(raw["runs"], key=lambda r: r["seed"]):
        if record["scenario"] == scenario:
            case = (record["method"], record["order"])
            grouped[case].setdefault(record["channels"], []).append(record)
    return grouped


def largest_fitting(records: Records) -> int:
    """The largest channels per group at which the group fits on some seed (0 if none)."""
    return max((c for c, entries in records.items() if any(r["fits"] for r in entries)), default=0)


def complete(record: dict[str, Any]) -> bool:
    """Whether the record planned every dwell segment and its plan passed the verifier."""
    return record["fits"] and record["reached"] == record["segments"] and record["verified"]


def feasible_maxima(records: Records) -> list[int]:
    """Per seed, the largest channels per group planned completely (0 if none)."""
    seeds = sorted({r["seed"] for entries in records.values() for r in entries})
    return [
        max(
            (
                c
                for c, entries in records.items()
                for r in entries
                if r["seed"] == seed and complete(r)
            ),
            default=0,
        )
        for seed in seeds
    ]


def at_maximum(records: Records) -> list[dict[str, Any]]:
    """Per seed, the record at that seed's feasible maximum (seeds with none left out)."""
    maxima = feasible_maxima(records)
    seeds = sorted({r["seed"] for entries in records.values() for r in entries})
    return [
        next(r for r in records[top] if r["seed"] == seed)
        for seed, top in zip(seeds, maxima, strict=True)
        if top
    ]


def reached_fraction(record: dict[str, Any]) -> float:
    """The fraction of the dwell segments reached (NaN when the group does not fit)."""
    return record["reached"] / record["segments"] if record["fits"] else math.nan


def coverage_at(record: dict[str, Any]) -> float:
    """Coverage at the headline radius (a fraction; 0 when the group does not fit)."""
    return fraction(record["coverage"], EPS_HEADLINE) if record["fits"] else 0.0


def eps_100(record: dict[str, Any]) -> float:
    """The least radius (mm) covering every tumour point; NaN if none or it does not fit."""
    return num(record["coverage"]["eps_100"]) if record["fits"] else math.nan


def dose_value(key: str) -> Callable[[dict[str, Any]], float]:
    """A dose statistic of a record (``V100`` a fraction, ``D90`` Gy); NaN without a dose."""
    return lambda record: num(record["dose"][key]) if record.get("dose") else math.nan


def medians(records: Sequence[dict[str, Any]], value: Callable[[dict[str, Any]], float]) -> float:
    """The median of ``value`` over records (NaN when there are none)."""
    return median([value(r) for r in records])


def unreached(records: Sequence[dict[str, Any]]) -> float:
    """Median dwell segments not reached over the records that fit (NaN if none fits)."""
    fitting = [r for r in records if r["fits"]]
    return median([r["segments"] - r["reached"] for r in fitting]) if fitting else math.nan
