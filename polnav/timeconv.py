"""Times in, POSIX seconds out (docs/conventions.md: times are UTC).

polnav takes a time as any of

* an ISO 8601 string **with a zone** (``2012-07-05T12:00:00+01:00``, ``...Z``);
* a timezone-aware :class:`datetime.datetime`;
* a :class:`numpy.datetime64` of any unit, **taken as UTC**;
* POSIX seconds (``int`` / ``float``: seconds since 1970-01-01T00:00:00Z, leap seconds not
  counted);
* a sequence or array of these (any nesting; the result keeps its shape).

and turns it into POSIX seconds as ``float64`` (resolution about 0.24 microseconds near 2025).
A time without a zone is refused rather than guessed: there is no silent local time.
"""

from __future__ import annotations

import datetime as _dt
import math
import numbers
import re
from decimal import Decimal

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError

__all__ = ["to_iso_utc", "to_posix_seconds"]

_EPOCH = _dt.datetime(1970, 1, 1, tzinfo=_dt.UTC)
_UTC_RULE = (
    "times must carry a zone: add a zone such as +00:00 or Z, "
    "or pass numpy.datetime64 which is taken as UTC"
)
# Fractional seconds after hh:mm:ss (extended) or Thhmmss (basic format); parsed here, not by
# datetime.fromisoformat, which truncates beyond microseconds.
_FRACTION = re.compile(r"(?:(?<=\d\d:\d\d:\d\d)|(?<=[Tt ]\d{6}))[.,](\d+)")
# Sub-second datetime64 units and their number of units per second.
_SUBSECOND = {"ms": 10**3, "us": 10**6, "ns": 10**9, "ps": 10**12, "fs": 10**15, "as": 10**18}


def to_posix_seconds(time) -> NDArray[np.float64]:
    """POSIX seconds (UTC) of ``time``, as a ``float64`` array of the input's shape.

    Accepts the forms listed in the module docstring. ``datetime64`` and numeric arrays are
    converted without Python loops; strings and ``datetime`` objects one by one. Sub-second
    digits are kept down to the resolution of ``float64``.

    Raises :class:`~polnav.errors.PolnavError` for a naive ``datetime``, an ISO string without
    a zone, NaN, NaT, infinity, or anything it cannot parse.
    """
    if isinstance(time, np.ndarray):
        arr = time
    elif isinstance(time, (str, _dt.datetime, _dt.date, np.datetime64, bool, np.bool_)) or \
            isinstance(time, numbers.Number):
        return np.asarray(_scalar_seconds(time), dtype=np.float64)
    else:
        try:
            arr = np.asarray(time)
        except (ValueError, TypeError) as exc:
            raise PolnavError(f"cannot read times from {type(time).__name__}: {exc}") from None
    kind = arr.dtype.kind
    if kind == "M":
        return _datetime64_seconds(arr)
    if kind in "iuf":
        out = arr.astype(np.float64)
        if not np.all(np.isfinite(out)):
            bad = out[~np.isfinite(out)].flat[0]
            raise PolnavError(f"time in POSIX seconds must be finite, got {bad}")
        return out
    if kind in "OUS":
        flat = arr.reshape(-1)
        out = np.empty(flat.shape, dtype=np.float64)
        for i, item in enumerate(flat):
            out[i] = _scalar_seconds(item)
        return out.reshape(arr.shape)
    raise PolnavError(
        f"time must be an ISO 8601 string with a zone, an aware datetime, numpy.datetime64 or "
        f"POSIX seconds; got an array of dtype {arr.dtype}"
    )


def to_iso_utc(posix_seconds) -> str:
    """ISO 8601 UTC string (``...Z``) of one time in POSIX seconds, for JSON files.

    Uses the fewest fractional digits (at most 9) that read back, through
    :func:`to_posix_seconds`, to the same ``float64``; whole seconds get none:
    ``to_iso_utc(1341486000.25) == "2012-07-05T11:00:00.25Z"``.
    """
    arr = np.asarray(posix_seconds)
    if arr.ndim != 0 or arr.dtype.kind not in "iuf":
        raise PolnavError(f"to_iso_utc takes one number of POSIX seconds, got {posix_seconds!r}")
    value = arr.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise PolnavError(f"time in POSIX seconds must be finite, got {value}")
    exact = Decimal(repr(value)) if isinstance(value, float) else Decimal(value)
    whole = math.floor(exact)
    nanos = int(((exact - whole) * 10**9).to_integral_value())  # round half even, 0..1e9
    whole, nanos = whole + nanos // 10**9, nanos % 10**9
    try:
        t = _EPOCH + _dt.timedelta(seconds=whole)
    except OverflowError:
        raise PolnavError(f"time {value} s is outside the years 1..9999") from None
    digits = f"{nanos:09d}".rstrip("0")
    return (f"{t.year:04d}-{t.month:02d}-{t.day:02d}T{t.hour:02d}:{t.minute:02d}:{t.second:02d}"
            + ("." + digits if digits else "") + "Z")


def _scalar_seconds(item) -> float:
    """POSIX seconds of one time given in any accepted form."""
    if isinstance(item, str):
        return _iso_seconds(item)
    if isinstance(item, np.str_):
        return _iso_seconds(str(item))
    if isinstance(item, bytes):
        return _iso_seconds(item.decode("ascii", "replace"))
    if isinstance(item, np.datetime64):
        return float(_datetime64_seconds(np.asarray(item)))
    if isinstance(item, _dt.datetime):
        if item.tzinfo is None or item.utcoffset() is None:
            raise PolnavError(f"naive datetime {item.isoformat()!r}: {_UTC_RULE}")
        nanos = getattr(item, "nanosecond", 0)  # pandas.Timestamp keeps nanoseconds
        return (item - _EPOCH).total_seconds() + nanos * 1e-9
    if isinstance(item, _dt.date):
        raise PolnavError(f"a date without a time of day ({item.isoformat()}) is not a time: {_UTC_RULE}")
    if isinstance(item, (bool, np.bool_)):
        raise PolnavError(f"time must not be a boolean, got {item!r}")
    if isinstance(item, numbers.Real):
        try:
            value = float(item)
        except OverflowError:
            raise PolnavError(f"time in POSIX seconds is too large for a float: {item!r:.40}") from None
        if not math.isfinite(value):
            raise PolnavError(f"time in POSIX seconds must be finite, got {value}")
        return value
    raise PolnavError(
        f"time must be an ISO 8601 string with a zone, an aware datetime, numpy.datetime64 or "
        f"POSIX seconds; got {type(item).__name__} {item!r}"
    )


def _iso_seconds(text: str) -> float:
    """POSIX seconds of an ISO 8601 string that carries a zone."""
    s = text.strip()
    fraction = Decimal(0)
    m = _FRACTION.search(s)
    if m:
        fraction = Decimal("0." + m.group(1))
        s = s[: m.start()] + s[m.end():]
    try:
        stamp = _dt.datetime.fromisoformat(s)
    except ValueError:
        raise PolnavError(
            f"cannot parse time {text!r}: expected ISO 8601 with a zone, "
            f"e.g. 2012-07-05T12:00:00+01:00 or 2012-07-05T11:00:00Z"
        ) from None
    if stamp.tzinfo is None or stamp.utcoffset() is None:
        raise PolnavError(f"time {text!r} has no zone: {_UTC_RULE}")
    whole = (stamp - _EPOCH) // _dt.timedelta(seconds=1)
    return float(Decimal(whole) + fraction)


def _datetime64_seconds(arr: np.ndarray) -> NDArray[np.float64]:
    """POSIX seconds of a datetime64 array (any unit, taken as UTC), vectorized.

    Sub-second units are divided as Python integers, ``ticks / per_second``, which rounds
    correctly: the same float64 as the ISO string and ``datetime`` paths give for the same
    instant, and a nanosecond stamp keeps what float64 can hold.
    """
    unit, count = np.datetime_data(arr.dtype)
    if unit == "generic":
        if np.all(np.isnat(arr)):
            raise PolnavError("time is NaT (not a time)")
        raise PolnavError("numpy.datetime64 without a unit cannot be read as a time")
    if np.any(np.isnat(arr)):
        raise PolnavError("time contains NaT (not a time)")
    if unit in _SUBSECOND:
        ticks = arr.astype(f"datetime64[{unit}]").view(np.int64)
        per_second = _SUBSECOND[unit]
        out = np.fromiter((n / per_second for n in ticks.ravel().tolist()), dtype=np.float64, count=ticks.size)
        return out.reshape(ticks.shape)
    return arr.astype("datetime64[s]").view(np.int64).astype(np.float64)
