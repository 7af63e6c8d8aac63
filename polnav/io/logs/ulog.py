"""PX4 ULog (``.ulg``) logs, read with pyulog (its datasets are numpy arrays already).

Topics used (PX4 ``msg/`` definitions): ``sensor_combined`` (``gyro_rad`` rad/s and
``accelerometer_m_s2`` in body FRD, at ``timestamp``; the accelerometer at ``timestamp +
accelerometer_timestamp_relative`` µs, 0x7fffffff meaning invalid) is the IMU EKF2 consumes,
the sensors module's selected one: the primary. ``sensor_gyro`` / ``sensor_accel`` (one
instance per sensor, ``x y z`` rad/s and m/s^2 at ``timestamp_sample``) are the others.
``vehicle_attitude.q`` is the quaternion body FRD -> NED, scalar first, at ``timestamp_sample``
where logged. ``vehicle_gps_position`` (or ``sensor_gps``): ``time_utc_usec`` is UTC from the
receiver (already without leap seconds), positions in ``latitude_deg``... or, in older logs,
``lat``/``lon`` degE7 and ``alt`` mm. ``vehicle_magnetometer.magnetometer_ga`` (gauss, body;
older logs: ``sensor_combined.magnetometer_ga``). ``vehicle_status.nav_state`` gives the modes.
``timestamp`` is microseconds since boot (in SITL, the simulator's clock).
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np

from polnav.io.logs._build import finish, make_attitude, make_gps, make_imu, make_mag
from polnav.io.logs._clean import parse_guard
from polnav.io.logs.gps_time import fit_time_mapping
from polnav.io.logs.model import FlightLog, Identity, LogEvent

__all__ = ["read_ulog"]

TOPICS = ["sensor_combined", "sensor_gyro", "sensor_accel", "vehicle_attitude",
          "vehicle_gps_position", "sensor_gps", "vehicle_magnetometer", "sensor_mag",
          "vehicle_status", "sensor_selection"]

#: PX4 vehicle_status NAVIGATION_STATE_* (msg/VehicleStatus.msg)
NAV_STATES = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER",
              5: "AUTO_RTL", 10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD",
              15: "STAB", 17: "AUTO_TAKEOFF", 18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET",
              20: "AUTO_PRECLAND", 21: "ORBIT", 22: "AUTO_VTOL_TAKEOFF"}
_REL_INVALID = 0x7FFFFFFF


def _vec(d: dict, base: str, names=("[0]", "[1]", "[2]")) -> np.ndarray | None:
    keys = [base + n for n in names]
    if not all(k in d for k in keys):
        return None
    return np.stack([np.asarray(d[k], dtype=np.float64) for k in keys], -1)


def _t_sample(d: dict) -> np.ndarray:
    """``timestamp_sample`` (when the sample was taken) where the topic fills it, else
    ``timestamp`` (when it was published); a driver that leaves it 0 gets ``timestamp``."""
    t = np.asarray(d["timestamp"], dtype=np.float64)
    if "timestamp_sample" in d:
        ts = np.asarray(d["timestamp_sample"], dtype=np.float64)
        ok = (ts > 0) & (ts <= t) & (t - ts < 1e6)
        t = np.where(ok, ts, t)
    return t * 1e-6


def read_ulog(path) -> FlightLog:
    """Read a PX4 ULog into a :class:`FlightLog`."""
    path = Path(path)
    from pyulog import ULog

    out = io.StringIO()
    with parse_guard(path, "the ULog"), contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(out):
        u = ULog(str(path), message_name_filter_list=TOPICS, disable_str_exceptions=True)
    notes = [f"pyulog: {line.strip()}" for line in out.getvalue().splitlines()[:3]
             if line.strip()]
    with parse_guard(path, "the ULog's topics"):
        return _build(path, u, notes)


def _build(path, u, notes) -> FlightLog:
    data: dict[tuple[str, int], dict] = {}
    for d in u.data_list:
        if "timestamp" in d.data and len(d.data["timestamp"]):
            data[(d.name, d.multi_id)] = d.data
    if u.dropouts:
        total = sum(int(getattr(x, "duration", 0)) for x in u.dropouts)
        notes.append(f"the logger dropped data {len(u.dropouts)} times, {total} ms in all")

    info = dict(u.msg_info_dict)
    rel = info.get("ver_sw_release")
    release = None
    if isinstance(rel, (int, np.integer)) and rel:
        rel = int(rel)
        kind = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "release"}.get(rel & 0xFF,
                                                                                 "")
        release = f"v{rel >> 24 & 0xFF}.{rel >> 16 & 0xFF}.{rel >> 8 & 0xFF} {kind}".strip()
    details = {k: (v if isinstance(v, (int, float, str)) else str(v))
               for k, v in info.items() if k.startswith(("sys_", "ver_"))}
    vehicle = None
    vs = data.get(("vehicle_status", 0))
    if vs is not None:
        for k in ("vehicle_type", "system_type"):
            if k in vs:
                details[f"vehicle_status.{k}"] = int(vs[k][-1])
        if "system_type" in vs:
            from pymavlink.dialects.v20 import common
            st = int(vs["system_type"][-1])
            if st in common.enums["MAV_TYPE"]:
                vehicle = common.enums["MAV_TYPE"][st].name.replace("MAV_TYPE_", "").lower()
        if vehicle is None and "is_vtol" in vs and vs["is_vtol"][-1]:
            vehicle = "vtol"
        elif vehicle is None and "is_rotary_wing" in vs:
            vehicle = "rotary wing" if vs["is_rotary_wing"][-1] else "fixed wing"
        elif vehicle is None and "vehicle_type" in vs:
            vehicle = {1: "rotary wing", 2: "fixed wing", 3: "rover"}.get(
                int(vs["vehicle_type"][-1]))
    sw = info.get("ver_sw")
    identity = Identity(autopilot=str(info.get("sys_name") or "PX4"), vehicle=vehicle,
                        firmware=release or (str(sw)[:12] if sw else None),
                        board=str(info["ver_hw"]) if info.get("ver_hw") else None,
                        details=details)

    # IMU
    imus, pref, why = [], None, ""
    sc = data.get(("sensor_combined", 0))
    if sc is not None:
        g = _vec(sc, "gyro_rad")
        if g is None:
            g = _vec(sc, "gyro_rad_s")
        a = _vec(sc, "accelerometer_m_s2")
        if g is not None and a is not None:
            t = np.asarray(sc["timestamp"], dtype=np.float64) * 1e-6
            ta = t
            if "accelerometer_timestamp_relative" in sc:
                r = np.asarray(sc["accelerometer_timestamp_relative"], dtype=np.int64)
                ta = t + np.where(r == _REL_INVALID, np.nan, r.astype(np.float64) * 1e-6)
            imu = make_imu("sensor_combined", 0, "sensor_combined", t, g, a, notes, t_accel=ta)
            if imu is not None:
                imus.append(imu)
                pref = 0
                why = ("sensor_combined is the IMU PX4's EKF2 consumes (the sensors module's "
                       "selected gyro and accelerometer)")
        else:
            notes.append("sensor_combined lacks gyro_rad / accelerometer_m_s2, left out")
    for k in range(8):
        gd, ad = data.get(("sensor_gyro", k)), data.get(("sensor_accel", k))
        if gd is None and ad is None:
            continue
        if gd is None or ad is None:
            notes.append(f"sensor_gyro/sensor_accel instance {k}: only one of the two, left out")
            continue
        g, a = _vec(gd, "", ("x", "y", "z")), _vec(ad, "", ("x", "y", "z"))
        if g is None or a is None:
            continue
        imu = make_imu(f"sensor_gyro/accel[{k}]", k, "sensor_gyro + sensor_accel",
                       _t_sample(gd), g, a, notes, t_accel=_t_sample(ad))
        if imu is not None:
            imus.append(imu)
    if pref is None and imus:
        sel = data.get(("sensor_selection", 0))
        pref, why = 0, "no sensor_combined: the first sensor_gyro instance"
        if sel is not None and "gyro_device_id" in sel:
            want = int(sel["gyro_device_id"][-1])
            for j, imu in enumerate(imus):
                gd = data.get(("sensor_gyro", imu.index))
                if gd is not None and "device_id" in gd and int(gd["device_id"][-1]) == want:
                    pref, why = j, "no sensor_combined: the gyro sensor_selection names"

    # attitude
    attitudes = []
    va = data.get(("vehicle_attitude", 0))
    if va is not None:
        q = _vec(va, "q", ("[0]", "[1]", "[2]", "[3]"))
        if q is not None:
            attitudes.append(make_attitude("vehicle_attitude", _t_sample(va), notes, q=q))

    # magnetometer
    mags = []
    vm = data.get(("vehicle_magnetometer", 0))
    if vm is not None and _vec(vm, "magnetometer_ga") is not None:
        mags.append(make_mag("vehicle_magnetometer", 0, "vehicle_magnetometer", _t_sample(vm),
                             _vec(vm, "magnetometer_ga") * 100.0, "gauss", notes))
    elif sc is not None and _vec(sc, "magnetometer_ga") is not None:
        t = np.asarray(sc["timestamp"], dtype=np.float64) * 1e-6
        if "magnetometer_timestamp_relative" in sc:
            r = np.asarray(sc["magnetometer_timestamp_relative"], dtype=np.int64)
            t = t + np.where(r == _REL_INVALID, np.nan, r * 1e-6)
            mask = r != _REL_INVALID
        else:
            mask = np.ones(t.size, bool)
        m = _vec(sc, "magnetometer_ga")
        # sensor_combined repeats the last magnetometer sample at the gyro's rate: keep changes
        ch = mask & np.concatenate([[True], np.any(np.diff(m, axis=0) != 0, axis=1)])
        mags.append(make_mag("sensor_combined mag", 0, "sensor_combined", t[ch],
                             m[ch] * 100.0, "gauss", notes))
    else:
        for k in range(4):
            sm = data.get(("sensor_mag", k))
            if sm is not None and _vec(sm, "", ("x", "y", "z")) is not None:
                mags.append(make_mag(f"sensor_mag[{k}]", k, "sensor_mag", _t_sample(sm),
                                     _vec(sm, "", ("x", "y", "z")) * 100.0, "gauss", notes))

    # GPS
    gps, mapping = None, None
    gd = data.get(("vehicle_gps_position", 0)) or data.get(("sensor_gps", 0))
    if gd is not None:
        src = "vehicle_gps_position" if ("vehicle_gps_position", 0) in data else "sensor_gps"
        if "latitude_deg" in gd:
            lat, lon = gd["latitude_deg"], gd["longitude_deg"]
            alt = gd.get("altitude_msl_m", np.full(len(lat), np.nan))
        elif "lat" in gd:
            lat = np.asarray(gd["lat"], np.float64) * 1e-7
            lon = np.asarray(gd["lon"], np.float64) * 1e-7
            alt = np.asarray(gd["alt"], np.float64) * 1e-3
        else:
            lat = None
        if lat is not None:
            t = _t_sample(gd)
            utc_us = np.asarray(gd.get("time_utc_usec", np.zeros(t.size)), np.float64)
            utc = np.where(utc_us > 0, utc_us * 1e-6, np.nan)
            fix = np.asarray(gd.get("fix_type", np.full(t.size, 3)), dtype=np.int64)
            gps = make_gps(src, t, utc, lat, lon, alt, fix, None,
                           "time_utc_usec (UTC from the receiver)", notes)
            if gps is not None:
                mapping = fit_time_mapping(gps.t, gps.utc, f"{src} time_utc_usec vs timestamp")

    # events
    messages = []
    for m in u.logged_messages:
        lvl = int(m.log_level)
        sev = lvl - 48 if 48 <= lvl <= 55 else lvl & 7
        messages.append(LogEvent(t=m.timestamp * 1e-6, text=str(m.message), severity=sev))
    for tag, ms in getattr(u, "logged_messages_tagged", {}).items():
        for m in ms:
            lvl = int(m.log_level)
            messages.append(LogEvent(t=m.timestamp * 1e-6, text=str(m.message),
                                     severity=lvl - 48 if 48 <= lvl <= 55 else lvl & 7))
    modes = []
    if vs is not None and "nav_state" in vs:
        ns = np.asarray(vs["nav_state"], dtype=np.int64)
        arm = np.asarray(vs.get("arming_state", np.zeros(ns.size)), dtype=np.int64)
        t = np.asarray(vs["timestamp"], dtype=np.float64) * 1e-6
        ch = np.flatnonzero(np.concatenate([[True], (np.diff(ns) != 0) | (np.diff(arm) != 0)]))
        for i in ch.tolist():
            modes.append(LogEvent(t=float(t[i]), text=NAV_STATES.get(int(ns[i]),
                                  f"nav_state {int(ns[i])}") +
                                  (" (armed)" if arm[i] == 2 else " (disarmed)")))
    params = {k: float(v) for k, v in u.initial_parameters.items()
              if isinstance(v, (int, float, np.number))}
    return finish(path, "ulog", identity, imus, pref, why, attitudes, mags, gps, mapping,
                  messages, modes, params, notes)
