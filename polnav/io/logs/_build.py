"""Building the parts of a FlightLog from a reader's arrays: cleaning, units, notes."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError
from polnav.io.logs._clean import (ACCEL_LIMIT_M_S2, GYRO_LIMIT_RAD_S, MAG_LIMIT_UT,
                                   clean_stream)
from polnav.geometry import euler_zyx_from_quat, quat_from_euler_zyx, wrap_angle
from polnav.io.logs.model import (Attitude, FlightLog, GpsTrack, Identity, ImuInstance,
                                  LogEvent, MagInstance, TimeMapping)


def _f64(a) -> NDArray[np.float64]:
    return np.asarray(a, dtype=np.float64)


def make_imu(name: str, index: int, source: str, t, gyro, accel, notes: list[str],
             t_accel=None) -> ImuInstance | None:
    """An IMU instance from times (s), gyro (N, 3) rad/s and accel (M, 3) m/s^2, cleaned."""
    t, gyro = _f64(t), _f64(gyro).reshape(-1, 3)
    shared = t_accel is None
    ta = t if shared else _f64(t_accel)
    accel = _f64(accel).reshape(-1, 3)
    if shared:
        keep = clean_stream(name, t, {"gyro": gyro, "accel": accel}, notes,
                            limits={"gyro": GYRO_LIMIT_RAD_S, "accel": ACCEL_LIMIT_M_S2})
        t, gyro, ta, accel = t[keep], gyro[keep], t[keep], accel[keep]
    else:
        kg = clean_stream(name + " gyro", t, {"gyro": gyro}, notes,
                          limits={"gyro": GYRO_LIMIT_RAD_S})
        ka = clean_stream(name + " accel", ta, {"accel": accel}, notes,
                          limits={"accel": ACCEL_LIMIT_M_S2})
        t, gyro, ta, accel = t[kg], gyro[kg], ta[ka], accel[ka]
    if t.size == 0 or ta.size == 0:
        if t.size + ta.size:
            notes.append(f"{name}: left out, it has gyro or accelerometer samples but not both")
        return None
    return ImuInstance(name=name, index=index, source=source, t=t, gyro=gyro, t_accel=ta,
                       accel=accel)


def make_attitude(source: str, t, notes: list[str], q=None, euler=None) -> Attitude | None:
    """An attitude stream from ``q`` (N, 4) scalar-first body->NED, or ZYX ``euler``
    (roll, pitch, yaw) in radians, or both (as logged in one message)."""
    t = _f64(t)
    vals: dict[str, NDArray] = {}
    if q is not None:
        vals["q"] = _f64(q).reshape(-1, 4)
    if euler is not None:
        e = np.stack([_f64(a) for a in euler], axis=-1).reshape(-1, 3)
        vals["euler"] = e
    keep = clean_stream(source, t, vals, notes, unit_norm="q" if q is not None else None,
                        limits={"euler": 2 * np.pi + 0.01})
    if euler is not None:
        e = vals["euler"]
        with np.errstate(invalid="ignore"):
            bad = keep & ((np.abs(e[:, 0]) > np.pi + 1e-3) | (np.abs(e[:, 1]) > np.pi / 2 + 1e-3))
        if bad.any():
            notes.append(f"{source}: dropped {int(bad.sum())} samples with roll beyond "
                         "+-180 deg or pitch beyond +-90 deg")
            keep &= ~bad
    t = t[keep]
    if t.size == 0:
        return None
    if q is not None:
        qq = vals["q"][keep]
        qq = qq / np.linalg.norm(qq, axis=1, keepdims=True)
        qq = np.where(qq[:, :1] < 0, -qq, qq)  # q and -q are one rotation: w >= 0
        if euler is not None:
            e = vals["euler"][keep]
            roll, pitch, yaw = e[:, 0], e[:, 1], wrap_angle(e[:, 2])
            logged = "both"
        else:
            roll, pitch, yaw = euler_zyx_from_quat(qq)
            logged = "quaternion"
    else:
        e = vals["euler"][keep]
        roll, pitch, yaw = e[:, 0], e[:, 1], wrap_angle(e[:, 2])
        qq = quat_from_euler_zyx(roll, pitch, yaw)
        logged = "euler"
    return Attitude(source=source, t=t, q_nb=qq, roll=roll, pitch=pitch, yaw=wrap_angle(yaw),
                    logged=logged)


def make_mag(name: str, index: int, source: str, t, field_ut, logged_units: str,
             notes: list[str]) -> MagInstance | None:
    t, f = _f64(t), _f64(field_ut).reshape(-1, 3)
    keep = clean_stream(name, t, {"field": f}, notes, limits={"field": MAG_LIMIT_UT})
    if not keep.any():
        return None
    return MagInstance(name=name, index=index, source=source, t=t[keep], field_ut=f[keep],
                       logged_units=logged_units)


def make_gps(source: str, t, utc, lat, lon, alt, fix, leap, time_source: str,
             notes: list[str]) -> GpsTrack | None:
    """A GPS track; positions without a fix (``fix < 2``) or outside the globe become NaN,
    times before 2000 or after 2100 too (a receiver without time reports week 0)."""
    t, utc, lat, lon, alt = (_f64(a) for a in (t, utc, lat, lon, alt))
    fix = np.asarray(fix, dtype=np.int64)
    keep = clean_stream(source, t, {}, notes, what="fixes")
    t, utc, lat, lon, alt, fix = (a[keep] for a in (t, utc, lat, lon, alt, fix))
    if t.size == 0:
        return None
    with np.errstate(invalid="ignore"):
        nofix = (fix < 2) | ~(np.abs(lat) <= 90) | ~(np.abs(lon) <= 180) | \
            ~((lat != 0) | (lon != 0)) | ~(np.abs(alt) < 100000)
        badtime = ~((utc > 946684800.0) & (utc < 4102444800.0))
    if np.any(nofix & (fix >= 2)):
        notes.append(f"{source}: {int(np.sum(nofix & (fix >= 2)))} fixes with an impossible "
                     "position set to NaN")
    lat, lon, alt = (np.where(nofix, np.nan, a) for a in (lat, lon, alt))
    n_bad_time = int(np.sum(badtime & np.isfinite(utc)))
    if n_bad_time:
        notes.append(f"{source}: {n_bad_time} fixes without a believable GPS time "
                     "(before 2000 or after 2100) have no UTC")
    utc = np.where(badtime, np.nan, utc)
    return GpsTrack(source=source, t=t, utc=utc, lat_deg=lat, lon_deg=lon, alt_m=alt,
                    fix_type=fix, leap_seconds=leap, time_source=time_source)


def choose_primary(imus: list[ImuInstance], preferred: int | None, reason: str
                   ) -> tuple[int | None, str]:
    """Index of ``preferred`` (an index into ``imus``) or, when it was dropped, the
    fastest instance."""
    if not imus:
        return None, "the log has no IMU"
    if preferred is not None and 0 <= preferred < len(imus):
        return preferred, reason
    best = max(range(len(imus)), key=lambda i: (imus[i].rate_hz, imus[i].samples))
    return best, "the autopilot's own choice is not in the log: the fastest instance"


def finish(path, fmt: str, identity: Identity, imus: list, primary_pref: int | None,
           primary_reason: str, attitudes: list, mags: list, gps: GpsTrack | None,
           mapping: TimeMapping | None, messages: list[LogEvent], modes: list[LogEvent],
           params: dict, notes: list[str]) -> FlightLog:
    imus = [i for i in imus if i is not None]
    attitudes = [a for a in attitudes if a is not None]
    mags = [m for m in mags if m is not None]
    if not imus and not attitudes and gps is None and not mags:
        raise PolnavError(f"{path}: a {fmt} log without IMU, attitude, magnetometer or GPS "
                          "samples polnav can use" + (f" ({'; '.join(notes[:3])})" if notes
                                                       else ""))
    prim, why = choose_primary(imus, primary_pref, primary_reason)
    if not imus:
        notes.append("no IMU samples in the log")
    if not attitudes:
        notes.append("no attitude of the autopilot in the log")
    if gps is None or not gps.has_fix:
        notes.append("no GPS fix in the log: time and place must come from elsewhere")
    if mapping is None:
        notes.append("nothing in the log gives UTC")
    messages = sorted(messages, key=lambda e: e.t)
    modes = sorted(modes, key=lambda e: e.t)
    return FlightLog(path=str(path), format=fmt, identity=identity, imu=tuple(imus),
                     primary_imu=prim, primary_reason=why, attitudes=tuple(attitudes),
                     mag=tuple(mags), gps=gps, time_mapping=mapping, messages=tuple(messages),
                     modes=tuple(modes), params=params, notes=tuple(notes))
