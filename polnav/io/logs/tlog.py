"""MAVLink telemetry logs (``.tlog``): what a ground station recorded off the radio.

Each record is the ground station's receive time (8 bytes, big-endian microseconds since
1970) followed by one MAVLink frame (v1 ``0xFE`` or v2 ``0xFD``). polnav frames the records
itself, decodes the messages it uses with pymavlink's ``ardupilotmega`` dialect (a superset of
``common``; the CRC of each decoded frame is checked there) and resynchronizes on the next
plausible record after anything unreadable, counting what it skipped.

Units (MAVLink ``common.xml``): ``SCALED_IMU``, ``SCALED_IMU2``, ``SCALED_IMU3``: acceleration
mG, rates mrad/s, field mgauss, ``time_boot_ms``. ``RAW_IMU`` is "raw" sensor counts in the
standard, but ArduPilot fills it exactly like ``SCALED_IMU`` (the definition says so: "On
ArduPilot platforms, this message is identical to SCALED_IMU"), so it is read in those units
for ArduPilot only and left out (with a note) for other autopilots. ``HIGHRES_IMU`` (PX4):
m/s^2, rad/s, gauss, ``time_usec``. ``ATTITUDE``: roll/pitch/yaw rad; ``ATTITUDE_QUATERNION``
``q1..q4`` = w, x, y, z body -> NED. ``GPS_RAW_INT``: lat/lon degE7, alt mm (MSL).
``SYSTEM_TIME`` pairs ``time_unix_usec`` (UTC, from GPS on ArduPilot and PX4) with
``time_boot_ms``: that is the boot -> UTC mapping. A ``time_usec`` above 1e15 (after 2001 as
UNIX time) is UNIX time, as the standard lets the receiver infer, and is mapped to the boot
clock with that mapping. Messages without a boot time (HEARTBEAT, STATUSTEXT) get one from
their receive time, through the median offset between receive time and boot time.
"""

from __future__ import annotations

import re
import struct
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from polnav.errors import PolnavError
from polnav.geometry import STANDARD_GRAVITY_M_S2
from polnav.io.logs._build import finish, make_attitude, make_gps, make_imu, make_mag
from polnav.io.logs._clean import parse_guard
from polnav.io.logs.detect import TLOG_MAX_US, TLOG_MIN_US
from polnav.io.logs.gps_time import fit_time_mapping
from polnav.io.logs.model import FlightLog, Identity, LogEvent, TimeMapping

__all__ = ["read_tlog", "iter_tlog_frames"]

WANTED = {0: "HEARTBEAT", 2: "SYSTEM_TIME", 22: "PARAM_VALUE", 24: "GPS_RAW_INT",
          26: "SCALED_IMU", 27: "RAW_IMU", 30: "ATTITUDE", 31: "ATTITUDE_QUATERNION",
          105: "HIGHRES_IMU", 116: "SCALED_IMU2", 129: "SCALED_IMU3",
          148: "AUTOPILOT_VERSION", 253: "STATUSTEXT"}
_DAY_US = 86400 * 10**6
_MG = 1e-3 * STANDARD_GRAVITY_M_S2
_UNIX_US = 10**15  # time_usec beyond this is UNIX time (2001-09-09), not time since boot


def _record_len(data: bytes, pos: int, n: int) -> int | None:
    if pos + 16 > n:
        return None
    ts = int.from_bytes(data[pos:pos + 8], "big")
    if not TLOG_MIN_US <= ts <= TLOG_MAX_US:
        return None
    magic = data[pos + 8]
    if magic == 0xFE:
        return 16 + data[pos + 9]
    if magic == 0xFD:
        return 20 + data[pos + 9] + (13 if data[pos + 10] & 1 else 0)
    return None


def iter_tlog_frames(data: bytes, notes: list[str], wanted=WANTED):
    """Yield ``(receive_time_us, msgid, frame bytes or None)`` for every record; frames of
    ``wanted`` ids are returned for decoding, the others as None. Skips what is not a record."""
    n = len(data)
    pos = 0
    last_ts = None
    skipped = skips = 0
    first_skip = None
    while pos < n:
        L = _record_len(data, pos, n)
        ok = L is not None and pos + L <= n
        if ok:
            ts = int.from_bytes(data[pos:pos + 8], "big")
            if last_ts is not None and abs(ts - last_ts) > _DAY_US:
                ok = False
        if ok:
            end = pos + L
            if data[pos + 8] == 0xFE:
                msgid = data[pos + 13]
            else:
                msgid = data[pos + 15] | data[pos + 16] << 8 | data[pos + 17] << 16
            nxt_ok = end == n or _record_len(data, end, n) is not None
            if msgid in wanted or nxt_ok:
                yield ts, msgid, (data[pos + 8:end] if msgid in wanted else None), pos
                last_ts = ts
                pos = end
                continue
        if L is not None and pos + L > n and _record_len(data, pos, n) is not None and \
                pos + L - n < 300:
            notes.append(f"the last record is cut off at offset {pos} (file of {n} bytes)")
            break
        # resynchronize: the next magic byte that starts a plausible record
        q = pos + 1
        while True:
            cands = [c for c in (data.find(b"\xfe", q + 8), data.find(b"\xfd", q + 8)) if c >= 0]
            if not cands:
                q = n
                break
            c = min(cands) - 8
            L2 = _record_len(data, c, n)
            if L2 is not None:
                ts2 = int.from_bytes(data[c:c + 8], "big")
                if (last_ts is None or abs(ts2 - last_ts) <= _DAY_US) and \
                        (c + L2 == n or _record_len(data, c + L2, n) is not None):
                    q = c
                    break
            q = c + 1
        skipped += q - pos
        skips += 1
        first_skip = pos if first_skip is None else first_skip
        pos = q
    if skipped:
        notes.append(f"skipped {skipped} unreadable bytes in {skips} place(s), the first at "
                     f"offset {first_skip}")


def read_tlog(path) -> FlightLog:
    """Read a MAVLink telemetry log into a :class:`FlightLog`."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise PolnavError(f"{path}: cannot read: {e.strerror or e}") from None
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    notes: list[str] = []
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    msgs: dict[str, list] = defaultdict(list)
    bad_crc = 0
    first_bad = None
    with parse_guard(path, "MAVLink frames"):
        for ts, msgid, frame, pos in iter_tlog_frames(data, notes):
            if frame is None:
                continue
            try:
                m = mav.decode(bytearray(frame))
            except (mavlink.MAVError, struct.error, ValueError, TypeError, IndexError) as e:
                bad_crc += 1
                first_bad = first_bad or (pos, str(e))
                continue
            msgs[m.get_type()].append((ts, m))
    if bad_crc:
        notes.append(f"dropped {bad_crc} frames that fail MAVLink's checksum or decoding (the "
                     f"first at offset {first_bad[0]}: {first_bad[1]})")
    if not msgs:
        raise PolnavError(f"{path}: a telemetry log without any message polnav reads"
                          + (f" ({notes[0]})" if notes else ""))
    with parse_guard(path, "MAVLink messages"):
        return _build(path, msgs, notes, mavlink)


def _pick_system(msgs) -> int | None:
    """The vehicle's system id: the most frequent sender of an autopilot HEARTBEAT (not a
    ground station, type 6, nor an onboard companion, autopilot 8), else of IMU/attitude."""
    c = Counter(m.get_srcSystem() for _, m in msgs.get("HEARTBEAT", [])
                if m.type != 6 and m.autopilot != 8)
    if not c:
        c = Counter(m.get_srcSystem() for k in ("ATTITUDE", "RAW_IMU", "SCALED_IMU",
                                                "HIGHRES_IMU") for _, m in msgs.get(k, []))
    return c.most_common(1)[0][0] if c else None


def _build(path, msgs, notes, mavlink) -> FlightLog:
    sysid = _pick_system(msgs)
    if sysid is not None:
        others = sum(1 for v in msgs.values() for _, m in v if m.get_srcSystem() != sysid)
        msgs = {k: [(t, m) for t, m in v if m.get_srcSystem() == sysid] for k, v in msgs.items()}
        if others:
            notes.append(f"kept system {sysid}; left out {others} messages of other systems")

    def arr(name, *fields):
        rows = msgs.get(name, [])
        if not rows:
            return None
        out = {"_rx": np.array([t for t, _ in rows], dtype=np.float64) * 1e-6}
        for f in fields:
            out[f] = np.array([getattr(m, f, np.nan) for _, m in rows], dtype=np.float64)
        return out

    # identity
    hb = [m for _, m in msgs.get("HEARTBEAT", []) if m.type != 6]
    autopilot_id = Counter(m.autopilot for m in hb).most_common(1)[0][0] if hb else None
    type_id = Counter(m.type for m in hb).most_common(1)[0][0] if hb else None
    enums = mavlink.enums
    ap_name = {3: "ArduPilot", 12: "PX4"}.get(autopilot_id) or (
        enums["MAV_AUTOPILOT"][autopilot_id].name if autopilot_id in enums["MAV_AUTOPILOT"]
        else None)
    vehicle = (enums["MAV_TYPE"][type_id].name.replace("MAV_TYPE_", "").lower().replace("_", " ")
               if type_id in enums["MAV_TYPE"] else None)
    details = {"HEARTBEAT.type": type_id, "HEARTBEAT.autopilot": autopilot_id, "sysid": sysid}
    firmware = None
    texts = msgs.get("STATUSTEXT", [])
    for _, m in texts:
        mm = re.match(r"^(Ardu\w+|Rover|ArduSub|AntennaTracker|Blimp)\s+V?(\S+)(?:\s+\((\w+)\))?",
                      str(m.text))
        if mm:
            vehicle, firmware = mm.group(1), mm.group(2)
            if mm.group(3):
                details["git_hash"] = mm.group(3)
            break
    av = msgs.get("AUTOPILOT_VERSION", [])
    if av:
        v = av[-1][1].flight_sw_version
        vt = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}.get(v & 0xFF,
                                                                                   str(v & 0xFF))
        ver = f"{v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF}"
        details["AUTOPILOT_VERSION.flight_sw_version"] = f"{ver} {vt}"
        details["AUTOPILOT_VERSION.board_version"] = av[-1][1].board_version
        firmware = firmware or f"{ver}-{vt}"
    if not hb:
        notes.append("no HEARTBEAT: the autopilot and vehicle type are unknown")
    identity = Identity(autopilot=ap_name, vehicle=vehicle, firmware=firmware, board=None,
                        details=details)
    ardupilot = autopilot_id == 3

    # clocks: receive time -> boot time, SYSTEM_TIME: boot -> UTC
    boot_pairs = []
    for name, field, scale in (("ATTITUDE", "time_boot_ms", 1e-3),
                               ("SCALED_IMU", "time_boot_ms", 1e-3),
                               ("SCALED_IMU2", "time_boot_ms", 1e-3),
                               ("SYSTEM_TIME", "time_boot_ms", 1e-3)):
        a = arr(name, field)
        if a is not None:
            boot_pairs.append((a["_rx"], a[field] * scale))
    rx_to_boot = None
    if boot_pairs:
        rx = np.concatenate([p[0] for p in boot_pairs])
        bt = np.concatenate([p[1] for p in boot_pairs])
        rx_to_boot = float(np.median(bt - rx))
    mapping: TimeMapping | None = None
    st = arr("SYSTEM_TIME", "time_unix_usec", "time_boot_ms")
    if st is not None:
        good = st["time_unix_usec"] > 946684800e6
        mapping = fit_time_mapping(st["time_boot_ms"][good] * 1e-3,
                                   st["time_unix_usec"][good] * 1e-6,
                                   "SYSTEM_TIME (time_unix_usec vs time_boot_ms)")
        if mapping is None:
            notes.append("SYSTEM_TIME never carries a UTC time (no GPS time on board)")
    if mapping is None and rx_to_boot is not None and boot_pairs:
        rx = np.concatenate([p[0] for p in boot_pairs])
        mapping = fit_time_mapping(rx + rx_to_boot, rx, "the ground station's receive times")
        if mapping is not None:
            notes.append("UTC from the ground station's receive times (its own clock, late by "
                         "the radio link's latency)")

    def boot_from_usec(t_us: np.ndarray, what: str) -> np.ndarray:
        t = t_us * 1e-6
        unix = t_us > _UNIX_US
        if unix.any():
            if mapping is not None:
                t = np.where(unix, mapping.to_boot(t), t)
                notes.append(f"{what}: time_usec is UNIX time; mapped to the boot clock")
            else:
                t = np.where(unix, np.nan, t)
        return t

    def rx_boot(a):
        return a["_rx"] + rx_to_boot if rx_to_boot is not None else np.full(a["_rx"].size,
                                                                            np.nan)

    # IMU
    imus = []
    xyz = ("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag")
    mags = []
    scaled0 = arr("SCALED_IMU", "time_boot_ms", *xyz)
    raw = arr("RAW_IMU", "time_usec", *xyz, "id")
    sources = []
    if scaled0 is not None:
        sources.append(("SCALED_IMU", 0, scaled0, scaled0["time_boot_ms"] * 1e-3))
        if raw is not None:
            notes.append("RAW_IMU left out: SCALED_IMU carries the same first IMU")
    elif raw is not None:
        if ardupilot:
            sources.append(("RAW_IMU", 0, raw, boot_from_usec(raw["time_usec"], "RAW_IMU")))
        else:
            notes.append("RAW_IMU left out: its values are raw sensor counts of unknown scale "
                         "(only ArduPilot fills it in SCALED_IMU's units)")
    for name, k in (("SCALED_IMU2", 1), ("SCALED_IMU3", 2)):
        a = arr(name, "time_boot_ms", *xyz)
        if a is not None:
            sources.append((name, k, a, a["time_boot_ms"] * 1e-3))
    for name, k, a, t in sources:
        g = np.stack([a["xgyro"], a["ygyro"], a["zgyro"]], -1) * 1e-3
        f = np.stack([a["xacc"], a["yacc"], a["zacc"]], -1) * _MG
        imus.append(make_imu(name, k, name, t, g, f, notes))
        mg = np.stack([a["xmag"], a["ymag"], a["zmag"]], -1)
        if np.any(mg != 0):
            mags.append(make_mag(f"{name} mag", k, name, t, mg * 0.1, "mgauss", notes))
    hr = arr("HIGHRES_IMU", "time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro",
             "xmag", "ymag", "zmag", "id")
    pref, why = None, ""
    if hr is not None:
        ids = np.nan_to_num(hr["id"]).astype(int)
        t_all = boot_from_usec(hr["time_usec"], "HIGHRES_IMU")
        for k in np.unique(ids):
            s = ids == k
            imus.append(make_imu(f"HIGHRES_IMU[{k}]", int(k), "HIGHRES_IMU", t_all[s],
                                 np.stack([hr["xgyro"], hr["ygyro"], hr["zgyro"]], -1)[s],
                                 np.stack([hr["xacc"], hr["yacc"], hr["zacc"]], -1)[s], notes))
            mg = np.stack([hr["xmag"], hr["ymag"], hr["zmag"]], -1)[s]
            if np.any(mg != 0):
                mags.append(make_mag(f"HIGHRES_IMU[{k}] mag", int(k), "HIGHRES_IMU", t_all[s],
                                     mg * 100.0, "gauss", notes))
    keep = [i for i in imus if i is not None]
    for j, i in enumerate(keep):
        if i.source == "HIGHRES_IMU" and i.index == 0:
            pref, why = j, ("HIGHRES_IMU is what PX4 streams of its selected IMU "
                            "(sensor_combined)")
            break
    else:
        for j, i in enumerate(keep):
            if i.index == 0:
                pref, why = j, (f"{i.source} is the autopilot's first IMU (ArduPilot's primary "
                                "while healthy)")
                break

    # attitude
    attitudes = []
    aq = arr("ATTITUDE_QUATERNION", "time_boot_ms", "q1", "q2", "q3", "q4")
    if aq is not None:
        attitudes.append(make_attitude("ATTITUDE_QUATERNION", aq["time_boot_ms"] * 1e-3, notes,
                                       q=np.stack([aq["q1"], aq["q2"], aq["q3"], aq["q4"]], -1)))
    at = arr("ATTITUDE", "time_boot_ms", "roll", "pitch", "yaw")
    if at is not None:
        attitudes.append(make_attitude("ATTITUDE", at["time_boot_ms"] * 1e-3, notes,
                                       euler=(at["roll"], at["pitch"], at["yaw"])))
    attitudes = [a for a in attitudes if a is not None]

    # GPS
    gps = None
    g = arr("GPS_RAW_INT", "time_usec", "fix_type", "lat", "lon", "alt")
    if g is not None:
        t = boot_from_usec(g["time_usec"], "GPS_RAW_INT")
        zero = g["time_usec"] == 0
        t = np.where(zero, rx_boot(g), t)  # a receiver without a fix yet may send 0
        utc = mapping.to_utc(t) if mapping is not None and "SYSTEM_TIME" in mapping.source \
            else np.full(t.size, np.nan)
        gps = make_gps("GPS_RAW_INT", t, utc, g["lat"] * 1e-7, g["lon"] * 1e-7, g["alt"] * 1e-3,
                       np.nan_to_num(g["fix_type"]).astype(int), None,
                       "SYSTEM_TIME (UTC from the autopilot, which subtracted the leap seconds) "
                       "at the fix's boot time" if np.isfinite(utc).any() else "none", notes)

    # text, modes, parameters
    from pymavlink import mavutil
    messages = []
    for ts, m in texts:
        t = ts * 1e-6 + rx_to_boot if rx_to_boot is not None else np.nan
        messages.append(LogEvent(t=float(t), text=str(m.text), severity=int(m.severity)))
    modes = []
    last = None
    for ts, m in msgs.get("HEARTBEAT", []):
        if m.type == 6:
            continue
        key = (m.base_mode & 0x81, m.custom_mode)  # custom-mode flag and armed bit
        if key != last:
            try:
                name = mavutil.mode_string_v10(m)
            except Exception:
                name = f"custom mode {m.custom_mode}"
            armed = "armed" if m.base_mode & 0x80 else "disarmed"
            t = ts * 1e-6 + rx_to_boot if rx_to_boot is not None else np.nan
            modes.append(LogEvent(t=float(t), text=f"{name} ({armed})"))
            last = key
    if (texts or modes) and rx_to_boot is None:
        notes.append("text messages and modes have no boot time: nothing pairs receive times "
                     "with boot times")
    params = {}
    for _, m in msgs.get("PARAM_VALUE", []):
        pid = m.param_id.decode("ascii", "replace") if isinstance(m.param_id, bytes) \
            else str(m.param_id)
        params[pid] = float(m.param_value)
    return finish(path, "tlog", identity, imus, pref, why, attitudes, mags, gps, mapping,
                  messages, modes, params, notes)
