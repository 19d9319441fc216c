"""Checks of the numbers a caller gives (options and parameters), each refusal one
:class:`~ribbonplan.errors.InputError` naming the parameter, its unit and the value.

Every number is finite and at most :data:`~ribbonplan.limits.MAX_MAGNITUDE` in magnitude,
the bound the file readers apply (:mod:`ribbonplan.reading`), so what one command accepts
the next one reads back.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ribbonplan.errors import InputError
from ribbonplan.limits import MAX_MAGNITUDE


def finite(value: Any, name: str, unit: str = "") -> float:
    """``value`` as a float, if it is a finite number of magnitude at most MAX_MAGNITUDE."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(value, bool) or not math.isfinite(number) or abs(number) > MAX_MAGNITUDE:
        raise InputError(
            name,
            f"must be a finite number{_in(unit)} of magnitude at most "
            f"{MAX_MAGNITUDE:g}, got {value!r}",
        )
    return number


#: A number as an input file writes it: ASCII digits with an optional sign, decimal point and
#: exponent. Python's ``float`` also reads ``1_0`` (as 10), ``١`` (an Arabic-Indic one),
#: ``infinity`` and ``nan``.
DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)


def decimal(text: str, name: str, unit: str = "") -> float:
    """The number ``text`` writes (spaces around it ignored), if it is written as
    :data:`DECIMAL` says and is :func:`finite`."""
    if DECIMAL.fullmatch(text.strip()) is None:
        raise InputError(
            name, f"not a number: {text!r} (digits, a sign, a point and an exponent only)"
        )
    return finite(text, name, unit)


def decimals(texts: Sequence[str], name_of: Callable[[int], str], unit: str = "") -> np.ndarray:
    """(n,) the numbers ``texts`` write (a column of a file), each checked as :func:`decimal`
    checks one, in bulk; the error names ``name_of(i)`` of the first bad text ``i``."""
    stripped = [text.strip() for text in texts]
    if not all(map(DECIMAL.fullmatch, stripped)):
        bad = next(i for i, text in enumerate(stripped) if DECIMAL.fullmatch(text) is None)
        decimal(texts[bad], name_of(bad), unit)
    values = np.array(stripped, dtype=float)
    bad = np.flatnonzero(~(np.abs(values) <= MAX_MAGNITUDE))
    if bad.size:
        finite(texts[bad[0]], name_of(int(bad[0])), unit)
    return values


def positive(value: Any, name: str, unit: str = "") -> float:
    """``value`` as a float, if it is :func:`finite` and > 0."""
    number = finite(value, name, unit)
    if number <= 0:
        raise InputError(name, f"must be a number > 0{_in(unit)}, got {value!r}")
    return number


def at_least(value: Any, least: float, name: str, unit: str = "") -> float:
    """``value`` as a float, if it is :func:`finite` and >= ``least``."""
    number = finite(value, name, unit)
    if number < least:
        raise InputError(name, f"must be a number >= {least:g}{_in(unit)}, got {value!r}")
    return number


def fraction(value: Any, name: str) -> float:
    """``value`` as a float, if it is :func:`finite` and between 0 and 1."""
    number = finite(value, name)
    if not 0.0 <= number <= 1.0:
        raise InputError(name, f"must be a number from 0 to 1, got {value!r}")
    return number


def _in(unit: str) -> str:
    return f" in {unit}" if unit else ""
