"""Which kind of log a file is, read from its content (never its name).

* **ULog** (PX4): the 7-byte magic ``'U' 'L' 'o' 'g' 0x01 0x12 0x35``, then a version byte and
  the 8-byte start timestamp (PX4 ULog file format, "File Header").
* **DataFlash** (ArduPilot ``.bin``): messages start with ``0xA3 0x95`` and a type byte; a log
  begins with the FMT message (type 128 = ``0x80``) that describes FMT itself.
* **Telemetry log** (``.tlog``, written by MAVProxy, Mission Planner, QGroundControl): each
  MAVLink frame is preceded by the ground station's receive time, an 8-byte big-endian count of
  microseconds since 1970; the frame starts with ``0xFE`` (MAVLink 1) or ``0xFD`` (MAVLink 2).
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

from polnav.errors import PolnavError

__all__ = ["detect_format", "sniff_format"]

ULOG_MAGIC = b"ULog\x01\x12\x35"
DF_HEAD = b"\xa3\x95"
#: plausible receive times of a telemetry log: 2000-01-01 .. 2100-01-01, in microseconds
TLOG_MIN_US = 946684800 * 10**6
TLOG_MAX_US = 4102444800 * 10**6


def _tlog_frame_len(buf: bytes, pos: int) -> int | None:
    """Length of the timestamp + MAVLink frame starting at ``pos``, or None if not one."""
    if pos + 10 > len(buf):
        return None
    (ts,) = struct.unpack_from(">Q", buf, pos)
    if not TLOG_MIN_US <= ts <= TLOG_MAX_US:
        return None
    magic = buf[pos + 8]
    plen = buf[pos + 9]
    if magic == 0xFE:
        return 8 + 6 + plen + 2
    if magic == 0xFD:
        if pos + 11 > len(buf):
            return None
        signed = buf[pos + 10] & 0x01
        return 8 + 10 + plen + 2 + (13 if signed else 0)
    return None


def sniff_format(head: bytes) -> str | None:
    """``"ulog"``, ``"dataflash"``, ``"tlog"`` or None from the first bytes of a file."""
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(DF_HEAD + b"\x80"):
        return "dataflash"
    n = _tlog_frame_len(head, 0)
    if n is not None:
        # a second frame right after the first makes it sure; a file of one frame is a tlog too
        if n >= len(head) or _tlog_frame_len(head, n) is not None:
            return "tlog"
    # DataFlash with leading garbage (a log pulled from a corrupted card): FMT within 4 KiB
    i = head.find(DF_HEAD + b"\x80\x59")  # FMT of FMT: type 128, length 89
    if 0 <= i < 4096:
        return "dataflash"
    return None


def detect_format(path) -> str:
    """``"dataflash"``, ``"tlog"`` or ``"ulog"`` for the log at ``path``, from its content.

    Raises :class:`PolnavError` for a missing, unreadable, empty or unrecognised file, saying
    what it is not.
    """
    p = Path(path)
    if p.is_dir():
        raise PolnavError(f"{p}: is a folder, not a flight log")
    try:
        with open(p, "rb") as f:
            head = f.read(8192)
    except FileNotFoundError:
        raise PolnavError(f"{p}: no such file") from None
    except OSError as e:
        raise PolnavError(f"{p}: cannot read: {e.strerror or e}") from None
    if not head:
        raise PolnavError(f"{p}: is empty (0 bytes), not a flight log")
    fmt = sniff_format(head)
    if fmt is None:
        size = os.path.getsize(p)
        what = _looks_like(head)
        raise PolnavError(
            f"{p}: not a flight log polnav reads ({size} bytes{', ' + what if what else ''}): "
            "no PX4 ULog header ('ULog' magic), no ArduPilot DataFlash FMT message "
            "(0xA3 0x95 0x80) and no MAVLink telemetry frame (8-byte big-endian microsecond "
            "time, then 0xFE or 0xFD)")
    return fmt


def _looks_like(head: bytes) -> str:
    if head.startswith(b"FMT,") or head.lstrip().startswith(b"FMT, "):
        return "it looks like a DataFlash text log (.log), which polnav does not read: " \
               "convert it with mavlogdump or read the .bin"
    try:
        head.decode("utf-8")
        return "it is text"
    except UnicodeDecodeError:
        return ""
