"""Population tables: stature and body-mass percentiles by sex, shipped as CSV under ``qpreach/data/anthropometry``.

``ansur2`` (``ansur2_percentiles.csv``): the 2012 US Army Anthropometric Survey (ANSUR II), percentiles 1–99 of
measured stature (m) and body mass (kg) of 1,986 women and 4,082 men, computed from the public working
databases (source and method in the folder's README).
"""

from __future__ import annotations

import csv
import functools
import io
from importlib import resources
from typing import NamedTuple

from ..exceptions import TaskFileError, UnknownNameError

__all__ = ["PERCENTILE_RANGE", "SEXES", "Anthropometry", "available_populations", "percentile_subject"]

#: Percentiles a table holds (whole numbers, inclusive).
PERCENTILE_RANGE = (1, 99)
SEXES = ("female", "male")
_SUFFIX = "_percentiles.csv"


class Anthropometry(NamedTuple):
    """Stature (m) and body mass (kg) of one percentile of one sex of a population table."""

    population: str
    sex: str
    percentile: int
    stature: float
    mass: float


def _folder():
    return resources.files("qpreach.data").joinpath("anthropometry")


def available_populations() -> list[str]:
    """Names of the shipped population tables (``ansur2``)."""
    return sorted(p.name.removesuffix(_SUFFIX) for p in _folder().iterdir() if p.name.endswith(_SUFFIX))


@functools.cache
def _table(population: str) -> dict[tuple[str, int], tuple[float, float]]:
    if population not in available_populations():
        raise UnknownNameError("population", population, available_populations())
    text = _folder().joinpath(population + _SUFFIX).read_text(encoding="utf-8")
    return {
        (row["sex"], int(row["percentile"])): (float(row["stature_m"]), float(row["mass_kg"]))
        for row in csv.DictReader(io.StringIO(text))
    }


def percentile_subject(population: str, sex: str, percentile: object) -> Anthropometry:
    """The stature and mass of ``percentile`` (whole number from 1 to 99) of ``sex`` in ``population``.

    Both are taken at the same percentile (the manikin convention; see the data README for what that means).
    Raises :class:`~qpreach.exceptions.UnknownNameError` for an unknown population or sex and
    :class:`~qpreach.exceptions.TaskFileError` for a percentile that is not a whole number in [1, 99].
    """
    table = _table(population)
    if sex not in SEXES:
        raise UnknownNameError("sex", sex, SEXES)
    low, high = PERCENTILE_RANGE
    whole = isinstance(percentile, int) and not isinstance(percentile, bool)
    if not whole or not low <= percentile <= high:
        raise TaskFileError(f"percentile must be a whole number from {low} to {high}, got {percentile!r}")
    stature, mass = table[(sex, percentile)]
    return Anthropometry(population, sex, percentile, stature, mass)
