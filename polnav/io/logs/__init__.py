"""Flight logs: ArduPilot DataFlash ``.bin``, MAVLink telemetry ``.tlog`` and PX4 ``.ulg``
read into one :class:`FlightLog` (docs/logs.md).

``read_log(path)`` detects the format from the content (never the file name) and returns the
IMU instances, the autopilot's attitude, magnetometer, GPS with UTC, identity, text messages
and modes in polnav's frames and SI units, with ``notes`` saying what was dropped or assumed;
anything it cannot read is a :class:`~polnav.errors.PolnavError` naming the file.
"""

from __future__ import annotations

from pathlib import Path

from polnav.errors import PolnavError
from polnav.io.logs.dataflash import read_dataflash
from polnav.io.logs.detect import detect_format
from polnav.io.logs.gps_time import gps_to_utc, leap_seconds_at
from polnav.io.logs.model import (Attitude, FlightLog, GpsTrack, Identity, ImuInstance,
                                  LogEvent, MagInstance, TimeMapping)
from polnav.io.logs.tlog import read_tlog
from polnav.io.logs.ulog import read_ulog

__all__ = [
    "Attitude", "FlightLog", "GpsTrack", "Identity", "ImuInstance", "LogEvent", "MagInstance",
    "TimeMapping", "detect_format", "gps_to_utc", "leap_seconds_at", "read_dataflash",
    "read_log", "read_tlog", "read_ulog",
]

_READERS = {"dataflash": read_dataflash, "tlog": read_tlog, "ulog": read_ulog}


def read_log(path) -> FlightLog:
    """Read the flight log at ``path`` (any of the three formats, found from its content).

    Returns a :class:`FlightLog`; raises :class:`PolnavError` with the reason for a file that
    is missing, empty, not a log, or has nothing polnav can use. Never lets a parser's own
    exception through.
    """
    p = Path(path)
    fmt = detect_format(p)
    try:
        return _READERS[fmt](p)
    except PolnavError:
        raise
    except RecursionError as e:
        raise PolnavError(f"{p}: the {fmt} parser gave up (recursion): the file is "
                          "corrupted") from e
    except MemoryError as e:
        raise PolnavError(f"{p}: ran out of memory reading it as {fmt}: the file is corrupted "
                          "or too large") from e
    except Exception as e:  # a parser's failure on a corrupted file, said with the file
        raise PolnavError(f"{p}: cannot read it as a {fmt} log: {type(e).__name__}: {e}") from e
