"""Source decay: the air-kerma strength on the day of treatment from the source's calibration.

A source certificate gives S_K (U) on a calibration date; on the treatment date it has
decayed to ``S_K * 2^(-elapsed / half-life)`` (Ir-192: about 0.94 % a day). Dates are ISO 8601,
a day (``2026-12-01``) or a moment (``2026-12-01T09:30``, optionally with a UTC offset); a day
means its midnight. Both dates give a UTC offset or neither does.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from ribbonplan import checks
from ribbonplan.errors import InputError
from ribbonplan.limits import MIN_AIR_KERMA

SECONDS_PER_DAY = 86400.0


def parse_moment(text: str, field: str) -> datetime:
    """The moment of the ISO 8601 date or date-time ``text``; :class:`InputError` naming
    ``field`` when it does not parse."""
    try:
        return datetime.fromisoformat(str(text).strip())
    except ValueError:
        raise InputError(
            field, f"must be an ISO 8601 date such as 2026-12-01 or 2026-12-01T09:30, got {text!r}"
        ) from None


@dataclass(frozen=True)
class Calibration:
    """A source's calibration and the treatment it is decayed to.

    Attributes:
        air_kerma: S_K on the calibration date, U.
        date: the calibration's moment, ISO 8601 as given.
        treatment_date: the treatment's moment, ISO 8601 as given.
        half_life_days: the isotope's half-life, days.
    """

    air_kerma: float
    date: str
    treatment_date: str
    half_life_days: float

    @property
    def elapsed_days(self) -> float:
        """Days from the calibration to the treatment (>= 0)."""
        start = parse_moment(self.date, "calibration_date")
        end = parse_moment(self.treatment_date, "treatment_date")
        return (end - start).total_seconds() / SECONDS_PER_DAY

    @property
    def treatment_air_kerma(self) -> float:
        """S_K on the treatment date, U."""
        return self.air_kerma * 2.0 ** (-self.elapsed_days / self.half_life_days)

    def to_json(self) -> dict[str, float | str]:
        """The ``calibration`` block of ``dwells.json`` and ``dose.json`` (FORMATS.md):
        ``air_kerma_strength`` (U), ``date``, ``treatment_date``, ``half_life_days``."""
        return {
            "air_kerma_strength": self.air_kerma,
            "date": self.date,
            "treatment_date": self.treatment_date,
            "half_life_days": self.half_life_days,
        }


def check_air_kerma(air_kerma: float, name: str) -> float:
    """``air_kerma`` (U) as a float, if it is finite and at least :data:`MIN_AIR_KERMA`;
    else :class:`InputError` naming ``name``."""
    return checks.at_least(air_kerma, MIN_AIR_KERMA, name, "U")


def calibration(
    air_kerma: float, date: str, treatment_date: str, half_life_days: float
) -> Calibration:
    """A checked :class:`Calibration`.

    Raises:
        InputError: naming ``calibration_date`` or ``treatment_date`` when a date does not
            parse, one gives a UTC offset and the other not, or the treatment comes before
            the calibration.
    """
    start = parse_moment(date, "calibration_date")
    end = parse_moment(treatment_date, "treatment_date")
    if (start.tzinfo is None) != (end.tzinfo is None):
        raise InputError(
            "treatment_date", "and calibration_date must both give a UTC offset or neither"
        )
    if end < start:
        raise InputError(
            "treatment_date", f"{treatment_date} is before the calibration date {date}"
        )
    checks.positive(half_life_days, "half_life_days", "days")
    found = Calibration(float(air_kerma), str(date), str(treatment_date), float(half_life_days))
    if found.treatment_air_kerma < MIN_AIR_KERMA:
        raise InputError(
            "treatment_date",
            f"the source has decayed to {found.treatment_air_kerma:.3g} U by {treatment_date} "
            f"({found.elapsed_days:.0f} days after its calibration), below {MIN_AIR_KERMA:g} U",
        )
    return found
