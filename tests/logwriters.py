"""Small writers of flight logs with exact truth, for the tests of polnav.io.logs.

* :func:`write_dataflash`: an ArduPilot DataFlash ``.bin`` of FMT / FMTU / UNIT / MULT / IMU /
  ATT / XKQ / GPS / MAG / MSG / MODE messages, laid out as AP_Logger does (``0xA3 0x95``, type,
  packed little-endian body; FMT = type, length, name[4], format[16], columns[64]).
* :func:`write_tlog`: a MAVLink telemetry log, each frame from pymavlink's encoder preceded by
  an 8-byte big-endian receive time in microseconds.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

G = 9.80665
GPS_EPOCH = 315964800


@dataclass
class Truth:
    """A flight: IMU at ``imu_hz`` for ``duration_s`` from boot time ``t0_s``, attitude at
    ``att_hz``, GPS at 5 Hz, UTC = boot + ``utc_offset_s``."""

    duration_s: float = 10.0
    imu_hz: float = 50.0
    att_hz: float = 10.0
    t0_s: float = 30.0
    utc_offset_s: float = 1709208000.0 - 30.0  # boot 30 s = 2024-02-29T12:00:00Z
    lat_deg: float = 46.8
    lon_deg: float = 4.42
    alt_m: float = 312.5
    n_imu: int = 2
    t_imu: np.ndarray = field(init=False)
    gyro: np.ndarray = field(init=False)
    accel: np.ndarray = field(init=False)
    t_att: np.ndarray = field(init=False)
    roll: np.ndarray = field(init=False)
    pitch: np.ndarray = field(init=False)
    yaw: np.ndarray = field(init=False)
    t_gps: np.ndarray = field(init=False)
    mag_ut: np.ndarray = field(init=False)

    def __post_init__(self):
        self.t_imu = self.t0_s + np.arange(int(self.duration_s * self.imu_hz)) / self.imu_hz
        s = self.t_imu - self.t0_s
        self.gyro = np.stack([0.3 * np.sin(s), -0.2 * np.cos(0.5 * s), 0.1 + 0.05 * s], -1)
        self.accel = np.stack([0.5 * np.sin(s), -0.25 + 0 * s, -G + 0.1 * np.cos(s)], -1)
        self.t_att = self.t0_s + np.arange(int(self.duration_s * self.att_hz)) / self.att_hz
        a = self.t_att - self.t0_s
        self.roll = np.radians(20 * np.sin(0.4 * a))
        self.pitch = np.radians(-10 + 3 * np.cos(a))
        self.yaw = np.radians((100 + 25 * a) % 360 - 180)  # [-180, 180)
        self.t_gps = self.t0_s + np.arange(int(self.duration_s * 5)) / 5.0
        self.mag_ut = np.stack([21.9 + 0 * a, -1.2 + 0.5 * np.sin(a), 42.1 + 0 * a], -1)

    def gps_week_ms(self, t_boot):
        """GPS week and ms of week at boot time ``t_boot`` (GPS = UTC + 18 s)."""
        g = np.round((np.asarray(t_boot) + self.utc_offset_s - GPS_EPOCH + self.leap) * 1000)
        return (g // 604800000).astype(int), (g % 604800000).astype(int)

    @property
    def leap(self) -> int:
        # GPS - UTC: 16 s from 2012-07-01, 17 s from 2015-07-01, 18 s from 2017-01-01 (IERS)
        utc = self.utc_offset_s + self.t0_s
        return 18 if utc >= 1483228800 else 17 if utc >= 1435708800 else 16 if utc >= 1341100800 else 15


def quat_zyx(roll, pitch, yaw):
    r, p, y = roll / 2, pitch / 2, yaw / 2
    return np.stack([np.cos(r) * np.cos(p) * np.cos(y) + np.sin(r) * np.sin(p) * np.sin(y),
                     np.sin(r) * np.cos(p) * np.cos(y) - np.cos(r) * np.sin(p) * np.sin(y),
                     np.cos(r) * np.sin(p) * np.cos(y) + np.sin(r) * np.cos(p) * np.sin(y),
                     np.cos(r) * np.cos(p) * np.sin(y) - np.sin(r) * np.sin(p) * np.cos(y)], -1)


# --- DataFlash ------------------------------------------------------------------------------

_STRUCT = {"a": "64s", "b": "b", "B": "B", "h": "h", "H": "H", "i": "i", "I": "I", "f": "f",
           "d": "d", "n": "4s", "N": "16s", "Z": "64s", "c": "h", "C": "H", "e": "i", "E": "I",
           "L": "i", "M": "B", "q": "q", "Q": "Q"}


class DataFlashWriter:
    def __init__(self):
        self.buf = bytearray()
        self.types: dict[str, tuple[int, str]] = {}
        self._next = 0x81

    def fmt(self, name: str, fmt: str, columns: str, type_id: int | None = None) -> None:
        t = self._next if type_id is None else type_id
        self._next = max(self._next, t) + 1
        length = 3 + struct.calcsize("<" + "".join(_STRUCT[c] for c in fmt))
        self.buf += b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", t, length, name.encode(),
                                                  fmt.encode(), columns.encode())
        self.types[name] = (t, fmt)

    def msg(self, name: str, *values) -> None:
        t, fmt = self.types[name]
        vals = [v.encode() if isinstance(v, str) else v for v in values]
        self.buf += b"\xa3\x95" + bytes([t]) + struct.pack(
            "<" + "".join(_STRUCT[c] for c in fmt), *vals)


def write_dataflash(path, truth: Truth, *, instance_column: bool = True, fmtu: bool = True,
                    time_us=None) -> None:
    """A DataFlash log of ``truth``. ``instance_column``: IMU/MAG/GPS with an ``I`` column
    (ArduPilot 4) or numbered IMU/IMU2 (3.x); ``fmtu``: FMTU/UNIT/MULT present.
    ``time_us`` optionally replaces the IMU TimeUS values (non-monotonic tests)."""
    w = DataFlashWriter()
    w.fmt("UNIT", "QbZ", "TimeUS,Id,Label")
    w.fmt("MULT", "Qbd", "TimeUS,Id,Mult")
    w.fmt("FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds")
    w.fmt("MSG", "QZ", "TimeUS,Message")
    w.fmt("MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn")
    if instance_column:
        w.fmt("IMU", "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
        w.fmt("MAG", "QBhhh", "TimeUS,I,MagX,MagY,MagZ")
        w.fmt("GPS", "QBBIHLLe", "TimeUS,I,Status,GMS,GWk,Lat,Lng,Alt")
    else:
        w.fmt("IMU", "Qffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
        w.fmt("IMU2", "Qffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
        w.fmt("MAG", "Qhhh", "TimeUS,MagX,MagY,MagZ")
        w.fmt("GPS", "QBIHLLe", "TimeUS,Status,GMS,GWk,Lat,Lng,Alt")
    w.fmt("ATT", "QccccCCCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw")
    w.fmt("XKQ", "QBffff", "TimeUS,C,Q1,Q2,Q3,Q4")
    if fmtu:
        for i, lab in ((ord("s"), "s"), (ord("E"), "rad/s"), (ord("o"), "m/s/s"),
                       (ord("d"), "deg"), (ord("G"), "Gauss"), (ord("D"), "deglatitude"),
                       (ord("U"), "deglongitude"), (ord("m"), "m"), (ord("#"), "instance"),
                       (ord("h"), "degheading")):
            w.msg("UNIT", 0, i, lab)
        for i, m in ((ord("F"), 1e-6), (ord("0"), 1.0), (ord("B"), 1e-2), (ord("C"), 1e-3),
                     (ord("G"), 1e-7), (ord("-"), 0.0)):
            w.msg("MULT", 0, i, m)
        inst = "#" if instance_column else ""
        im = "-" if instance_column else ""
        w.msg("FMTU", 0, w.types["IMU"][0], "s" + inst + "EEEooo", "F" + im + "000000")
        if not instance_column:
            w.msg("FMTU", 0, w.types["IMU2"][0], "sEEEooo", "F000000")
        w.msg("FMTU", 0, w.types["MAG"][0], "s" + inst + "GGG", "F" + im + "CCC")
        w.msg("FMTU", 0, w.types["ATT"][0], "sddddhhdh", "FBBBBBBBB")
    w.msg("MSG", int(truth.t0_s * 1e6) - 1000, "ArduCopter V4.5.7 (2a3dc4b7)")
    w.msg("MODE", int(truth.t0_s * 1e6) - 500, 5, 5, 1)  # LOITER, set by the RC
    tu0 = np.round(truth.t_imu * 1e6).astype(np.int64)
    tu = tu0 if time_us is None else np.asarray(time_us)  # written in the order of tu0
    ia = ib = 0
    gw, gms = truth.gps_week_ms(truth.t_gps)
    q = quat_zyx(truth.roll, truth.pitch, truth.yaw)
    events = sorted([(tu0[i], 0, i) for i in range(len(tu))] +
                    [(int(round(t * 1e6)) + 100, 1, i) for i, t in enumerate(truth.t_att)] +
                    [(int(round(t * 1e6)) + 200, 2, i) for i, t in enumerate(truth.t_gps)])
    for ts, kind, i in events:
        ts = int(tu[i]) if kind == 0 else int(ts)
        if kind == 0:
            for k in range(truth.n_imu):
                g, a = truth.gyro[i] * (1 + 0.1 * k), truth.accel[i]
                if instance_column:
                    w.msg("IMU", ts, k, *g, *a)
                else:
                    w.msg("IMU" if k == 0 else f"IMU{k + 1}", ts, *g, *a)
        elif kind == 1:
            r, p, y = (np.degrees(v[i]) for v in (truth.roll, truth.pitch, truth.yaw))
            w.msg("ATT", ts, 0, int(round(r * 100)), 0, int(round(p * 100)), 0,
                  int(round((y % 360) * 100)), 0, 0)
            w.msg("XKQ", ts, 0, *q[i])
            mg = np.round(truth.mag_ut[i] * 10).astype(int)  # uT -> mGauss
            if instance_column:
                w.msg("MAG", ts, 0, *mg)
            else:
                w.msg("MAG", ts, *mg)
        else:
            row = (3, int(gms[i]), int(gw[i]), int(round(truth.lat_deg * 1e7)),
                   int(round(truth.lon_deg * 1e7)), int(round(truth.alt_m * 100)))
            if instance_column:
                w.msg("GPS", ts, 0, *row)
            else:
                w.msg("GPS", ts, *row)
    open(path, "wb").write(bytes(w.buf))


# --- telemetry log --------------------------------------------------------------------------

def write_tlog(path, truth: Truth, *, v1: bool = False, autopilot: int = 3,
               rx_latency_s: float = 0.05) -> None:
    """A telemetry log of ``truth`` as ArduPilot (autopilot 3) streams it: HEARTBEAT,
    STATUSTEXT, RAW_IMU (first IMU), SCALED_IMU2, ATTITUDE, ATTITUDE_QUATERNION, GPS_RAW_INT,
    SYSTEM_TIME; each frame stamped with its receive time (UTC + ``rx_latency_s``)."""
    if v1:
        from pymavlink.dialects.v10 import ardupilotmega as mavlink
    else:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    out = []

    def put(t_boot, msg, m=mav):
        rx = int(round((t_boot + truth.utc_offset_s + rx_latency_s) * 1e6))
        out.append((rx, len(out), struct.pack(">Q", rx) + msg.pack(m)))

    t0 = truth.t0_s
    put(t0 - 0.5, mav.heartbeat_encode(2, autopilot, 0x81 | 0x10, 5, 4, 3))  # quad, LOITER
    put(t0 - 0.4, gcs.heartbeat_encode(6, 8, 0, 0, 0, 3), gcs)
    put(t0 - 0.3, mav.statustext_encode(6, b"ArduCopter V4.5.7 (2a3dc4b7)"))
    for i, t in enumerate(truth.t_imu):
        mg = np.round(truth.accel[i] / G * 1000).astype(int)
        mr = np.round(truth.gyro[i] * 1000).astype(int)
        put(t, mav.raw_imu_encode(int(round(t * 1e6)), *mg, *mr, 219, -12, 421))
        mr2 = np.round(truth.gyro[i] * 1.1 * 1000).astype(int)
        put(t, mav.scaled_imu2_encode(int(round(t * 1000)), *mg, *mr2, 219, -12, 421))
    for i, t in enumerate(truth.t_att):
        ms = int(round(t * 1000))
        put(t, mav.attitude_encode(ms, truth.roll[i], truth.pitch[i], truth.yaw[i], 0, 0, 0))
        q = quat_zyx(truth.roll[i], truth.pitch[i], truth.yaw[i])
        put(t, mav.attitude_quaternion_encode(ms, *q, 0, 0, 0))
        put(t, mav.system_time_encode(int(round((t + truth.utc_offset_s) * 1e6)), ms))
    for t in truth.t_gps:
        put(t, mav.gps_raw_int_encode(int(round(t * 1e6)), 3, int(round(truth.lat_deg * 1e7)),
                                      int(round(truth.lon_deg * 1e7)),
                                      int(round(truth.alt_m * 1000)), 100, 100, 0, 0, 12))
    put(t0 + truth.duration_s / 2, mav.heartbeat_encode(2, autopilot, 0x81 | 0x10, 6, 4, 3))
    out.sort()
    with open(path, "wb") as f:
        for _, _, b in out:
            f.write(b)


def truth_of_flight(flight, *, t0_s: float = 30.0, att_hz: float = 25.0, mag_ned_ut=None) -> Truth:
    """A :class:`Truth` whose IMU, attitude and place are those of a polnav simulated flight
    (``polnav.sim.simulate_flight``): IMU at the flight's rate, attitude at ``att_hz``, UTC of the
    flight's start at boot ``t0_s``; the magnetometer the NED field ``mag_ned_ut`` in body (or
    the default field when None)."""
    tr = Truth(duration_s=flight.duration_s, imu_hz=flight.imu_rate_hz, att_hz=att_hz, t0_s=t0_s,
               utc_offset_s=flight.start_time_s - t0_s, lat_deg=flight.lat_deg, lon_deg=flight.lon_deg,
               alt_m=flight.alt_m, n_imu=1)
    tr.t_imu = t0_s + flight.t
    tr.gyro = flight.gyro_meas
    tr.accel = flight.acc_meas
    tr.t_att = t0_s + np.arange(int(flight.duration_s * att_hz)) / att_hz
    e = flight.euler_at(tr.t_att - t0_s)
    tr.roll, tr.pitch, tr.yaw = e[:, 0], e[:, 1], (e[:, 2] + np.pi) % (2 * np.pi) - np.pi
    if mag_ned_ut is not None:
        R = flight._rotation_at(tr.t_att - t0_s).as_matrix()  # body -> NED
        tr.mag_ut = np.einsum("nji,j->ni", R, np.asarray(mag_ned_ut, float))
    return tr


def corrupt(data: bytes, cut: float | None, flips, garbage) -> bytes:
    """``data`` cut to the fraction ``cut`` (None: whole), its bits flipped at ``flips``
    ``(fraction, bit)``, and ``garbage`` ``(fraction, bytes)`` written over it."""
    b = bytearray(data)
    if cut is not None:
        b = b[:int(cut * len(b))]
    for where, bit in flips:
        if b:
            b[min(len(b) - 1, int(where * len(b)))] ^= 1 << bit
    if garbage is not None and b:
        i = int(garbage[0] * len(b))
        b[i:i + len(garbage[1])] = garbage[1]
    return bytes(b)
