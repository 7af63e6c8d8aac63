"""GPS time to UTC, and the boot clock -> UTC mapping of a log.

GPS time runs without leap seconds from its epoch, 1980-01-06T00:00:00 UTC (POSIX 315964800);
a receiver's week number and milliseconds of week count it. UTC = GPS - (GPS - UTC offset),
the offset being the number of leap seconds inserted since 1980: 18 s since 2017-01-01.

Which offset is in force is read from :data:`LEAP_SECONDS`, the table of IERS Bulletin C
(equivalently the IANA ``leap-seconds.list``: TAI - UTC minus the 19 s TAI - GPS), by the GPS
time itself. No leap second has been inserted since 2017-01-01 and IERS has announced none up
to the table's end of validity, :data:`LEAP_TABLE_VALID_UNTIL`; a GPS time after that date is
converted with the last offset and the reader says so in its notes. ArduPilot does the same
(its GPS driver subtracts a fixed 18 s, ``GPS_LEAPSECONDS_MILLIS``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.io.logs.model import TimeMapping

__all__ = ["GPS_EPOCH_POSIX", "LEAP_SECONDS", "gps_to_utc", "leap_seconds_at", "fit_time_mapping"]

GPS_EPOCH_POSIX = 315964800.0  # 1980-01-06T00:00:00Z
SECONDS_PER_WEEK = 604800.0

#: (UTC POSIX second from which it holds, GPS - UTC in seconds)
LEAP_SECONDS: tuple[tuple[int, int], ...] = (
    (315964800, 0),    # 1980-01-06
    (362793600, 1),    # 1981-07-01
    (394329600, 2),    # 1982-07-01
    (425865600, 3),    # 1983-07-01
    (489024000, 4),    # 1985-07-01
    (567993600, 5),    # 1988-01-01
    (631152000, 6),    # 1990-01-01
    (662688000, 7),    # 1991-01-01
    (709948800, 8),    # 1992-07-01
    (741484800, 9),    # 1993-07-01
    (773020800, 10),   # 1994-07-01
    (820454400, 11),   # 1996-01-01
    (867715200, 12),   # 1997-07-01
    (915148800, 13),   # 1999-01-01
    (1136073600, 14),  # 2006-01-01
    (1230768000, 15),  # 2009-01-01
    (1341100800, 16),  # 2012-07-01
    (1435708800, 17),  # 2015-07-01
    (1483228800, 18),  # 2017-01-01
)
#: IERS Bulletin C announced no leap second at the end of 2025; the table holds until then.
LEAP_TABLE_VALID_UNTIL = 1782777600  # 2026-06-30T00:00:00Z (next possible insertion)

_STARTS_GPS = np.array([s - GPS_EPOCH_POSIX + n for s, n in LEAP_SECONDS])  # in GPS seconds
_OFFSETS = np.array([n for _, n in LEAP_SECONDS])


def leap_seconds_at(gps_seconds: ArrayLike) -> NDArray[np.int64]:
    """GPS - UTC (s) in force at ``gps_seconds`` (seconds since the GPS epoch, GPS scale)."""
    g = np.asarray(gps_seconds, dtype=np.float64)
    i = np.searchsorted(_STARTS_GPS, g, side="right") - 1
    return _OFFSETS[np.clip(i, 0, None)]


def gps_to_utc(week: ArrayLike, ms: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """UTC POSIX seconds of GPS ``week`` (full week number, not modulo 1024) and milliseconds
    of week ``ms``, and the leap seconds subtracted from each."""
    g = np.asarray(week, dtype=np.float64) * SECONDS_PER_WEEK + np.asarray(ms, np.float64) / 1e3
    leap = leap_seconds_at(g)
    return GPS_EPOCH_POSIX + g - leap, leap


def fit_time_mapping(t_boot: ArrayLike, utc: ArrayLike, source: str) -> TimeMapping | None:
    """Boot clock -> UTC from pairs (``t_boot``, ``utc``), robust to outliers.

    The offset is the median of ``utc - t_boot``; pairs farther than 1 s from it are not used
    (a time jump, a bad message). Over more than 60 s of pairs a clock drift (rate error of the
    boot clock, typically tens of ppm) is fitted too. None without a usable pair.
    """
    t = np.asarray(t_boot, dtype=np.float64)
    u = np.asarray(utc, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(u)
    t, u = t[ok], u[ok]
    if t.size == 0:
        return None
    d = u - t
    med = float(np.median(d))
    good = np.abs(d - med) < 1.0
    t, d = t[good], d[good]
    t_ref = float(np.median(t))
    drift = 0.0
    if t.size >= 10 and t.max() - t.min() > 60.0:
        drift = float(np.polyfit(t - t_ref, d, 1)[0])
        if abs(drift) > 1e-3:  # 1000 ppm: not a crystal, a bad fit
            drift = 0.0
    offset = float(np.median(d - drift * (t - t_ref)))
    res = d - offset - drift * (t - t_ref)
    return TimeMapping(source=source, offset_s=offset, drift=drift, t_ref_s=t_ref,
                       samples=int(t.size), residual_s=float(np.sqrt(np.mean(res ** 2))),
                       max_residual_s=float(np.max(np.abs(res))))
