"""ArduPilot DataFlash (``.bin``) logs to a :class:`~polnav.io.logs.model.FlightLog`: which
messages give the IMUs, GPS, attitude, magnetometer, identity and events, in what units. The
format and its decoder are :mod:`polnav.io.logs.dataflash_decode`."""

from __future__ import annotations

import re

import numpy as np

from polnav.errors import PolnavError
from polnav.io.logs.dataflash_decode import DataFlashFile
from polnav.io.logs._build import finish, make_attitude, make_gps, make_imu, make_mag
from polnav.io.logs.gps_time import LEAP_TABLE_VALID_UNTIL, fit_time_mapping, gps_to_utc
from polnav.io.logs.model import FlightLog, Identity, LogEvent

__all__ = ["read_dataflash", "DataFlashFile"]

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
