"""The attitude filter's front: gyro propagation and sun / heading / roll-pitch / gravity /
magnetometer updates, at their own times, on one of two backends.

Frames (docs/conventions.md): ``q_nb`` scalar-first Hamilton, body (FRD) to NED; ZYX Euler
angles; gyro rates body rad/s; accelerometer readings the body specific force in m/s^2 (level
and at rest ``[0, 0, -g]``); times seconds on the IMU clock.

``kind="ekf"`` is a multiplicative error-state EKF (:mod:`polnav.filter.ekf`), ``"ukf"`` an USQUE
unscented filter (:mod:`polnav.filter.ukf`), both with the right (body-frame) error
``q = q_hat (x) Exp(dtheta)`` and the error state ``[dtheta, dbias(, dC)]``, ``C`` the gyro
correction (body rate ``(I + C)(omega_measured - bias)``). The parts: the configuration
(:mod:`~polnav.filter.config`), the start (:mod:`~polnav.filter.initializer`), the gravity
direction (:mod:`~polnav.filter.gravity`), gating and health (:mod:`~polnav.filter.gating`) and
delayed fusion (:mod:`~polnav.filter.delay`). A camera observation's covariance gets the
timestamp term ``R + s^2 (H w)(H w).T`` (``s = obs_time_sigma_s``, ``w`` the corrected rate of
the step ending at its time). docs/filter.md has the design notes and their measurements.
"""

from __future__ import annotations

import math

import numpy as np

from polnav.checks import array
from polnav.errors import PolnavError
from polnav.filter.backend import sensitivity_of
from polnav.filter.compiled import kernels
from polnav.filter.checks import time_s, vec3
from polnav.filter.config import FilterConfig
from polnav.filter.delay import DelayBuffer, replay, run_to
from polnav.filter.ekf import ErrorStateEKF
from polnav.filter.gating import Gating, new_health
from polnav.filter.gravity import GravityAverage, GravityAverager, variance_params
from polnav.filter.gravity_fusion import GravityFusion
from polnav.filter.history import FilterHistory
from polnav.filter.imu_noise import ImuNoise
from polnav.filter.initializer import Initializer
from polnav.filter.models import DOWN_NED, EulerModel, VectorModel, heading_model, roll_pitch_model
from polnav.filter.quaternion import euler_zyx_s, mul_s, rotate_inverse_s
from polnav.filter.ukf import UsqueUKF
from polnav.observations import (
    GravityObservation,
    HeadingObservation,
    MagObservation,
    Observation,
    RollPitchObservation,
    SunObservation,
)

__all__ = ["AttitudeFilter"]

#: the camera's observations, whose timestamps are uncertain against the IMU clock
_CAMERA_KINDS = frozenset(("sun", "heading", "roll_pitch"))
#: an observation stamped up to this far (s) ahead of the gyro is fused after holding the
#: latest rate up to its time; further ahead it is rejected (``from_future``)
MAX_AHEAD_S = 0.1

#: A gyro sample beyond this (rad/s, per axis; MEMS gyros saturate near 35) is refused.
MAX_RATE_RAD_S = 1000.0

#: predict_block's refusals, by propagation.check_run's code
_REFUSED = {-1: f"gyro_rad_s reaches {{top:.3g}} rad/s, beyond {MAX_RATE_RAD_S:g} (or is not a number): not body rates",
            -2: "t must be finite",
            -3: "acc_at must be increasing indices of the {k} samples",
            -4: "acc_m_s2 must be finite"}
_NO_AT = np.zeros(0, dtype=np.int64)
_NO_ACC = np.zeros((0, 3))
_NO_AVERAGE = np.zeros(16)


def _gravity_samples(acc_at, acc_m_s2) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`AttitudeFilter.predict_block`'s accelerometer samples as int64 indices (m,) and
    float64 rows (m, 3) (their values are checked with the run's)."""
    if acc_at is None and acc_m_s2 is None:
        return _NO_AT, _NO_ACC
    if acc_at is None or acc_m_s2 is None:
        raise PolnavError("predict_block takes acc_at and acc_m_s2 together")
    at = np.asarray(acc_at)
    acc = np.ascontiguousarray(array(acc_m_s2, "acc_m_s2"))
    m = at.size
    if at.shape != (m,) or (m and at.dtype.kind not in "iu") or acc.shape != (m, 3):
        raise PolnavError(f"predict_block needs acc_at (m,) sample indices and acc_m_s2 (m, 3), got shapes {at.shape} "
                          f"and {acc.shape}")
    return (at if at.dtype == np.int64 else at.astype(np.int64)), acc


class AttitudeFilter(GravityFusion):
    """Attitude (``q_nb``), gyro bias and sensitivity from gyro samples and observations.

    ``AttitudeFilter(kind, config=None, **overrides)``: ``kind`` ``"ekf"`` or ``"ukf"``;
    ``config`` a :class:`~polnav.filter.config.FilterConfig` (default: its defaults) and
    ``overrides`` any of its field names (e.g. ``imu="icm-42688-p"``, ``gravity_mode="block"``,
    ``history_every=1``).
    """

    def __init__(self, kind: str = "ekf", config: FilterConfig | None = None, **overrides) -> None:
        if not isinstance(kind, str) or kind not in ("ekf", "ukf"):
            raise PolnavError(f"kind must be 'ekf' or 'ukf', got {kind!r}")
        cfg = FilterConfig.from_options(config, **overrides)
        self.config = cfg
        imu = cfg.noise
        #: the IMU noise the filter uses
        self.imu: ImuNoise = imu
        #: whether the gyro's sensitivity is estimated (15 states) or process noise (6)
        self.estimates_sensitivity = cfg.n_states == 15
        if kind == "ekf":
            self._be = ErrorStateEKF(imu, cfg.n_states)
        elif kind == "ukf":
            self._be = UsqueUKF(imu, alpha=cfg.ukf_alpha, beta=cfg.ukf_beta, kappa=cfg.ukf_kappa, n=cfg.n_states)
        else:
            raise PolnavError(f"kind must be 'ekf' or 'ukf', got {kind!r}")
        self.kind = kind
        self.gravity_mode = cfg.gravity_mode
        self.history_every = int(cfg.history_every)
        self.history = FilterHistory()
        self._time_var = cfg.obs_time_var_s2
        self._g = float(cfg.gravity_m_s2)
        self._gating = Gating(cfg)
        self._gate = self._gating.thresholds
        #: the compiled gravity average's parameters: its time constant, the turn term's speed, the
        #: fusions' interval and gate threshold, whether the EKF's kernel fuses it (set per run),
        #: its variance's constants (:func:`polnav.filter.gravity.variance_params`)
        self._gpar = np.array((cfg.gravity_tau_s, cfg.gravity_implied_speed_m_s, cfg.gravity_fuse_every,
                               self._gate[2], 0.0, *variance_params(cfg)))
        self._health: dict = {}
        self._init = Initializer(cfg)
        self._last_gyro = np.zeros(3)
        self._reset_runtime()
        kernels()  # numba's import now, not at the first update of a live stream (~0.4 s)

    def _reset_runtime(self) -> None:
        self.initialized = False
        self._t: float | None = None
        self._buf = DelayBuffer(self.config.max_delay_s)
        self._grav = GravityAverager(self.config)
        self._gating.reset()
        self._replaying = False
        self._n_predict = 0
        self._last_down: tuple[float, np.ndarray] | None = None  # (t, body down) from gravity
        self._init.pending.clear()
        self._health.clear()
        self._health.update(new_health())

    # -- state ----------------------------------------------------------------------------------
    @property
    def q_nb(self) -> np.ndarray:
        """Attitude, scalar-first Hamilton, body FRD to NED (NaN before initialization)."""
        if not self.initialized:
            return np.full(4, np.nan)
        return np.array(self._be.q)

    @property
    def euler_deg(self) -> np.ndarray:
        """``[roll, pitch, yaw]`` in degrees (ZYX; yaw from north toward east, in (-180, 180])."""
        if not self.initialized:
            return np.full(3, np.nan)
        return np.degrees(euler_zyx_s(self._be.q))

    @property
    def gyro_bias(self) -> np.ndarray:
        """Estimated gyro bias, body rad/s (``omega_measured = omega_true + bias``)."""
        return np.array(self._be.b)

    @property
    def gyro_sensitivity(self) -> np.ndarray:
        """Estimated gyro sensitivity error ``S`` (3x3; ``omega_measured = (I + S) omega_true +
        bias``), ``(I + C)^-1 - I``; zero when not estimated."""
        return sensitivity_of(self._be.c)

    @property
    def P(self) -> np.ndarray:
        """Covariance of ``[dtheta (rad, body), dbias (rad/s), dC]`` (15x15, ``dC`` row-major),
        or of ``[dtheta, dbias]`` (6x6) without the sensitivity."""
        return np.array(self._be.P)

    @property
    def t(self) -> float | None:
        """Time of the state (s), ``None`` before the first propagation."""
        return self._t

    @property
    def health(self) -> dict:
        """Counters and last test ratios (a copy): ``initialized``, ``init_source``, ``predicts``,
        ``predict_before_init``, ``time_not_increasing``, ``too_old``, ``from_future``,
        ``delayed``, ``realignments``, ``gravity_skipped``, ``gravity_samples`` and per kind
        ``<kind>_accepted``, ``<kind>_rejected``, ``<kind>_test_ratio``."""
        return dict(self._health)

    # -- start ----------------------------------------------------------------------------------
    def initialize(self, q_nb=None, t: float | None = None, *, gyro_bias=None,
                   attitude_sigma_deg: float | None = None) -> None:
        """Start from ``q_nb`` (scalar-first, body to NED) at ``t`` (``None``: the next gyro
        sample's time), or with ``q_nb=None`` wait for the observations to start from
        (:mod:`polnav.filter.initializer`). Clears the health counters and the delay buffer."""
        self._reset_runtime()
        if q_nb is None:
            return
        q = array(q_nb, "q_nb")
        if q.shape != (4,) or not np.all(np.isfinite(q)) or not 0.5 < np.linalg.norm(q) < 2:
            raise PolnavError(f"q_nb must be a finite unit quaternion [w, x, y, z], got {q.tolist()}")
        b = np.zeros(3) if gyro_bias is None else vec3(gyro_bias, "gyro_bias")
        s = self.config.init_attitude_sigma_rad if attitude_sigma_deg is None else math.radians(float(attitude_sigma_deg))
        self._start(q, b, s, None if t is None else time_s(t), "given")

    def _start(self, q, b, att_sigma: float, t: float | None, source: str) -> None:
        cfg = self.config
        P = np.diag([att_sigma**2] * 3 + [cfg.init_bias_sigma_rad_s**2] * 3
                    + [self.imu.gyro_scale_sigma**2] * (self._be.n - 6))
        self._be.reset(q, b, P)
        self.initialized = True
        self._health["initialized"] = True
        self._health["init_source"] = source
        pre = self._init
        self._t = pre.t_pre if t is None else t
        self._buf.clear()
        if self._t is not None:
            self._push_event(self._t, None)
        # a start in the past (late observations): on through the gyro samples kept since then
        for tk, wk in list(pre.pre):
            if tk > self._t + 1e-12:
                self._propagate(wk, tk)
        pre.pre.clear()

    # -- propagation ----------------------------------------------------------------------------
    def predict(self, gyro_rad_s, t: float) -> None:
        """Propagate to ``t`` (s) with the body rate ``gyro_rad_s`` (rad/s, FRD) measured at
        ``t``, held over ``(t_previous, t]``. Before the start the sample is kept and counted; a
        time that does not increase is ignored and counted."""
        w = vec3(gyro_rad_s, "gyro_rad_s")
        if not (-MAX_RATE_RAD_S < w[0] < MAX_RATE_RAD_S and -MAX_RATE_RAD_S < w[1] < MAX_RATE_RAD_S
                and -MAX_RATE_RAD_S < w[2] < MAX_RATE_RAD_S):
            raise PolnavError(f"gyro_rad_s {w.tolist()} is beyond {MAX_RATE_RAD_S:g} rad/s: not a body rate")
        t = time_s(t)
        h = self._health
        if not self.initialized:
            self._init.keep_gyro(t, w)
            self._last_gyro = w
            h["predict_before_init"] += 1
            return
        if self._t is None:
            self._t = t
            self._last_gyro = w
            self._push_event(t, None)
            return
        if t <= self._t:
            h["time_not_increasing"] += 1
            return
        self._propagate(w, t)
        h["predicts"] += 1
        self._n_predict += 1
        if self.history_every > 0 and self._n_predict % self.history_every == 0:
            be = self._be
            self.history.record_state(t, be.q, be.b, be.P, be.c)

    def predict_block(self, t, gyro_rad_s, acc_at=None, acc_m_s2=None) -> None:
        """:meth:`predict` for each sample of a run, ``gyro_rad_s`` (k, 3) rad/s at the times
        ``t`` (k,) s, and :meth:`update_gravity` with ``acc_m_s2[e]`` (m, 3) right after the
        sample ``acc_at[e]`` (m,) (indices, increasing); the counters and history rows the same.
        After the start and with increasing times in compiled loops
        (:mod:`polnav.filter.propagation`), the inertial average's samples included, its fusions
        between them: the same as sample by sample to rounding (docs/filter.md)."""
        ts = np.ascontiguousarray(array(t, "t"))
        ws = np.ascontiguousarray(array(gyro_rad_s, "gyro_rad_s"))
        k = ts.size
        if ts.shape != (k,) or ws.shape != (k, 3):
            raise PolnavError(f"predict_block needs t (k,) and gyro_rad_s (k, 3), got shapes {ts.shape} and {ws.shape}")
        at, acc = _gravity_samples(acc_at, acc_m_s2)
        if k == 0 and at.size == 0:
            return
        status = kernels().check_run(ts, ws, MAX_RATE_RAD_S, at, acc)
        if status < 0:
            raise PolnavError(_REFUSED[status].format(top=float(np.abs(ws).max()) if k else 0.0, k=k))
        # sample by sample: before the start, times that do not increase, the first sample after a
        # start without a time, samples not after now
        i = e = 0
        while i < k and (status == 1 or not self.initialized or self._t is None or ts[i] <= self._t):
            self.predict(ws[i], float(ts[i]))
            if e < at.size and at[e] == i:
                self.update_gravity(acc[e], float(ts[i]))
                e += 1
            i += 1
        while i < k:
            if e < at.size and (self.gravity_mode != "inertial" or self._grav.state is None):
                j = int(at[e]) + 1  # a sample the average cannot take compiled: in update_gravity
                self._predict_run(ts[i:j], ws[i:j], _NO_AT, _NO_ACC)
                self.update_gravity(acc[e], float(ts[j - 1]))
                e += 1
            else:
                j = k
                self._predict_run(ts[i:], ws[i:], at[e:] - i, acc[e:])
                e = at.size
            i = j

    def _predict_run(self, ts: np.ndarray, ws: np.ndarray, at: np.ndarray, acc: np.ndarray) -> None:
        """:meth:`_propagate_run` counted and recorded as predictions."""
        every = self.history_every
        first = every - 1 - self._n_predict % every if every > 0 else 0
        self._propagate_run(ts, ws, at, acc, first, every)
        self._health["predicts"] += ts.size
        self._n_predict += ts.size

    def _propagate_run(self, ts: np.ndarray, ws: np.ndarray, at: np.ndarray, acc: np.ndarray, first: int = 0,
                       every: int = 0) -> None:
        """Propagate through the samples ``ws`` at ``ts`` (increasing, after now) with the
        inertial average's samples ``acc`` after the samples ``at`` (the average started, no
        airspeed), compiled, the EKF's compiled update fusing the average when due
        (:meth:`_fused_in_run`); the UKF's fusions, those of an average with compensated samples
        and the UKF's samples whose covariance it cannot factor here between the compiled
        stretches, each stretch one delay-buffer event ``("gyros", ts, ws, at, acc)``. With
        ``every > 0`` a history row after the samples ``first, first + every, ...``."""
        grav, h, k, be = self._grav, self._health, ts.size, self._be
        gpar = self._gpar
        gpar[4] = 1.0 if be.kind == "ekf" and be.compiled_update else 0.0
        i = e = 0
        while i < k:
            g = grav.state.flat() if at.size > e else _NO_AVERAGE
            gout = np.zeros(4, dtype=np.int64)
            f = (first - i) % every if every > 0 else 0
            run_at, run_acc = (at, acc) if i == 0 and e == 0 else (at[e:] - i, acc[e:])
            fus = np.empty((run_at.size, 12))
            done, ne, rot, rows_x, rows_P = be.predict_block(self._t, ts[i:], ws[i:], grav.rot, f, every,
                                                             (g, run_at, run_acc, gpar, gout, fus))
            if done:
                j = i + done
                if grav.state is not None:
                    grav.rot = rot
                if ne:
                    grav.state = GravityAverage.from_flat(g)
                self._t = float(ts[j - 1])
                self._last_gyro = ws[j - 1]
                if rows_x.shape[0]:
                    self.history.record_states(ts[i + f:j:every].copy(), rows_x, rows_P)
                if not self._replaying:
                    h["gravity_samples"] += int(gout[0])
                    h["gravity_skipped"] += int(gout[1])
                if gout[3]:
                    self._fused_in_run(fus[:gout[3]])
                if gout[2]:
                    self._fuse_average(self._t)
                self._push_event(self._t, ("gyros", ts[i:j], ws[i:j], run_at[:ne], run_acc[:ne]))
                i, e = j, e + ne
            if i < k and not gout[2]:  # the UKF's sample whose covariance it cannot factor
                self._propagate(ws[i], float(ts[i]))
                if every > 0 and (i - first) % every == 0:
                    self.history.record_state(self._t, be.q, be.b, be.P, be.c)
                while e < at.size and at[e] == i:
                    self._acc_step(acc[e])
                    e += 1
                i += 1

    def _fused_in_run(self, rows: np.ndarray) -> None:
        """What :meth:`_fuse_average` records of a fusion, for those the compiled run made
        (``propagation._fuse_gravity``'s rows): skips, the latest down, counters and
        innovation rows (not while replaying)."""
        h, replaying = self._health, self._replaying
        for t, nis, ratio, accepted, y0, y1, s0, s1, m0, m1, m2, skipped in rows.tolist():
            if skipped:
                if not replaying:
                    h["gravity_skipped"] += 1
                continue
            self._last_down = (t, np.array((m0, m1, m2)))
            if not replaying:
                self._gating.count(h, "gravity", ratio, accepted > 0)
                if self.history_every > 0:
                    self.history.record_innovation(t, "gravity", [y0, y1], [s0, s1], nis, ratio, accepted > 0)

    def _propagate(self, w: np.ndarray, t: float) -> None:
        dq = self._be.predict(w, t - self._t)
        grav = self._grav
        if grav.state is not None:
            # the body rotation since the average's last sample, applied to it at the next one
            grav.rot = mul_s(grav.rot, dq)
        self._t = t
        self._last_gyro = w
        self._push_event(t, ("gyro", w))

    def _push_event(self, t: float, ev) -> None:
        grav = self._grav
        self._buf.push(t, ev, self._be.get_state(), self._last_gyro, grav.state, grav.rot)

    # -- updates --------------------------------------------------------------------------------
    def update_sun(self, sun_body, sun_ned, cov_body, t: float | None = None) -> bool:
        """Fuse a sun direction measured in body (FRD) against the ephemeris sun in NED;
        ``cov_body`` the 3x3 covariance of the measured unit vector (rad^2 in its tangent plane,
        full or rank 2); ``t`` its time (``None``: now). Returns whether it was accepted."""
        return self._fuse("sun", VectorModel(sun_body, sun_ned, cov_body, name="sun"), t)

    def update_mag(self, mag_body, mag_ned, cov_body, t: float | None = None) -> bool:
        """Fuse a magnetometer reading (body) against the field in NED (same units in both);
        ``cov_body`` (3x3) in those units squared. Only the direction is used."""
        mb = vec3(mag_body, "mag_body")
        n = float(np.linalg.norm(mb))
        if n == 0:
            raise PolnavError("mag_body must not be the zero vector")
        C = array(cov_body, "mag cov_body") / (n * n)
        return self._fuse("mag", VectorModel(mb, vec3(mag_ned, "mag_ned"), C, name="mag"), t)

    def update_heading(self, heading_rad: float, sigma_rad: float, t: float | None = None) -> bool:
        """Fuse a heading (ZYX yaw from north toward east, rad) of standard deviation
        ``sigma_rad``; the residual is wrapped."""
        return self._fuse("heading", heading_model(heading_rad, sigma_rad), t)

    def update_roll_pitch(self, roll_rad: float, pitch_rad: float, cov, t: float | None = None) -> bool:
        """Fuse roll and pitch (ZYX, rad; e.g. from the horizon) with their 2x2 covariance."""
        return self._fuse("roll_pitch", roll_pitch_model(roll_rad, pitch_rad, cov), t)

    def update(self, obs: Observation) -> bool:
        """Fuse a typed observation (:mod:`polnav.observations`) at its own time ``obs.t``; its
        type has checked its values, so the sun, heading and roll/pitch models are built without
        checking them again (``checked=True``)."""
        if isinstance(obs, SunObservation):
            return self._fuse("sun", VectorModel(obs.sun_body, obs.sun_ned, obs.cov_body, name="sun", checked=True),
                              obs.t)
        if isinstance(obs, RollPitchObservation):
            return self._fuse("roll_pitch", EulerModel((0, 1), obs.roll_pitch_rad, obs.cov_rad2, name="roll_pitch",
                                                       checked=True), obs.t)
        if isinstance(obs, HeadingObservation):
            s = math.sqrt(obs.var_rad2)
            return self._fuse("heading", EulerModel((2,), [obs.heading_rad], [[s * s]], name="heading", checked=True),
                              obs.t)
        if isinstance(obs, GravityObservation):
            lam = float(np.max(np.linalg.eigvalsh(obs.cov_m2_s4)))
            return self.update_gravity(obs.acc_body_m_s2, obs.t, sigma_rad=math.sqrt(lam) / self._g if lam > 0 else None)
        if isinstance(obs, MagObservation):
            return self.update_mag(obs.mag_body, obs.mag_ned, obs.cov_body, obs.t)
        raise PolnavError(f"update() takes an observation of polnav.observations, got {type(obs).__name__}")

    # -- fusion at a time -----------------------------------------------------------------------
    def _fuse(self, kind: str, model, t) -> bool:
        if not self.initialized:
            pre = self._init
            tt = time_s(t) if t is not None else (pre.t_pre if pre.t_pre is not None else 0.0)
            start = pre.offer(kind, model, tt)
            if start is None:
                return False
            q, t0, source = start
            self._start(q, np.zeros(3), self.config.init_attitude_sigma_rad, t0, source)
            return True
        if t is None or (type(t) is float and self._t is not None and abs(t - self._t) <= 1e-9):
            return self._fuse_now(kind, model)  # now: the common case, without _at_time's closure
        return self._at_time(kind, t, lambda: self._fuse_now(kind, model))

    def _at_time(self, kind: str, t, action) -> bool:
        """Run ``action`` (an update at the current state, which records its event) at ``t``:
        now, after holding the rate a little ahead, or in the past by replay."""
        if t is None or self._t is None:
            return action()
        t = time_s(t)
        now = self._t
        h = self._health
        if t > now + 1e-9:
            if t > now + MAX_AHEAD_S:
                h["from_future"] += 1
                h[f"{kind}_rejected"] += 1
                return False
            self._propagate(self._last_gyro, t)  # hold the latest rate up to the measurement
            return action()
        if t >= now - 1e-9:
            return action()
        if not self._buf.covers(t, now):
            h["too_old"] += 1
            h[f"{kind}_rejected"] += 1
            return False
        return self._fuse_delayed(action, t)

    def _fuse_delayed(self, action, t: float) -> bool:
        (t0, _, state, gyro, gav, gav_rot), later = self._buf.rewind(t)
        self._grav.restore((gav, gav_rot))
        self._be.set_state(state)
        self._t = t0
        self._last_gyro = gyro  # (at t0 itself the snapshot's own sample stays the latest rate)
        run = run_to(later, t, t0, gyro)
        self._replaying = True  # (the run's accelerometer samples were counted when they came)
        try:
            if run is not None:
                self._propagate_run(*run)
        finally:
            self._replaying = False
        self._health["delayed"] += 1
        accepted = action()
        self._replaying = True
        try:
            replay(later, self._replay_gyro, self._replay_gyros, self._acc_step, self._gravity_block_step,
                   lambda kind, model: self._fuse_now(kind, model, replay=True))
        finally:
            self._replaying = False
        return accepted

    def _replay_gyro(self, w, te: float) -> None:
        if te > self._t + 1e-12:
            self._propagate(w, te)

    def _replay_gyros(self, ts: np.ndarray, ws: np.ndarray, at: np.ndarray, acc: np.ndarray) -> None:
        j = int(np.searchsorted(ts, self._t + 1e-12, side="right"))  # (the first covers the rest of its step)
        if j == 0:
            self._propagate_run(ts, ws, at, acc)
        elif j < ts.size:
            later = at >= j
            self._propagate_run(ts[j:], ws[j:], at[later] - j, acc[later])

    def _fuse_now(self, kind: str, model, replay: bool = False, record: bool = True) -> bool:
        be = self._be
        nis, ratio, accepted, y, var = be.fuse(model, self._time_var if kind in _CAMERA_KINDS else 0.0,
                                               self._gate[model.dim])
        gating = self._gating
        if record:
            self._push_event(self._t, ("obs", kind, model))
        if replay or self._replaying:
            return accepted
        gating.count(self._health, kind, ratio, accepted)
        if self.history_every > 0:
            self.history.record_innovation(self._t, kind, y, var, nis, ratio, accepted)
        qn = gating.after(kind, accepted, be.q, model, self._down_body)
        if qn is not None:
            self._realign(qn)
        return accepted

    def _down_body(self) -> np.ndarray:
        """Down in body: the latest gravity direction (within 1 s), else the estimate's."""
        if self._last_down is not None and self._t is not None and abs(self._t - self._last_down[0]) < 1.0:
            return self._last_down[1]
        return np.array(rotate_inverse_s(self._be.q, DOWN_NED))

    def _realign(self, qn) -> None:
        """Reset the attitude to ``qn``, its covariance block to the initial one."""
        be = self._be
        be.reset(qn, be.b, Gating.reset_attitude_cov(be.P, self.config.init_attitude_sigma_rad), be.c)
        self._health["realignments"] += 1
        self._buf.clear()
        self._push_event(self._t, None)
