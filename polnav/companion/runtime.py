"""``polnav companion``: the live pipeline on a companion computer, a heading to the autopilot.

Three threads. The **link loop** (the caller's) reads the autopilot (:class:`~polnav.mavlink.link.Link`),
turns its IMU messages into :class:`~polnav.pipeline.ImuSample` on the companion's clock through
the time sync (:mod:`polnav.companion.telemetry`) and pushes them into a
:class:`~polnav.pipeline.Pipeline` with an :class:`~polnav.filter.AttitudeFilter`, exactly as a
replay does. The **frame thread** reads the frame source (:mod:`polnav.companion.sources`) and
offers each exposure to the **compass worker** (:mod:`polnav.companion.worker`), which drops it
when busy. Each fix's observations go into the pipeline stamped at their exposure ``t`` and
arriving at the link loop's latest IMU time, so the filter fuses them at the exposure (replaying
its gyro from there). After a fix is fused the attitude and its covariance go out at once in the
recognized autopilot's form (``--send odometry`` or ``gps-input``, :mod:`polnav.mavlink.output`),
rate-limited, and then at :data:`BETWEEN_FIXES_HZ` until :data:`FIX_VALID_S` after that fix's
exposure. Without a recent fused fix nothing is sent, and the autopilot falls back on its own yaw.

A filter *session* ends when its data can no longer be trusted to follow on: the link lost, the
autopilot rebooted, a clock jump, or a gap in the IMU of more than :data:`MAX_IMU_GAP_S`. A new
filter starts from the compass alone, its polarization horizon and sun (the accelerometer is given
to it only once started: a restart may come in a turn, where the specific force is off the
vertical); fixes exposed before its first IMU sample are
dropped (counted ``stale``), and ODOMETRY's ``reset_counter`` is bumped, as it is on a
realignment of the filter. The ground station gets STATUSTEXT on each change (no fix and why,
night, link lost and back, the IMU stream, compass degraded) and NAMED_VALUE_FLOAT ``PN_HDG_SIG``
(heading sigma, deg) and ``PN_QUAL`` (compass quality, %) once a second; the console gets a
health line once a second.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.presets import default_fisheye_spec
from polnav.companion.health import COMPASS_QUALITY_WINDOW, DEGRADED_QUALITY, Counters, StatusBoard, compass_quality
from polnav.companion.sources import FrameSource, open_source
from polnav.companion.telemetry import IMU_MESSAGES, Telemetry
from polnav.companion.worker import CompassResult, CompassWorker, warm_up
from polnav.errors import PolnavError
from polnav.filter import AttitudeFilter
from polnav.io import read_camera
from polnav.mavlink.link import Link, LinkEvent
from polnav.mavlink.output import RateLimiter, gps_input_yaw_message, odometry_message
from polnav.mavlink.params import SENDS
from polnav.pipeline import CompassStage, FrameEvent, ImuSample, Pipeline
from polnav.replay.compare import euler_sigma_deg
from polnav.replay.sources import pattern_image

__all__ = ["BETWEEN_FIXES_HZ", "FIX_VALID_S", "MAX_FIX_AGE_S", "MAX_IMU_GAP_S", "SENT_TIME_SIGMA_S", "STATE_AGE_MS",
           "Companion", "CompanionOptions"]

#: an IMU gap (s, sample time) beyond which the filter starts again rather than bridge it
MAX_IMU_GAP_S = 0.5
#: no IMU sample for this long (s, arrival) while the link is up: the stream has stopped
IMU_STOPPED_S = 1.0
#: how old (ms) the attitude sent is when the autopilot receives it, from the time it is valid
#: at (ODOMETRY's ``time_usec``: the filter's latest IMU sample, which the autopilot's transport
#: and the link's loop have delayed; measured to the wire: the summary's ``state_age_p50_s``, 2-5
#: ms here): ArduPilot's ``VISO_DELAY_MS`` in --print-params (PX4 needs none,
#: :func:`polnav.mavlink.params.required_params`)
STATE_AGE_MS = 5.0
#: the attitude goes out this often between fixes (s^-1), so that neither autopilot finds its
#: source stale (ArduPilot after 300 ms, ``AP_VisualOdom_MAV::healthy``; PX4's EV yaw stops after
#: 200 ms, ``EV_MAX_INTERVAL``): the filter's attitude propagated on the autopilot's gyro...
BETWEEN_FIXES_HZ = 10.0
#: ...for this long (s) after the exposure of the latest fix fused; then nothing, and the
#: autopilot falls back on its own heading
FIX_VALID_S = 1.0
#: how well (s, 1 sigma) the autopilot places a sample in its own time: the delay parameter's
#: rounding and its clock mapping's jitter (ArduPilot's minimum-lag jitter correction, PX4's arrival
#: time before its TIMESYNC has converged); times the body rate, part of the sigma sent
SENT_TIME_SIGMA_S = 0.01
#: how late (s) a fix may reach the filter and still be fused at its exposure: the compass takes
#: about 0.5 s on a 1224x1024 frame here (the filter's default, 0.3 s, is for a replay's model)
MAX_FIX_AGE_S = 1.0
#: gravity updates per second (accelerometer samples averaged in blocks to this rate)
GRAVITY_RATE_HZ = 50.0
_STATUS_PREFIX = "polnav: "


@dataclass(frozen=True)
class CompanionOptions:
    """What ``polnav companion`` was asked (its ``--help``): ``mavlink`` the URI; ``camera_path``
    (None: the default fisheye, 1224x1024); ``source``; ``camera_rate_hz`` (None: the source's own,
    10 for sim); ``kind`` the filter; ``send``; ``rerun`` (``spawn`` or an .rrd path);
    ``duration_s`` (None: until stopped); ``imu_rate_hz`` asked of the autopilot; ``seed`` (sim)."""

    mavlink: str
    camera_path: str | None = None
    source: str = "sim"
    camera_rate_hz: float | None = None
    kind: str = "ekf"
    send: str = "odometry"
    rerun: str | None = None
    duration_s: float | None = None
    imu_rate_hz: float = 200.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.send not in SENDS:
            raise PolnavError(f"--send is one of {', '.join(SENDS)}, got {self.send!r}")

    def camera(self) -> Camera:
        return read_camera(self.camera_path) if self.camera_path else Camera(default_fisheye_spec(1224, 1024))


class Companion:
    """The running companion (module docstring). ``link``, ``camera`` and ``source`` may be given
    (tests, the benchmark); otherwise they come from ``options``. Health lines and events go to
    ``out``. :meth:`run` until ``stop`` is set, the duration is over or Ctrl-C / SIGTERM."""

    def __init__(self, options: CompanionOptions, *, link: Link | None = None, camera: Camera | None = None,
                 source: FrameSource | None = None, out: TextIO | None = None) -> None:
        self.options = options
        self.out = sys.stderr if out is None else out
        self.camera = options.camera() if camera is None else camera
        self.telemetry = Telemetry()
        stage = CompassStage(self.camera, self.telemetry.ephemeris)
        # what the user named is opened before the warm-up, so that a bad link, source or recording is said at once
        self.link = Link(options.mavlink, imu_rate_hz=options.imu_rate_hz) if link is None else link
        self.view = None
        try:
            self.source = source if source is not None else open_source(
                options.source, self.camera, attitude=self.telemetry.attitude, ephemeris=self.telemetry.ephemeris,
                rate_hz=options.camera_rate_hz, seed=options.seed, clock=self.link.now)
            if options.rerun:
                from polnav.companion.live_view import LiveView

                self.view = LiveView(options.rerun)
            warm_up(stage, options.kind)
        except BaseException:
            self.link.close()
            if self.view is not None:
                self.view.close()
            raise
        self.worker = CompassWorker(stage, after=self._after_fix if self.view else None, clock=self.link.now)
        self.counters = Counters()
        self.status = StatusBoard()
        self.limiter = RateLimiter()
        self.reset_counter = 0
        self.latency_s: list[float] = []  # exposure to the wire
        self.state_age_s: list[float] = []  # the attitude's time to the wire
        #: each sample sent: its time and its fix's exposure (companion s), yaw and yaw sigma (rad, ZYX)
        self.sent_log: deque[tuple[float, float, float, float]] = deque(maxlen=100_000)
        #: each filter restart: when (companion s) and why
        self.restarts: list[tuple[float, str]] = []
        self.log: list[str] = []
        self._session_no = 0
        self._accepted: deque[bool] = deque(maxlen=COMPASS_QUALITY_WINDOW)
        self._last_imu_arrival: float | None = None
        self._source_error: str | None = None
        self._source_done = threading.Event()
        self._frames = threading.Thread(target=self._frame_loop, name="polnav-frames", daemon=True)
        self._new_session(None)

    # -- the loop ------------------------------------------------------------------------------
    def run(self, stop: threading.Event | None = None) -> dict[str, Any]:
        """Run until ``stop``, the duration or an interrupt; the summary (:meth:`summary`)."""
        stop = threading.Event() if stop is None else stop
        link = self.link
        start = link.now()
        next_second = start + 1.0
        interrupted = False
        self._frames.start()
        try:
            while not stop.is_set():
                now = link.now()
                if self.options.duration_s is not None and now - start >= self.options.duration_s:
                    break
                for _, msg in link.poll(0.005):
                    self._message(msg)
                while link.events:
                    self._link_event(link.events.popleft())
                for res in self.worker.results():
                    self._fix(res)
                if now >= next_second:
                    next_second = max(next_second + 1.0, now)
                    self._each_second(now)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            self.close()
        return self.summary(link.now() - start, interrupted)

    def close(self) -> None:
        """Stop the source and the worker, close the link and the recording."""
        self.source.close()
        if self._frames.is_alive():
            self._frames.join(5.0)
        self.worker.close()
        self.link.close()
        if self.view is not None:
            self.view.close()

    # -- sessions ------------------------------------------------------------------------------
    def _new_session(self, why: str | None) -> None:
        """A new filter: nothing of the previous one carries over (module docstring)."""
        self.filter = AttitudeFilter(self.options.kind, max_delay_s=MAX_FIX_AGE_S)
        every = max(1, round(self.options.imu_rate_hz / GRAVITY_RATE_HZ))
        self.pipeline = Pipeline(self.filter, gravity_every=every)
        self._session_no += 1
        self._t_first: float | None = None
        self._t_imu: float | None = None
        self._fused = self._realigned = 0
        self._fused_exposure: float | None = None  # the latest fix fused
        self._sent_t = -math.inf
        self._omega = np.zeros(3)  # the body rate of the latest IMU sample, bias removed
        self._waiting: list[float] = []  # exposure times of the fixes pushed, not yet released
        if why is not None:
            self.restarts.append((self.link.now(), why))
            self.limiter.reset()
            self.reset_counter = (self.reset_counter + 1) % 256
            self._say(f"filter restarted: {why}")

    # -- the autopilot's messages ----------------------------------------------------------------
    def _message(self, msg: Any) -> None:
        s = self.telemetry.update(msg, self.link.sync)
        if s is None:
            if msg.get_type() in IMU_MESSAGES and not self.link.sync.synced:
                self.counters.add("stale")
            return
        self._imu(s)

    def _imu(self, s: ImuSample) -> None:
        self._last_imu_arrival = self.link.now()
        if self._t_imu is not None:
            if s.t <= self._t_imu:
                return  # the sync's estimate moved back by a little: that sample is not used
            if s.t - self._t_imu > MAX_IMU_GAP_S:
                self._new_session(f"a {s.t - self._t_imu:.1f} s gap in the IMU")
        if self._t_first is None:
            self._t_first = s.t
        self._t_imu = s.t
        if not self.filter.initialized:  # a start from the compass alone (module docstring)
            s = ImuSample(s.t, s.gyro_rad_s)
        self.pipeline.push(s)
        self.counters.add("imu")
        self._omega = s.gyro_rad_s - self.filter.gyro_bias
        if self._waiting and self._waiting[0] <= s.t:
            released = [t for t in self._waiting if t <= s.t]
            self._waiting = [t for t in self._waiting if t > s.t]
            fused = self.pipeline.counts["fused"]
            ok = fused > self._fused
            self._accepted.extend([ok] * len(released))
            if ok:
                self.counters.add("fused", fused - self._fused)
                self._fused = fused
                self._fused_exposure = max(released)
                self._send(s.t, self._fused_exposure)
                return
        fix = self._fused_exposure
        if fix is not None and s.t - fix <= FIX_VALID_S and s.t - self._sent_t >= 1.0 / BETWEEN_FIXES_HZ:
            self._send(s.t, None)

    # -- fixes ---------------------------------------------------------------------------------
    def _frame_loop(self) -> None:
        try:
            for t, frames in self.source:
                self.counters.add("frames")
                if not self.worker.offer(FrameEvent(t, frames, t), self._session_no):
                    self.counters.add("dropped")
        except (PolnavError, OSError, ValueError) as e:
            self._source_error = str(e)
        self._source_done.set()

    def _after_fix(self, ev: FrameEvent, fix: Any) -> None:
        """In the worker, for the recording: the exposure's patterns and sun."""
        t_boot = self.link.sync.to_autopilot(ev.t)
        if t_boot is not None:
            self.view.exposure(t_boot, pattern_image(self.camera, ev, fix), fix)

    def _fix(self, res: CompassResult) -> None:
        if res.tag != self._session_no or self._t_first is None or res.t < self._t_first:
            self.counters.add("stale")
            return
        fix = res.fix
        reason = res.error if fix is None else fix.reason
        if reason is not None or not res.observations:
            self.counters.add("no_fix")
            self._accepted.append(False)
            night = reason is not None and reason.startswith("night")
            self._status("fix", "night: " + reason.split(": ", 1)[1] if night else f"no fix: {reason or 'no sun'}")
            return
        self.counters.add("fixes")
        self._status("fix", "heading fix", 6)
        t_arrival = max(res.t, self._t_imu if self._t_imu is not None else res.t)
        for o in res.observations:
            self.pipeline.push(dataclasses.replace(o, t_arrival=t_arrival))
        self._waiting.append(res.t)

    # -- output --------------------------------------------------------------------------------
    def _send(self, t: float, t_exposure: float | None) -> None:
        """The filter's attitude at ``t``, after the fix exposed at ``t_exposure`` was fused (None:
        between fixes). Its covariance adds the timing term ``(omega s)(omega s)^T``, ``s`` =
        :data:`SENT_TIME_SIGMA_S`: the autopilot places the sample in its own time only that well."""
        f, link = self.filter, self.link
        if not f.initialized or link.autopilot is None:
            return
        realigned = int(f.health["realignments"])
        if realigned > self._realigned:
            self._realigned = realigned
            self.reset_counter = (self.reset_counter + 1) % 256
        if not self.limiter.ready(t):
            return
        w = self._omega * SENT_TIME_SIGMA_S
        q, cov = f.q_nb, f.P[:3, :3] + np.outer(w, w)
        time_usec = round(t * 1e6)  # the attitude's time on the companion clock (the autopilot maps it)
        if self.options.send == "odometry":
            msg = odometry_message(link.mav, link.autopilot.kind, time_usec, q, cov, max(1, self._quality()),
                                   self.reset_counter)
        else:
            msg = gps_input_yaw_message(link.mav, time_usec, math.radians(float(f.euler_deg[2])))
        if link.send(msg):
            self._sent_t = t
            self.counters.add("sent")
            sent_at = link.now()
            if t_exposure is not None:
                self.latency_s.append(sent_at - t_exposure)
            self.state_age_s.append(sent_at - t)
            sigma = self._sigma_deg(cov)
            self.sent_log.append((t, self._fused_exposure, math.radians(float(f.euler_deg[2])),
                                  math.radians(float(sigma[2]))))
            t_boot = link.sync.to_autopilot(t)
            if self.view is not None and t_boot is not None:
                self.view.attitude(t_boot, q, sigma)

    def _sigma_deg(self, cov: np.ndarray | None = None) -> np.ndarray:
        """ZYX roll, pitch, yaw sigma (deg) of the attitude error covariance ``cov`` (3x3, body;
        None: the filter's)."""
        f = self.filter
        P = f.P[:3, :3] if cov is None else cov
        return euler_sigma_deg(np.deg2rad(f.euler_deg)[None], P[None])[0]

    def _quality(self) -> int:
        return compass_quality(self._accepted)

    # -- status --------------------------------------------------------------------------------
    def _say(self, text: str) -> None:
        line = f"polnav companion: {text}"
        self.log.append(line)
        print(line, file=self.out, flush=True)

    def _status(self, topic: str, text: str, severity: int = 4) -> None:
        """Tell the console and the ground station when ``topic``'s condition changed."""
        change = self.status.set(topic, text, severity)
        if change is None:
            return
        self._say(text)
        self._statustext(*change)

    def _statustext(self, severity: int, text: str) -> None:
        link = self.link
        if link.autopilot is not None:
            link.send(link.mav.statustext_encode(severity, (_STATUS_PREFIX + text)[:50].encode()))
        if self.view is not None:
            t_boot = link.sync.to_autopilot(link.now())
            if t_boot is not None:
                self.view.event(t_boot, text, severity)

    def _link_event(self, ev: LinkEvent) -> None:
        if ev.kind in ("lost", "back", "found"):
            self._status("link", ev.text, ev.severity)
        else:
            self._say(ev.text)
            self._statustext(ev.severity, ev.text)
        if ev.kind in ("lost", "reboot", "clock jump"):
            self.telemetry.reset()
            self._new_session(ev.text)

    def _each_second(self, now: float) -> None:
        link = self.link
        imu_age = None if self._last_imu_arrival is None else now - self._last_imu_arrival
        if link.up and imu_age is not None and imu_age > IMU_STOPPED_S:
            if not self.status.current().get("imu", "").startswith("IMU stream stopped"):
                link.request_streams()
            self._status("imu", f"IMU stream stopped: nothing for {IMU_STOPPED_S:g} s (asked again)")
        elif link.up and imu_age is not None:
            self._status("imu", f"IMU: {self.telemetry.imu_kind}", 6)
        if self._source_done.is_set():
            self._status("camera", f"frame source ended{': ' + self._source_error if self._source_error else ''}")
        q = self._quality()
        if self._accepted.maxlen == len(self._accepted) and q < DEGRADED_QUALITY:
            self._status("quality", f"compass degraded: {q}% of the last {len(self._accepted)} fixes accepted")
        elif q >= DEGRADED_QUALITY:
            self._status("quality", f"compass quality {q}%", 6)
        sigma = self._sigma_deg()[2] if self.filter.initialized else math.nan
        if link.up and link.autopilot is not None:
            t_ms = round((link.sync.to_autopilot(now) or 0.0) * 1e3) & 0xFFFFFFFF
            link.send(link.mav.named_value_float_encode(t_ms, b"PN_HDG_SIG", float(sigma)))
            link.send(link.mav.named_value_float_encode(t_ms, b"PN_QUAL", float(q)))
        sync = link.sync
        sync_text = f"{sync.offset_s:+.3f} s (rtt {sync.rtt_s * 1e3:.1f} ms)" if sync.synced else "waiting"
        who = link.autopilot.describe() if link.autopilot else "no autopilot yet"
        line = self.counters.line(now, f"{link.state} {who}", sync_text, f" | heading sigma {sigma:.2f} deg")
        print(line, file=self.out, flush=True)
        if self.view is not None and sync.synced:
            r = self.counters.rates
            self.view.health(sync.to_autopilot(now), {"imu_hz": r["imu"], "frames_hz": r["frames"],
                                                      "dropped": self.counters.values["dropped"], "sent_hz": r["sent"],
                                                      "sync_rtt_ms": sync.rtt_s * 1e3, "link_up": float(link.up)})

    # -- the end -------------------------------------------------------------------------------
    def summary(self, duration_s: float, interrupted: bool = False) -> dict[str, Any]:
        """What was done: the filter and the message sent, counts, the link's counters, what it
        sent, the latency from exposure to the wire (p50, p99, s) and the age of the attitude sent
        (p50), the compass worker's counts and the last status."""
        lat, age = np.asarray(self.latency_s), np.asarray(self.state_age_s)
        link = self.link
        return {
            "duration_s": duration_s, "interrupted": interrupted, "filter": self.options.kind,
            "send": self.options.send,
            "autopilot": None if link.autopilot is None else {"kind": link.autopilot.kind,
                                                              "system": link.autopilot.system},
            "counts": dict(self.counters.values), "compass": dict(self.worker.counts),
            "link": dict(link.counts), "sent": dict(link.sent), "streams": dict(link.streams),
            "timesync": dict(link.sync.counts), "telemetry": dict(self.telemetry.counts),
            "reset_counter": self.reset_counter, "sessions": self._session_no,
            "restarts": [why for _, why in self.restarts],
            "latency_p50_s": float(np.percentile(lat, 50)) if lat.size else None,
            "latency_p99_s": float(np.percentile(lat, 99)) if lat.size else None,
            "state_age_p50_s": float(np.percentile(age, 50)) if age.size else None,
            "yaw_sigma_sent_deg_p50": (float(np.degrees(np.median([s for *_, s in self.sent_log])))
                                       if self.sent_log else None),
            "status": self.status.current(),
        }
