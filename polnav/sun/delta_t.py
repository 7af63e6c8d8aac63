"""Delta T = TT - UT from the Espenak & Meeus (2006) polynomial fits."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.sun._tables import DELTA_T_PIECES
from polnav.timeconv import to_posix_seconds

__all__ = ["delta_t_espenak_meeus"]

_DELTA_T_STARTS = np.array([p[0] for p in DELTA_T_PIECES[1:]])


def delta_t_espenak_meeus(time: ArrayLike) -> NDArray[np.float64]:
    """Delta T = TT - UT in seconds from the Espenak & Meeus (2006) polynomial fits.

    NASA/TP-2006-214141 ("Five Millennium Canon of Solar Eclipses"), as in
    ``pvlib.spa.calculate_deltat``: the piece is chosen by the UTC calendar year and evaluated at
    ``y = year + (month - 0.5) / 12``, so the value steps once a month. Defined for the years
    -1999..3000; the fits after 2005 are predictions (about 5 s above the observed value in
    2024). ``time`` takes any form :func:`polnav.timeconv.to_posix_seconds` accepts.
    """
    t = to_posix_seconds(time)
    days = np.floor(t / 86400.0).astype(np.int64)
    if days.size == 0:
        return np.zeros(days.shape)
    first, last = int(days.min()), int(days.max())
    if last - first < 4 * days.size + 64:  # a table over the days spanned, then a gather
        table = _delta_t_of_days(np.arange(first, last + 1))
        return np.asarray(table[days - first])
    return _delta_t_of_days(days)


def _delta_t_of_days(days: NDArray[np.int64]) -> NDArray[np.float64]:
    """:func:`delta_t_espenak_meeus` for whole days since 1970-01-01 (UTC)."""
    months = days.astype("datetime64[D]").astype("datetime64[M]").astype(np.int64)
    year, month0 = np.divmod(months, 12)
    year = year + 1970
    if year.size and (year.min() < -1999 or year.max() > 3000):
        bad = year[(year < -1999) | (year > 3000)].flat[0]
        raise PolnavError(f"the Espenak & Meeus Delta T fits cover the years -1999..3000, not "
                          f"{bad}: pass delta_t_s")
    y = year + (month0 + 0.5) / 12.0
    piece = np.searchsorted(_DELTA_T_STARTS, year, side="right")
    out = np.empty(y.shape)
    present = np.flatnonzero(np.bincount(piece.reshape(-1), minlength=len(DELTA_T_PIECES)))
    for k in present:
        _, y0, scale, coeffs = DELTA_T_PIECES[k]
        sel = Ellipsis if len(present) == 1 else (piece == k)
        u = (y[sel] - y0) / scale
        acc = np.full(u.shape, coeffs[-1])
        for c in coeffs[-2::-1]:
            acc = acc * u + c
        out[sel] = acc
    return out


# ---------------------------------------------------------------------------------------------
