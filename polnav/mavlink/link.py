"""The companion's MAVLink link to one autopilot: identity, streams, time sync, faults.

:class:`Link` opens ``pymavlink.mavutil.mavlink_connection`` from a URI (``udpin:HOST:PORT``,
``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, a serial device ``/dev/ttyACM0`` or
``/dev/ttyACM0,921600``), dialect ``ardupilotmega``, MAVLink 2. :meth:`Link.poll` reads what has
come, does the protocol and hands back the autopilot's data messages with their arrival time on
the companion's monotonic clock; :attr:`Link.events` says what happened to the link.

* Identity (docs/conventions.md): a HEARTBEAT at 1 Hz, ``MAV_TYPE_ONBOARD_CONTROLLER`` (18),
  ``MAV_AUTOPILOT_INVALID`` (8), component :data:`COMPONENT_ID` (197, visual-inertial odometry),
  as the autopilot's system id once its HEARTBEAT is heard. Before that, on a link that can send
  first (``udpout``, ``tcp``, serial), as system 1 (both autopilots' default), so that a router
  waiting for its client (MAVProxy's ``udpin``) learns where to send; nothing else is sent then.
* The autopilot is the first system whose HEARTBEAT says ArduPilot (``MAV_AUTOPILOT_ARDUPILOTMEGA``,
  3) or PX4 (12); another autopilot system is reported once and ignored, other traffic counted.
* Streams: ``MAV_CMD_SET_MESSAGE_INTERVAL`` (511) for each of :func:`streams_for`, one at a time
  (a ``COMMAND_ACK`` does not say which message it answers), retried, and each outcome reported.
* Time: ``TIMESYNC`` requests twice a second (:class:`~polnav.mavlink.clock.TimeSync`); the
  autopilot's own requests (PX4's, asked for at 10 Hz) are answered at once with the companion's
  time.
* Faults: no autopilot HEARTBEAT for :data:`LOST_AFTER_S` is a lost link: reported, nothing sent
  but HEARTBEAT, the time sync reset; its return resumes (streams requested again). A reboot (its
  clock going back, in TIMESYNC or a message's boot time) resets the sync and requests the streams
  again. Malformed data, foreign traffic and messages with a non-finite float are counted and
  dropped.
* The link sends only :data:`SENDABLE` (a ``COMMAND_LONG`` only for message intervals): never an
  arming, mode, mission or parameter command.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from polnav.errors import PolnavError
from polnav.mavlink.clock import CLOCK_JUMP, REBOOT, TimeSync

__all__ = ["ARDUPILOT", "AUTOPILOT_KINDS", "COMPONENT_ID", "DATA_MESSAGES", "LOST_AFTER_S", "PX4", "SENDABLE",
           "Autopilot", "Link", "LinkEvent", "streams_for"]

ARDUPILOT, PX4 = "ardupilot", "px4"
#: HEARTBEAT ``autopilot`` (MAV_AUTOPILOT) -> the autopilot's kind
AUTOPILOT_KINDS = {3: ARDUPILOT, 12: PX4}
#: MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
COMPONENT_ID = 197
_MAV_TYPE_ONBOARD_CONTROLLER, _MAV_AUTOPILOT_INVALID, _MAV_STATE_ACTIVE = 18, 8, 4
_MAV_CMD_SET_MESSAGE_INTERVAL = 511
_MAV_RESULT_ACCEPTED = 0
#: seconds without the autopilot's HEARTBEAT that make the link lost
LOST_AFTER_S = 3.0
HEARTBEAT_PERIOD_S = 1.0
TIMESYNC_PERIOD_S = 0.5
#: an interval request unanswered this long (s) is sent again, up to :data:`INTERVAL_TRIES` times
ACK_TIMEOUT_S = 1.0
INTERVAL_TRIES = 3
#: what the link may send (the output and the status to the ground station included)
SENDABLE = frozenset({"HEARTBEAT", "TIMESYNC", "COMMAND_LONG", "ODOMETRY", "GPS_INPUT", "STATUSTEXT",
                      "NAMED_VALUE_FLOAT"})
#: the autopilot's messages :meth:`Link.poll` hands back
DATA_MESSAGES = frozenset({"RAW_IMU", "SCALED_IMU", "HIGHRES_IMU", "ATTITUDE", "GLOBAL_POSITION_INT", "GPS_RAW_INT",
                           "SYSTEM_TIME"})
#: the streams asked of either autopilot beside its IMU (Hz)
_COMMON_STREAMS = {"ATTITUDE": 50.0, "GLOBAL_POSITION_INT": 5.0, "GPS_RAW_INT": 5.0, "SYSTEM_TIME": 2.0}
#: the boot-time field of each data message (GPS_RAW_INT's ``time_usec`` may be UNIX time)
_BOOT_TIME = {"RAW_IMU": ("time_usec", 1e-6), "SCALED_IMU": ("time_boot_ms", 1e-3),
              "HIGHRES_IMU": ("time_usec", 1e-6), "ATTITUDE": ("time_boot_ms", 1e-3),
              "GLOBAL_POSITION_INT": ("time_boot_ms", 1e-3), "SYSTEM_TIME": ("time_boot_ms", 1e-3)}


def streams_for(kind: str, imu_rate_hz: float) -> dict[str, float]:
    """The messages (name -> Hz) to ask ``kind``'s autopilot for: its IMU (ArduPilot's
    ``RAW_IMU``, in SCALED_IMU's units there and stamped in microseconds, ``AP_InertialSensor`` via
    ``GCS_MAVLINK::send_raw_imu``; PX4's ``HIGHRES_IMU``), the attitude, position and time; and
    from PX4 its own TIMESYNC requests at 10 Hz, as it streams them on an onboard link
    (``MavlinkStreamTimesync``; ``Mavlink::configure_streams_to_default``) but not on a normal
    one: answered, they make its ``Timesync`` converge, after which it dates ODOMETRY by its
    ``time_usec`` (``Timesync::sync_stamp``)."""
    if kind == ARDUPILOT:
        return {"RAW_IMU": float(imu_rate_hz), **_COMMON_STREAMS}
    return {"HIGHRES_IMU": float(imu_rate_hz), **_COMMON_STREAMS, "TIMESYNC": 10.0}


@dataclass(frozen=True)
class Autopilot:
    """The autopilot followed: its system and component id and ``kind``."""

    system: int
    component: int
    kind: str

    def describe(self) -> str:
        return f"{'ArduPilot' if self.kind == ARDUPILOT else 'PX4'} (system {self.system}, component {self.component})"


@dataclass(frozen=True)
class LinkEvent:
    """Something that happened to the link at ``t`` (companion s): ``kind`` one of ``found``,
    ``lost``, ``back``, ``reboot``, ``clock jump``, ``second autopilot``, ``stream`` (an interval
    accepted, refused or unanswered), ``error``; ``text`` says it for a person; ``severity``
    MAVLink's (4 warning, 6 info)."""

    t: float
    kind: str
    text: str
    severity: int = 6


def _connect(uri: str, system: int) -> Any:
    """``mavutil.mavlink_connection`` for ``uri`` (module docstring), MAVLink 2, or a one-line
    :class:`PolnavError`."""
    if not isinstance(uri, str) or not uri:
        raise PolnavError("--mavlink needs a URI, e.g. udpin:0.0.0.0:14550")
    scheme = uri.split(":", 1)[0]
    baud = 115200
    device = uri
    if scheme in ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin"):
        host, _, port = uri.split(":", 1)[1].rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise PolnavError(f"{uri}: expected {scheme}:HOST:PORT with a port 1..65535")
    elif uri.startswith("/dev/") or uri.upper().startswith("COM"):
        device, _, rate = uri.partition(",")
        if rate:
            if not rate.isdigit():
                raise PolnavError(f"{uri}: expected DEVICE,BAUD with a whole baud rate")
            baud = int(rate)
    else:
        raise PolnavError(f"{uri}: not a MAVLink link; use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
                          "tcpin:HOST:PORT or a serial device /dev/ttyACM0[,BAUD]")
    os.environ["MAVLINK20"] = "1"  # pymavlink picks the wire protocol from this when it loads a dialect
    from pymavlink import mavutil

    try:  # pymavlink prints its TCP retries: the failure is said here, in one line
        with contextlib.redirect_stdout(io.StringIO()):
            conn = mavutil.mavlink_connection(device, baud=baud, source_system=system, source_component=COMPONENT_ID,
                                              dialect="ardupilotmega", autoreconnect=scheme == "tcp")
    except (OSError, ValueError) as e:
        why = (e.strerror if isinstance(e, OSError) else None) or str(e) or type(e).__name__
        raise PolnavError(f"{uri}: cannot open the MAVLink link: {why[0].lower() + why[1:]}") from None
    conn.mav.robust_parsing = True
    return conn


class Link:
    """One autopilot over one MAVLink connection (module docstring). ``imu_rate_hz``: the IMU
    rate asked for; ``clock``: the companion's monotonic clock in ns (injected by tests);
    ``connection``: an already open ``mavutil`` connection instead of ``uri``."""

    def __init__(self, uri: str | None = None, *, imu_rate_hz: float = 200.0,
                 clock: Callable[[], int] = time.monotonic_ns, lost_after_s: float = LOST_AFTER_S,
                 connection: Any = None) -> None:
        self._conn = _connect(uri, 1) if connection is None else connection
        self.uri = uri
        self.imu_rate_hz = float(imu_rate_hz)
        self._clock = clock
        self.lost_after_s = float(lost_after_s)
        self.sync = TimeSync()
        self.autopilot: Autopilot | None = None
        #: ``waiting`` (no autopilot yet), ``up`` or ``lost``
        self.state = "waiting"
        #: per stream: ``requested``, ``accepted``, ``refused (result N)`` or ``no answer``
        self.streams: dict[str, str] = {}
        self.events: deque[LinkEvent] = deque(maxlen=1000)
        self.counts = {"received": 0, "data": 0, "malformed": 0, "foreign": 0, "second_autopilot": 0,
                       "non_finite": 0, "lost": 0, "reboots": 0, "clock_jumps": 0, "send_errors": 0,
                       "refused_to_send": 0}
        #: messages sent, by type
        self.sent: dict[str, int] = {}
        self._others: set[int] = set()
        self._last_hb = self._hb_sent = self._ts_sent = -math.inf
        self._lost_at = 0.0
        self._queue: deque[str] = deque()
        self._pending: tuple[str, float, int] | None = None

    # -- public --------------------------------------------------------------------------------
    @property
    def mav(self) -> Any:
        """The connection's ``MAVLink`` encoder (its ``srcSystem`` is the autopilot's once known)."""
        return self._conn.mav

    @property
    def up(self) -> bool:
        """An autopilot is heard and its HEARTBEAT is recent."""
        return self.state == "up"

    def now(self) -> float:
        """The companion's clock (s), the one every arrival time is on."""
        return self._clock() * 1e-9

    def poll(self, timeout_s: float = 0.0) -> list[tuple[float, Any]]:
        """What has come within ``timeout_s`` (s, returning early once something has): the
        autopilot's data messages (:data:`DATA_MESSAGES`, finite) as ``(arrival s, message)``."""
        out: list[tuple[float, Any]] = []
        deadline = self.now() + max(0.0, float(timeout_s))
        while True:
            self._tick()
            try:
                msg = self._conn.recv_msg()
            except (OSError, ValueError) as e:  # a broken transport: reported, tried again
                self._event("error", f"MAVLink receive failed: {e}", 4)
                msg = None
            if msg is not None:
                got = self._handle(msg, self.now())
                if got is not None:
                    out.append(got)
                continue
            left = deadline - self.now()
            if out or left <= 0:
                return out
            try:
                self._conn.select(min(left, 0.01))
            except (OSError, ValueError):
                time.sleep(min(left, 0.01))

    def send(self, msg: Any) -> bool:
        """Send ``msg`` (a pymavlink message of :data:`SENDABLE`) while the link is up; False when
        it is not (nothing goes out to a lost autopilot) or the write failed."""
        kind = msg.get_type()
        if kind not in SENDABLE or (kind == "COMMAND_LONG" and msg.command != _MAV_CMD_SET_MESSAGE_INTERVAL):
            self.counts["refused_to_send"] += 1
            raise PolnavError(f"the companion never sends {kind} {getattr(msg, 'command', '')}".strip())
        if kind != "HEARTBEAT" and not self.up:
            return False
        try:
            self._conn.mav.send(msg)
        except (OSError, ValueError) as e:
            self.counts["send_errors"] += 1
            self._event("error", f"MAVLink send of {kind} failed: {e}", 4)
            return False
        self.sent[kind] = self.sent.get(kind, 0) + 1
        return True

    def request_streams(self) -> None:
        """Ask the autopilot for :func:`streams_for` again (one at a time, checked in COMMAND_ACK)."""
        if self.autopilot is None:
            return
        names = list(streams_for(self.autopilot.kind, self.imu_rate_hz))
        self._queue = deque(names)
        self._pending = None
        self.streams = {n: "requested" for n in names}

    def close(self) -> None:
        """Close the connection."""
        self._conn.close()

    # -- protocol ------------------------------------------------------------------------------
    def _event(self, kind: str, text: str, severity: int = 6) -> None:
        self.events.append(LinkEvent(self.now(), kind, text, severity))

    def _tick(self) -> None:
        """Heartbeat, time sync requests, interval requests and the lost-link check, when due."""
        now = self.now()
        mav = self._conn.mav
        if now - self._hb_sent >= HEARTBEAT_PERIOD_S:
            self._hb_sent = now
            self.send(mav.heartbeat_encode(_MAV_TYPE_ONBOARD_CONTROLLER, _MAV_AUTOPILOT_INVALID, 0, 0,
                                           _MAV_STATE_ACTIVE))
        if self.autopilot is None:
            return
        if self.up and now - self._last_hb > self.lost_after_s and not self._conn_has_data():
            self.state, self._lost_at = "lost", now
            self.counts["lost"] += 1
            self.sync.reset()
            self._queue.clear()
            self._pending = None
            self._event("lost", f"link lost: no HEARTBEAT from {self.autopilot.describe()} for "
                        f"{now - self._last_hb:.1f} s", 4)
        if not self.up:
            return
        period = TIMESYNC_PERIOD_S if self.sync.synced else 0.1
        if now - self._ts_sent >= period:
            self._ts_sent = now
            self.send(mav.timesync_encode(0, self.sync.request(self._clock())))
        self._interval_request(now)

    def _conn_has_data(self) -> bool:
        """Whether bytes wait to be read (a HEARTBEAT may be among them: a slow loop is not a lost
        link)."""
        try:
            return bool(self._conn.select(0.0))
        except (OSError, ValueError):
            return False

    def _interval_request(self, now: float) -> None:
        """The next SET_MESSAGE_INTERVAL, or a retry of the one unanswered."""
        if self._pending is not None:
            name, t_sent, tries = self._pending
            if now - t_sent < ACK_TIMEOUT_S:
                return
            if tries >= INTERVAL_TRIES:
                self.streams[name] = "no answer"
                self._event("stream", f"no COMMAND_ACK for {name}'s interval after {tries} tries: "
                            "it may not come (set the autopilot's stream rates)", 4)
                self._pending = None
        if self._pending is None:
            if not self._queue:
                return
            name, tries = self._queue.popleft(), 0
        else:
            name, _, tries = self._pending
        from pymavlink import mavutil

        ap = self.autopilot
        hz = streams_for(ap.kind, self.imu_rate_hz)[name]
        msg_id = getattr(mavutil.mavlink, f"MAVLINK_MSG_ID_{name}")
        self.send(self._conn.mav.command_long_encode(ap.system, ap.component, _MAV_CMD_SET_MESSAGE_INTERVAL, tries,
                                                     float(msg_id), 1e6 / hz, 0, 0, 0, 0, 0))
        self._pending = (name, now, tries + 1)

    def _handle(self, msg: Any, now: float) -> tuple[float, Any] | None:
        kind = msg.get_type()
        self.counts["received"] += 1
        if kind == "BAD_DATA":
            self.counts["malformed"] += 1
            return None
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "HEARTBEAT":
            self._heartbeat(msg, src, now)
            return None
        ap = self.autopilot
        if ap is None or src != (ap.system, ap.component):
            self.counts["second_autopilot" if src[0] in self._others else "foreign"] += 1
            return None
        if kind == "TIMESYNC":
            self._timesync(msg)
        elif kind == "COMMAND_ACK":
            self._ack(msg)
        elif kind in DATA_MESSAGES:
            if not all(math.isfinite(v) for v in msg.to_dict().values() if isinstance(v, float)):
                self.counts["non_finite"] += 1
                return None
            boot = _BOOT_TIME.get(kind)
            if boot is not None and self.sync.check_boot_time(getattr(msg, boot[0]) * boot[1]) == REBOOT:
                self._restart(REBOOT, f"{ap.describe()} rebooted: its boot clock went back")
            if not self.up:
                return None
            self.counts["data"] += 1
            return now, msg
        return None

    def _heartbeat(self, msg: Any, src: tuple[int, int], now: float) -> None:
        kind = AUTOPILOT_KINDS.get(msg.autopilot)
        ap = self.autopilot
        if ap is not None and src == (ap.system, ap.component):
            self._last_hb = now
            if self.state == "lost":
                self.state = "up"
                self._event("back", f"link back after {now - self._lost_at + self.lost_after_s:.1f} s without "
                            f"{ap.describe()}")
                self.request_streams()
            return
        if kind is None or msg.type in (6, _MAV_TYPE_ONBOARD_CONTROLLER):  # a GCS or a companion
            self.counts["foreign"] += 1
            return
        if ap is None:
            self.autopilot = Autopilot(src[0], src[1], kind)
            self._conn.mav.srcSystem = src[0]
            self._conn.mav.srcComponent = COMPONENT_ID
            self.state, self._last_hb = "up", now
            self._event("found", f"autopilot: {self.autopilot.describe()}")
            self.request_streams()
            return
        if src[0] != ap.system and src[0] not in self._others:
            self._others.add(src[0])
            self._event("second autopilot", f"a second autopilot, system {src[0]} ({kind}), is on the link: ignored, "
                        f"following {ap.describe()}", 4)
        self.counts["second_autopilot" if src[0] in self._others else "foreign"] += 1

    def _timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:  # the autopilot's own request: our time, its ts1 echoed
            self.send(self._conn.mav.timesync_encode(self._clock(), msg.ts1))
            return
        ev = self.sync.answer(msg.tc1, msg.ts1, self._clock())
        if ev == REBOOT:
            self._restart(REBOOT, f"{self.autopilot.describe()} rebooted: its clock went back (TIMESYNC)")
        elif ev == CLOCK_JUMP:
            self.counts["clock_jumps"] += 1
            self._event("clock jump", "a clock jumped (TIMESYNC offset stepped): time sync restarted", 4)

    def _restart(self, why: str, text: str) -> None:
        """After a reboot: the sync starts again and the streams are asked for again."""
        self.counts["reboots"] += 1
        self._event(why, text, 4)
        self.request_streams()

    def _ack(self, msg: Any) -> None:
        if msg.command != _MAV_CMD_SET_MESSAGE_INTERVAL or self._pending is None:
            return
        target = (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0))
        if target != (0, 0) and target != (self.autopilot.system, COMPONENT_ID):
            return  # an answer to someone else
        name = self._pending[0]
        self._pending = None
        if msg.result == _MAV_RESULT_ACCEPTED:
            self.streams[name] = "accepted"
        else:
            self.streams[name] = f"refused (result {msg.result})"
            self._event("stream", f"{name}'s interval refused by the autopilot (MAV_RESULT {msg.result})", 4)
