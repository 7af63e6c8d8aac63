"""The DataFlash (``.bin``) decoder: the message walk and the per-type numpy columns.

The format (ArduPilot's ``AP_Logger``, "Onboard Message Log Messages" in the ArduPilot docs):
each message is ``0xA3 0x95``, a type byte and a packed little-endian body laid out by the FMT
message of that type (type, length including the 3-byte header, 4-char name, format
characters, comma-separated column names). Format characters: ``b B h H i I q Q`` integers,
``f d g`` float32 / float64 / float16, ``n N Z`` char[4] / char[16] / char[64], ``a``
int16[32], ``c C`` int16 / uint16 * 0.01, ``e E`` int32 / uint32 * 0.01, ``L`` int32 latitude
or longitude * 1e-7, ``M`` uint8 flight mode. Newer logs add FMTU (each column's unit and
multiplier ids), UNIT and MULT; a column whose format character carries no multiplier takes
the FMTU one (so ``MAG.MagX`` ``h`` with multiplier ``C`` = 1e-3 and unit ``G`` is milligauss).

The walk follows the messages one by one (their lengths come from the FMT messages), checks
that each is followed by another header, and on anything else skips to the next ``0xA3 0x95``,
counting the skipped bytes. Columns are then decoded per message type as numpy structured
arrays, without per-message Python work.
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path

import numpy as np

from polnav.errors import PolnavError

__all__ = ["DataFlashFile", "FORMAT_CHARS"]

#: format character -> (numpy dtype, multiplier the character implies)
FORMAT_CHARS: dict[str, tuple[str, float | None]] = {
    "a": ("(32,)<i2", None), "b": ("i1", None), "B": ("u1", None), "h": ("<i2", None),
    "H": ("<u2", None), "i": ("<i4", None), "I": ("<u4", None), "f": ("<f4", None),
    "d": ("<f8", None), "g": ("<f2", None), "n": ("S4", None), "N": ("S16", None),
    "Z": ("S64", None), "c": ("<i2", 0.01), "C": ("<u2", 0.01), "e": ("<i4", 0.01),
    "E": ("<u4", 0.01), "L": ("<i4", 1e-7), "M": ("u1", None), "q": ("<i8", None),
    "Q": ("<u8", None),
}
#: ArduPilot's multiplier ids (AP_Logger LogStructure.h), used when the log has no MULT
DEFAULT_MULTS = {"-": None, "?": None, "2": 1e2, "1": 1e1, "0": 1.0, "A": 1e-1, "B": 1e-2,
                 "C": 1e-3, "D": 1e-4, "E": 1e-5, "F": 1e-6, "G": 1e-7, "I": 1e-9,
                 "!": 3.6, "/": 3600.0}
HEAD = b"\xa3\x95"
FMT_TYPE = 0x80


class _Fmt:
    __slots__ = ("type", "length", "name", "format", "columns", "dtype", "units", "mults")

    def __init__(self, type_, length, name, format_, columns):
        self.type, self.length, self.name = type_, length, name
        self.format, self.columns = format_, columns
        self.dtype = np.dtype([(c, FORMAT_CHARS[f][0]) for c, f in zip(columns, format_)])
        self.units: dict[str, str] = {}
        self.mults: dict[str, float | None] = {}


def _text(b: bytes) -> str:
    return b.split(b"\0", 1)[0].decode("ascii", "replace")


def _parse_fmt(body: bytes) -> _Fmt | str:
    """A FMT body -> format, or the reason it is not a believable one."""
    if len(body) != 86:
        return "short FMT"
    type_, length = body[0], body[1]
    name, fmt, cols = _text(body[2:6]), _text(body[6:22]), _text(body[22:86])
    if not re.fullmatch(r"[A-Z0-9_]{1,4}", name):
        return f"FMT with a bad name {name!r}"
    if any(c not in FORMAT_CHARS for c in fmt):
        return f"FMT {name} with unknown format characters {fmt!r}"
    columns = cols.split(",") if cols else []
    if len(columns) != len(fmt) or len(set(columns)) != len(columns) or \
            not all(re.fullmatch(r"[A-Za-z0-9_.\[\]]+", c) for c in columns):
        return f"FMT {name} whose columns do not match its format"
    f = _Fmt(type_, length, name, fmt, columns)
    if f.dtype.itemsize + 3 != length:
        return f"FMT {name} whose length {length} does not match its format {fmt!r}"
    return f


class DataFlashFile:
    """A DataFlash log indexed by message type: ``columns(name)`` gives its decoded columns.

    Construction walks the whole file once; ``notes`` says what could not be read.
    """

    def __init__(self, path):
        self.path = Path(path)
        try:
            data = self.path.read_bytes()
        except OSError as e:
            raise PolnavError(f"{self.path}: cannot read: {e.strerror or e}") from None
        self.notes: list[str] = []
        self._data = np.frombuffer(data, dtype=np.uint8)
        self.formats: dict[int, _Fmt] = {}
        self.by_name: dict[str, _Fmt] = {}
        offsets: dict[int, list[int]] = defaultdict(list)
        n = len(data)
        pos = 0
        skipped = 0
        skips = 0
        first_skip = None
        bad_fmts: list[str] = []
        truncated = False
        fmt_len = 89
        while pos + 3 <= n:
            ok = False
            if data[pos] == 0xA3 and data[pos + 1] == 0x95:
                typ = data[pos + 2]
                length = fmt_len if typ == FMT_TYPE else (
                    self.formats[typ].length if typ in self.formats else 0)
                if length:
                    end = pos + length
                    if end > n:
                        truncated = True
                        break
                    # the next message must start right after (or the file end)
                    if end + 2 > n or data[end] == 0xA3 and data[end + 1] == 0x95 or \
                            not any(data[end:min(n, end + 64)]):
                        ok = True
                        if typ == FMT_TYPE:
                            f = _parse_fmt(data[pos + 3:end])
                            if isinstance(f, str):
                                bad_fmts.append(f)
                            elif f.type == FMT_TYPE:
                                pass
                            elif f.type in self.formats and (
                                    self.formats[f.type].format != f.format or
                                    self.formats[f.type].columns != f.columns):
                                bad_fmts.append(f"a second FMT for type {f.type} that "
                                                f"disagrees with the first ({f.name})")
                            else:
                                self.formats[f.type] = f
                                self.by_name.setdefault(f.name, f)
                        else:
                            offsets[typ].append(pos)
                        pos = end
                        continue
            if not ok:
                nxt = data.find(HEAD, pos + 1)
                if nxt < 0:
                    rest = data[pos:]
                    if any(rest):
                        skipped += n - pos
                        skips += 1
                        first_skip = pos if first_skip is None else first_skip
                    break
                skipped += nxt - pos
                skips += 1
                first_skip = pos if first_skip is None else first_skip
                pos = nxt
        if skipped:
            self.notes.append(f"skipped {skipped} unreadable bytes in {skips} place(s), the "
                              f"first at offset {first_skip}")
        if truncated:
            self.notes.append(f"the last message is cut off at offset {pos} (file of {n} bytes)")
        if bad_fmts:
            self.notes.append(f"ignored {len(bad_fmts)} bad FMT message(s): {bad_fmts[0]}")
        self._offsets = {t: np.asarray(o, dtype=np.int64) for t, o in offsets.items()}
        if not self.formats:
            raise PolnavError(f"{self.path}: no readable FMT message: not a usable DataFlash "
                              "log" + (f" ({self.notes[0]})" if self.notes else ""))
        self._units()

    def has(self, name: str) -> bool:
        f = self.by_name.get(name)
        return f is not None and f.type in self._offsets

    def raw(self, name: str) -> np.ndarray | None:
        """The structured array of every message ``name``, undecoded; None if absent."""
        f = self.by_name.get(name)
        if f is None or f.type not in self._offsets:
            return None
        offs = self._offsets[f.type]
        idx = offs[:, None] + np.arange(3, f.length)[None, :]
        rows = np.ascontiguousarray(self._data[idx])
        return rows.view(f.dtype).reshape(-1)

    def columns(self, name: str) -> dict[str, np.ndarray] | None:
        """Columns of message ``name`` as the log's engineering values: numbers as float64
        with the format character's own multiplier applied (``c`` centi-units -> units,
        ``L`` degE7 -> degrees), others raw (``TimeUS`` µs, ``GMS`` ms, ``MagX`` mGauss);
        text as str arrays. :meth:`base` applies the FMTU multiplier."""
        rec = self.raw(name)
        if rec is None:
            return None
        f = self.by_name[name]
        out = {}
        for c, ch in zip(f.columns, f.format):
            v = rec[c]
            if ch in "nNZ":
                out[c] = np.array([_text(x) for x in v.tolist()], dtype=object)
                continue
            v = v.astype(np.float64)
            mult = FORMAT_CHARS[ch][1]
            if mult is not None:
                v = v * mult
            out[c] = v
        return out

    def base(self, name: str, column: str, v: np.ndarray, default_mult: float) -> np.ndarray:
        """``v`` (from :meth:`columns`) in the column's base unit (FMTU's unit without prefix):
        unchanged when the format character carried the multiplier, times the FMTU
        multiplier when the log has one, else times ``default_mult`` (what ArduPilot logs
        without FMTU used)."""
        f = self.by_name[name]
        ch = f.format[f.columns.index(column)]
        if FORMAT_CHARS[ch][1] is not None:
            return v
        if column in f.mults:
            m = f.mults[column]
            return v if m is None else v * m
        return v * default_mult

    def unit(self, name: str, column: str) -> str | None:
        f = self.by_name.get(name)
        return None if f is None else f.units.get(column)

    def _units(self) -> None:
        """Apply FMTU / UNIT / MULT where the log has them."""
        units, mults = {}, dict(DEFAULT_MULTS)
        u = self.raw("UNIT")
        if u is not None:
            for i, lab in zip(u["Id"].tolist(), u["Label"].tolist()):
                units[chr(i & 0xFF)] = _text(lab)
        m = self.raw("MULT")
        if m is not None:
            for i, mu in zip(m["Id"].tolist(), m["Mult"].tolist()):
                mults[chr(i & 0xFF)] = float("%.7g" % mu) if np.isfinite(mu) else None
        fu = self.raw("FMTU")
        if fu is None:
            return
        for typ, uid, mid in zip(fu["FmtType"].tolist(), fu["UnitIds"].tolist(),
                                 fu["MultIds"].tolist()):
            f = self.formats.get(typ)
            if f is None:
                continue
            uid, mid = _text(uid), _text(mid)
            for c, a, b in zip(f.columns, uid, mid):
                if a in units:
                    f.units[c] = units[a]
                elif a not in "-":
                    f.units[c] = a
                f.mults[c] = mults.get(b)


# --- the reader -----------------------------------------------------------------------------
