"""ArduPilot DataFlash (``.bin``) logs, decoded with numpy.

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
from polnav.io.logs._build import finish, make_attitude, make_gps, make_imu, make_mag
from polnav.io.logs.gps_time import LEAP_TABLE_VALID_UNTIL, fit_time_mapping, gps_to_utc
from polnav.io.logs.model import FlightLog, Identity, LogEvent

__all__ = ["read_dataflash", "DataFlashFile"]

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

_VEHICLES = ("ArduPlane", "ArduCopter", "ArduRover", "ArduSub", "Rover", "AntennaTracker",
             "Blimp", "ArduHeli", "APMrover2", "AP_Periph")
_DEG = np.pi / 180.0


def _time_s(c: dict) -> np.ndarray:
    if "TimeUS" in c:
        return c["TimeUS"] * 1e-6
    if "TimeMS" in c:
        return c["TimeMS"] * 1e-3
    raise KeyError("TimeUS")


def _instances(df: DataFlashFile, base: str, inst_col: str) -> list[tuple[int, str, dict]]:
    """(instance, message name, columns) of a sensor logged either as one message with an
    instance column (``IMU`` with ``I``) or as numbered messages (``IMU``, ``IMU2``, ...)."""
    out = []
    c = df.columns(base)
    if c is not None:
        if inst_col in c:
            inst = c[inst_col].astype(np.int64)
            for i in np.unique(inst):
                sel = inst == i
                out.append((int(i), f"{base}", {k: v[sel] for k, v in c.items()}))
        else:
            out.append((0, base, c))
    for k in range(1, 8):
        c = df.columns(f"{base}{k + 1}")
        if c is not None:
            out.append((k, f"{base}{k + 1}", c))
    return out


def _angle_rad(df: DataFlashFile, msg: str, col: str, v: np.ndarray) -> np.ndarray:
    """An angle column in radians, by the log's FMTU unit and multiplier: degrees (``d``,
    heading ``h``) unless it says radians; without FMTU, degrees (``c`` centidegrees scaled by
    the format character)."""
    v = df.base(msg, col, v, 1.0)
    u = df.unit(msg, col)
    if u in ("rad", "r"):
        return v
    return v * _DEG


def read_dataflash(path) -> FlightLog:
    """Read an ArduPilot DataFlash ``.bin`` log into a :class:`FlightLog`."""
    df = DataFlashFile(path)
    notes = list(df.notes)
    try:
        return _read(df, notes)
    except PolnavError:
        raise
    except (KeyError, ValueError, IndexError, TypeError) as e:
        raise PolnavError(f"{df.path}: a DataFlash message lacks what polnav needs "
                          f"({type(e).__name__}: {e})") from e


def _need(c: dict, msg: str, *cols: str) -> bool:
    return all(k in c for k in cols)


def _read(df: DataFlashFile, notes: list[str]) -> FlightLog:
    path = df.path
    # identity and text
    messages, modes, params = [], [], {}
    vehicle = firmware = board = None
    details: dict = {}
    c = df.columns("MSG")
    if c is not None and "Message" in c:
        ts = _time_s(c)
        for t, m in zip(ts.tolist(), c["Message"].tolist()):
            messages.append(LogEvent(t=t, text=m))
            mm = re.match(r"^(%s)\s+V?(\S+)(?:\s+\((\w+)\))?" % "|".join(_VEHICLES), m)
            if mm and vehicle is None:
                vehicle, firmware = mm.group(1), mm.group(2)
                if mm.group(3):
                    details["git_hash"] = mm.group(3)
    v = df.columns("VER")
    if v is not None:
        last = {k: (a[-1] if len(a) else None) for k, a in v.items()}
        details.update({f"VER.{k}": (x if isinstance(x, str) else float(x))
                        for k, x in last.items() if k != "TimeUS"})
        if last.get("FWS"):
            fws = str(last["FWS"])
            mm = re.match(r"^(%s)\s+V?(\S+)" % "|".join(_VEHICLES), fws)
            if mm:
                vehicle, firmware = mm.group(1), mm.group(2)
        if "BU" in last and last["BU"] is not None:
            details["board_subtype"] = float(last["BU"])
    p = df.columns("PARM")
    if p is not None and "Name" in p:
        for k, x in zip(p["Name"].tolist(), p["Value"].tolist()):
            params[k] = float(x)
    if vehicle is None:
        notes.append("no MSG or VER naming the firmware")
    identity = Identity(autopilot="ArduPilot", vehicle=vehicle, firmware=firmware, board=board,
                        details=details)
    m = df.columns("MODE")
    if m is not None:
        num = m.get("ModeNum", m.get("Mode"))
        names = _mode_names(vehicle)
        for t, k, r in zip(_time_s(m).tolist(), num.astype(int).tolist(),
                           m.get("Rsn", np.full(num.size, -1.0)).astype(int).tolist()):
            label = names.get(k, f"mode {k}")
            modes.append(LogEvent(t=t, text=label + (f" (reason {r})" if r >= 0 else "")))
    ev = df.columns("EV")
    if ev is not None and "Id" in ev:
        for t, k in zip(_time_s(ev).tolist(), ev["Id"].astype(int).tolist()):
            messages.append(LogEvent(t=t, text=f"event {k}"))

    # IMU
    imus, health = [], []
    for k, name, c in _instances(df, "IMU", "I"):
        if not _need(c, name, "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"):
            notes.append(f"{name}: lacks gyro or accelerometer columns, left out")
            continue
        imu = make_imu(f"IMU[{k}]", k, name, _time_s(c),
                       np.stack([df.base(name, a, c[a], 1.0) for a in ("GyrX", "GyrY", "GyrZ")],
                                -1),
                       np.stack([df.base(name, a, c[a], 1.0) for a in ("AccX", "AccY", "AccZ")],
                                -1), notes)
        if imu is not None:
            imus.append(imu)
            h = 1.0
            if "GH" in c and "AH" in c and c["GH"].size:
                h = float(np.mean((c["GH"] > 0) & (c["AH"] > 0)))
            health.append(h)
    order = sorted(range(len(imus)), key=lambda i: imus[i].index)
    imus, health = [imus[i] for i in order], [health[i] for i in order]
    pref, why = None, ""
    if imus:
        pref = 0
        why = ("ArduPilot's primary IMU is the first one (AP_InertialSensor's primary gyro and "
               "accel while healthy; the AHRS and EKF lane 1 use it)")
        if health[0] < 0.5 and any(h >= 0.5 for h in health):
            pref = next(i for i, h in enumerate(health) if h >= 0.5)
            why = (f"the first IMU reports itself unhealthy (GH/AH) in {100 * (1 - health[0]):.0f} "
                   f"% of its samples, so the first healthy one")
        if imus[0].index != 0:
            why += "; instance 0 is not in the log"

    # attitude
    attitudes = []
    a = df.columns("ATT")
    if a is not None and _need(a, "ATT", "Roll", "Pitch", "Yaw"):
        attitudes.append(make_attitude("ATT", _time_s(a), notes, euler=(
            _angle_rad(df, "ATT", "Roll", a["Roll"]), _angle_rad(df, "ATT", "Pitch", a["Pitch"]),
            _angle_rad(df, "ATT", "Yaw", a["Yaw"]))))
    for base in ("XKQ", "NKQ"):  # EKF3 / EKF2 quaternion: one message with core C, or XKQ1..
        c = df.columns(base)
        cores = []
        if c is not None and "C" in c:
            cc = c["C"].astype(np.int64)
            cores = [(int(k), {n: v[cc == k] for n, v in c.items()}) for k in np.unique(cc)]
        elif c is not None:
            cores = [(0, c)]
        for k in range(1, 8):
            ck = df.columns(f"{base}{k}")
            if ck is not None:
                cores.append((k - 1, ck))
        for k, ck in cores:
            if _need(ck, base, "Q1", "Q2", "Q3", "Q4"):
                attitudes.append(make_attitude(f"{base}[{k}]", _time_s(ck), notes, q=np.stack(
                    [ck["Q1"], ck["Q2"], ck["Q3"], ck["Q4"]], -1)))
    a = df.columns("AHR2")
    if a is not None and _need(a, "AHR2", "Roll", "Pitch", "Yaw"):
        q = np.stack([a["Q1"], a["Q2"], a["Q3"], a["Q4"]], -1) if "Q4" in a else None
        attitudes.append(make_attitude("AHR2", _time_s(a), notes, q=q, euler=(
            _angle_rad(df, "AHR2", "Roll", a["Roll"]),
            _angle_rad(df, "AHR2", "Pitch", a["Pitch"]),
            _angle_rad(df, "AHR2", "Yaw", a["Yaw"]))))
    if attitudes and attitudes[0] is None:
        notes.append("ATT: no usable sample; the EKF quaternion is the attitude")

    # magnetometer: FMTU unit G with multiplier C (milligauss); old logs: milligauss
    mags = []
    for k, name, c in _instances(df, "MAG", "I"):
        if not _need(c, name, "MagX", "MagY", "MagZ"):
            continue
        unit = df.unit(name, "MagX")
        mu = df.by_name[name].mults.get("MagX", 1e-3)
        if unit in (None, "G", "Gauss"):  # no FMTU: ArduPilot logs MagX in milligauss
            vals = np.stack([df.base(name, k, c[k], 1e-3) for k in ("MagX", "MagY", "MagZ")],
                            -1) * 100.0  # gauss -> uT
            logged = {1e-3: "mGauss", 1.0: "gauss"}.get(mu, f"{mu:g} gauss")
        else:
            notes.append(f"{name}: unknown unit {unit!r}, left out")
            continue
        mags.append(make_mag(f"MAG[{k}]", k, name, _time_s(c), vals, logged, notes))

    # GPS
    gps, mapping = None, None
    inst = _instances(df, "GPS", "I")
    if inst:
        k, name, c = inst[0]
        if _need(c, name, "GWk", "GMS", "Lat", "Lng", "Alt", "Status"):
            week, ms = c["GWk"], c["GMS"]
            utc, leap = gps_to_utc(week, ms)
            utc = np.where((week > 0) & (c["Status"] >= 3), utc, np.nan)
            leap_in = sorted(set(leap[np.isfinite(utc)].tolist()))
            if np.any(utc > LEAP_TABLE_VALID_UNTIL):
                notes.append("GPS dates after the leap-second table's end of validity: "
                             f"GPS - UTC taken as {leap_in[-1]} s")
            gps = make_gps(f"{name}[{k}]" if name == "GPS" and "I" in c else name, _time_s(c),
                           utc, c["Lat"], c["Lng"], df.base(name, "Alt", c["Alt"], 1.0),
                           c["Status"].astype(int),
                           int(leap_in[-1]) if leap_in else None,
                           "GPS week and ms of week (GWk, GMS: GPS time), minus the leap "
                           "seconds in force then (polnav.io.logs.gps_time.LEAP_SECONDS)", notes)
            if gps is not None:
                mapping = fit_time_mapping(gps.t, gps.utc, f"{name} GWk/GMS vs TimeUS")
        else:
            notes.append(f"{name}: lacks GWk/GMS/Lat/Lng/Alt/Status, left out")
    return finish(path, "dataflash", identity, imus, pref, why, attitudes, mags, gps, mapping,
                  messages, modes, params, notes)


def _mode_names(vehicle: str | None) -> dict[int, str]:
    """Flight mode numbers -> names for the vehicle (pymavlink's ArduPilot tables)."""
    try:
        from pymavlink import mavutil
    except Exception:  # pragma: no cover - pymavlink is a dependency
        return {}
    table = {"ArduPlane": mavutil.mode_mapping_apm, "ArduCopter": mavutil.mode_mapping_acm,
             "ArduHeli": mavutil.mode_mapping_acm, "ArduRover": mavutil.mode_mapping_rover,
             "Rover": mavutil.mode_mapping_rover, "APMrover2": mavutil.mode_mapping_rover,
             "ArduSub": mavutil.mode_mapping_sub,
             "AntennaTracker": mavutil.mode_mapping_tracker}.get(vehicle or "")
    return dict(table) if table else {}
