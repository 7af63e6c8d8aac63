"""The attitude filter: gyro propagation, sun / heading / roll-pitch / gravity (and magnetometer)
updates, innovation gating, realignment, delayed observations and a history.

Frames (CONVENTIONS.md): ``q_nb`` is scalar-first Hamilton and rotates body (FRD) vectors to NED;
Euler angles are ZYX (yaw from north toward east); gyro rates are body rad/s; accelerometer
readings are the body specific force in m/s^2 (level and at rest: ``[0, 0, -g]``). Times are
seconds on the IMU clock.

Two backends share the process noise (:mod:`polnav.filter.imu_noise`) and the measurement models
(:mod:`polnav.filter.models`): ``kind="ekf"``, a multiplicative error-state EKF on filterpy's
``ExtendedKalmanFilter`` (:mod:`polnav.filter.ekf`), and ``kind="ukf"``, an USQUE-style unscented
filter on filterpy's ``UnscentedKalmanFilter`` (:mod:`polnav.filter.ukf`). Both use the right
(body-frame) error ``q = q_hat (x) Exp(dtheta)``, with the error state ``[dtheta, dbias]`` and
its 6x6 covariance ``P``.

Behaviour (all counted in :attr:`AttitudeFilter.health`):

- **Gating**: every update computes ``nis = y.T S^-1 y`` and the test ratio
  ``nis / chi2.ppf(gate_probability, dof)`` (``gate_sigma`` instead: the threshold of a
  ``gate_sigma``-sigma scalar gate carried to ``dof`` degrees of freedom through its
  probability); a ratio above 1 rejects the update and leaves the state untouched.
- **Realignment**: after ``realign_after`` consecutive rejected sun (or heading, or magnetometer)
  observations the attitude is reset from the observation (sun/mag: TRIAD with the latest gravity
  direction, or the current estimate's, as primary; heading: the yaw, keeping roll and pitch) and
  the attitude block of ``P`` reset to ``init_attitude_sigma_deg`` (cross terms cleared).
- **Adaptive gravity noise**: the accelerometer direction's standard deviation is
  ``gravity_sigma_rad * sqrt(1 + (dev / gravity_acc_tol)^2 + (rate / gravity_rate_tol)^2)`` with
  ``dev = | |a| - g | / g`` and ``rate`` the latest measured turn rate (rad/s); beyond
  ``dev > gravity_max_dev`` the sample is skipped. The defaults make the two terms the tilt
  that a manoeuvre gives the specific force: a non-gravitational acceleration ``dev g`` tilts it
  by up to ``dev`` rad (``gravity_acc_tol = gravity_sigma_rad``), and a coordinated turn at
  ``rate`` and airspeed ``V`` by ``atan(V rate / g)`` (``gravity_rate_tol = gravity_sigma_rad g / V``,
  0.02 rad/s for ``V`` = 15 m/s, a small UAV). Between manoeuvres the gravity direction holds
  roll and pitch; during them the gyro does.
- **Initialization**: from a given ``q_nb``, or (``initialize()`` / by default) by TRIAD from the
  first gravity direction (primary; or a roll/pitch observation) and the first sun vector
  (secondary; or a heading or magnetometer observation). Gyro samples before that keep the latest
  rate and time and change nothing.
- **Delayed observations**: the filter keeps ``(t, event, state snapshot)`` for the last
  ``max_delay_s`` seconds; an observation stamped ``t`` in the past is fused at ``t`` from the
  snapshot at or before ``t`` (propagated to ``t`` with the gyro sample that covers it) and the
  stored gyro samples and updates after ``t`` are replayed to now. Older than the horizon: rejected
  and counted (``too_old``). Replayed updates are gated again but not counted again. An
  observation stamped up to 0.1 s ahead of the latest gyro sample is fused after holding that
  rate up to its time; further ahead it is rejected (``from_future``).
- **Timestamps**: a gyro sample whose time does not increase is ignored and counted.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from scipy.stats import chi2

from polnav.errors import PolnavError
from polnav.filter.ekf import ErrorStateEKF
from polnav.filter.history import FilterHistory
from polnav.filter.imu_noise import DEFAULT_IMU, G0, ImuNoise
from polnav.filter.models import (
    DOWN_NED,
    EulerModel,
    VectorModel,
    gravity_model,
    heading_model,
    roll_pitch_model,
)
from polnav.filter.observation import Observation
from polnav.filter.quaternion import (
    euler_zyx_s,
    from_euler_zyx,
    from_matrix,
    normalize_s,
    rotate_inverse_s,
)
from polnav.filter.ukf import UsqueUKF

__all__ = ["AttitudeFilter", "run_filter", "triad"]

DEG = math.pi / 180.0
_REALIGN_KINDS = ("sun", "heading", "mag")


def _vec3(v, name: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise PolnavError(f"{name} must be a 3-vector of numbers, got {v!r}") from None
    if a.shape != (3,):
        raise PolnavError(f"{name} must be a 3-vector, got shape {a.shape}")
    if not (math.isfinite(a[0]) and math.isfinite(a[1]) and math.isfinite(a[2])):
        raise PolnavError(f"{name} must be finite, got {a.tolist()}")
    return a


def _time(t, name: str = "t") -> float:
    try:
        t = float(t)
    except (TypeError, ValueError):
        raise PolnavError(f"{name} must be a number of seconds, got {t!r}") from None
    if not math.isfinite(t):
        raise PolnavError(f"{name} must be finite, got {t}")
    return t


def triad(b1, r1, b2, r2) -> np.ndarray:
    """``q_nb`` from two body directions and their NED references by TRIAD; the first pair is
    primary (exact), the second fixes the rotation about it. Raises :class:`PolnavError` when the
    two directions are within about 1 degree of parallel."""
    b1, r1, b2, r2 = (np.asarray(v, dtype=np.float64) / np.linalg.norm(v) for v in (b1, r1, b2, r2))

    def frame(a, c):
        n = np.cross(a, c)
        s = np.linalg.norm(n)
        if s < 0.02:
            raise PolnavError("TRIAD: the two directions are (nearly) parallel, the attitude is undetermined")
        n = n / s
        return np.column_stack([a, n, np.cross(a, n)])

    R = frame(r1, r2) @ frame(b1, b2).T
    return from_matrix(R)


class AttitudeFilter:
    """Attitude (``q_nb``) and gyro bias from gyro samples and compass / accelerometer updates.

    Parameters (SI units unless named otherwise):

    - ``kind``: ``"ekf"`` (error-state EKF) or ``"ukf"`` (USQUE unscented filter).
    - ``imu``: an :class:`~polnav.filter.imu_noise.ImuNoise` or a preset name (``"icm-42688-p"``,
      ``"bmi088"``); default :data:`~polnav.filter.imu_noise.DEFAULT_IMU` (BMI088 gyro noise
      density 0.014 deg/s/sqrt(Hz), five times the ICM-42688-P's 0.0028; bias random walk
      3e-4 deg/s/sqrt(s), several times the random-walk equivalent of the parts' bias
      instability). ``gyro_noise`` (rad/s/sqrt(Hz)) and ``gyro_bias_walk`` (rad/s/sqrt(s))
      override its figures.
    - ``init_attitude_sigma_deg`` (5), ``init_bias_sigma_deg_s`` (1, the BMI088's zero-rate
      offset; ICM-42688-P: 0.5): the initial standard deviations, per axis.
    - ``gate_probability`` (0.9999) or ``gate_sigma``: the innovation gate (module docstring).
    - ``realign_after`` (10): consecutive rejected sun/heading/mag observations before a
      realignment (0: never).
    - ``max_delay_s`` (0.3): how far in the past an observation may be stamped.
    - ``gravity_sigma_rad`` (0.03), ``gravity_acc_tol`` (0.03), ``gravity_rate_tol`` (0.02 rad/s),
      ``gravity_max_dev`` (0.5), ``g`` (9.80665): the adaptive gravity update.
    - ``ukf_alpha``, ``ukf_beta``, ``ukf_kappa`` (0.5, 2, 0): Merwe's sigma-point parameters.
    - ``history_every`` (0): record the state every n-th propagation step in :attr:`history`
      (0: no state rows; innovations are recorded whenever ``history_every > 0``).
    """

    def __init__(
        self,
        kind: str = "ekf",
        *,
        imu: ImuNoise | str | None = None,
        gyro_noise: float | None = None,
        gyro_bias_walk: float | None = None,
        init_attitude_sigma_deg: float = 5.0,
        init_bias_sigma_deg_s: float = 1.0,
        gate_probability: float = 0.9999,
        gate_sigma: float | None = None,
        realign_after: int = 10,
        max_delay_s: float = 0.3,
        gravity_sigma_rad: float = 0.03,
        gravity_acc_tol: float = 0.03,
        gravity_rate_tol: float = 0.02,
        gravity_max_dev: float = 0.5,
        g: float = G0,
        ukf_alpha: float = 0.5,
        ukf_beta: float = 2.0,
        ukf_kappa: float = 0.0,
        history_every: int = 0,
    ) -> None:
        if imu is None:
            imu = DEFAULT_IMU
        elif isinstance(imu, str):
            imu = ImuNoise.preset(imu)
        elif not isinstance(imu, ImuNoise):
            raise PolnavError(f"imu must be an ImuNoise or a preset name, got {imu!r}")
        if gyro_noise is not None or gyro_bias_walk is not None:
            imu = ImuNoise(
                gyro_noise=imu.gyro_noise if gyro_noise is None else float(gyro_noise),
                gyro_bias_walk=imu.gyro_bias_walk if gyro_bias_walk is None else float(gyro_bias_walk),
                acc_noise=imu.acc_noise,
                source="user",
            )
        self.imu = imu
        if kind == "ekf":
            self._be = ErrorStateEKF(imu)
        elif kind == "ukf":
            self._be = UsqueUKF(imu, alpha=ukf_alpha, beta=ukf_beta, kappa=ukf_kappa)
        else:
            raise PolnavError(f"kind must be 'ekf' or 'ukf', got {kind!r}")
        self.kind = kind
        for name, v in (
            ("init_attitude_sigma_deg", init_attitude_sigma_deg),
            ("init_bias_sigma_deg_s", init_bias_sigma_deg_s),
            ("gravity_sigma_rad", gravity_sigma_rad),
            ("gravity_acc_tol", gravity_acc_tol),
            ("gravity_rate_tol", gravity_rate_tol),
            ("gravity_max_dev", gravity_max_dev),
            ("g", g),
        ):
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise PolnavError(f"{name} must be a finite number > 0, got {v!r}")
        if not 0 <= max_delay_s < 10:
            raise PolnavError(f"max_delay_s must be in [0, 10) s, got {max_delay_s}")
        self.init_attitude_sigma = float(init_attitude_sigma_deg) * DEG
        self.init_bias_sigma = float(init_bias_sigma_deg_s) * DEG
        if gate_sigma is not None:
            if not gate_sigma > 0:
                raise PolnavError(f"gate_sigma must be > 0, got {gate_sigma}")
            p = math.erf(float(gate_sigma) / math.sqrt(2.0))
        else:
            p = float(gate_probability)
        if not 0 < p < 1:
            raise PolnavError(f"gate_probability must be in (0, 1), got {gate_probability}")
        self.gate_probability = p
        self._gate = {d: float(chi2.ppf(p, d)) for d in (1, 2, 3)}
        self.realign_after = int(realign_after)
        self.max_delay_s = float(max_delay_s)
        #: an observation stamped up to this far ahead of the gyro is fused after holding the
        #: latest rate up to its time; further ahead it is rejected (``from_future``)
        self.max_ahead_s = 0.1
        self.gravity_sigma = float(gravity_sigma_rad)
        self.gravity_acc_tol = float(gravity_acc_tol)
        self.gravity_rate_tol = float(gravity_rate_tol)
        self.gravity_max_dev = float(gravity_max_dev)
        self.g = float(g)
        self.history_every = int(history_every)
        self.history = FilterHistory()
        self._health: dict = {}
        self._reset_runtime()

    # ------------------------------------------------------------------------------------------
    def _reset_runtime(self) -> None:
        self.initialized = False
        self._t: float | None = None
        self._last_gyro = np.zeros(3)
        self._t_pre: float | None = None
        self._events: deque = deque()
        self._replaying = False
        self._n_predict = 0
        self._consecutive = dict.fromkeys(_REALIGN_KINDS, 0)
        self._pending: dict = {}  # kind -> (t, model) for the initialization from observations
        self._last_down: tuple[float, np.ndarray] | None = None  # (t, body down) from gravity
        h = self._health
        h.clear()
        h.update(
            initialized=False,
            init_source="",
            predicts=0,
            predict_before_init=0,
            time_not_increasing=0,
            too_old=0,
            from_future=0,
            delayed=0,
            realignments=0,
            gravity_skipped=0,
        )
        for k in ("sun", "heading", "roll_pitch", "gravity", "mag"):
            h[f"{k}_accepted"] = 0
            h[f"{k}_rejected"] = 0
            h[f"{k}_test_ratio"] = math.nan

    # -- attributes -----------------------------------------------------------------------------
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
    def P(self) -> np.ndarray:
        """6x6 covariance of ``[dtheta (rad, body frame), dbias (rad/s)]``."""
        return np.array(self._be.P)

    @property
    def t(self) -> float | None:
        """Time of the state (s), ``None`` before the first propagation."""
        return self._t

    @property
    def health(self) -> dict:
        """Counters and last test ratios (a copy): ``initialized``, ``init_source``, ``predicts``,
        ``predict_before_init``, ``time_not_increasing``, ``too_old``, ``from_future``, ``delayed``
        (fused late),
        ``realignments``, ``gravity_skipped``, and per kind ``<kind>_accepted``,
        ``<kind>_rejected``, ``<kind>_test_ratio``."""
        return dict(self._health)

    # -- initialization ---------------------------------------------------------------------------
    def initialize(self, q_nb=None, t: float | None = None, *, gyro_bias=None, attitude_sigma_deg: float | None = None) -> None:
        """Start from ``q_nb`` (scalar-first, body to NED) at time ``t`` (``None``: the next gyro
        sample's time), or with ``q_nb=None`` wait for the first gravity and sun observations
        (TRIAD). Clears the health counters and the delay buffer."""
        t_pre, gyro = self._t_pre, self._last_gyro
        self._reset_runtime()
        self._t_pre, self._last_gyro = t_pre, gyro
        if q_nb is None:
            return
        q = np.asarray(q_nb, dtype=np.float64)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or not 0.5 < np.linalg.norm(q) < 2:
            raise PolnavError(f"q_nb must be a finite unit quaternion [w, x, y, z], got {q.tolist()}")
        b = np.zeros(3) if gyro_bias is None else _vec3(gyro_bias, "gyro_bias")
        s = self.init_attitude_sigma if attitude_sigma_deg is None else float(attitude_sigma_deg) * DEG
        self._start(q, b, s, None if t is None else _time(t), "given")

    def _start(self, q, b, att_sigma: float, t: float | None, source: str) -> None:
        P = np.diag([att_sigma**2] * 3 + [self.init_bias_sigma**2] * 3)
        self._be.reset(q, b, P)
        self.initialized = True
        self._health["initialized"] = True
        self._health["init_source"] = source
        if t is None:
            t = self._t_pre
        elif self._t_pre is not None:
            t = max(t, self._t_pre)
        self._t = t
        self._events.clear()
        if t is not None:
            self._push_event(t, None)

    def _try_init(self, kind: str, model, t: float) -> bool:
        """Store ``model`` for the initialization; start when a primary (gravity / roll-pitch) and a
        secondary (sun / heading / mag) are at hand within 1 s."""
        self._pending[kind] = (t, model)
        prim = [k for k in ("gravity", "roll_pitch") if k in self._pending]
        sec = [k for k in ("sun", "mag", "heading") if k in self._pending]
        if not prim or not sec:
            return False
        tp, mp = self._pending[prim[0]]
        ts, ms = self._pending[sec[0]]
        if abs(tp - ts) > 1.0:
            return False
        if prim[0] == "gravity":
            roll, pitch = None, None
            down_b = mp.m
        else:
            roll, pitch = float(mp.z[0]), float(mp.z[1])
            down_b = rotate_inverse_s(tuple(from_euler_zyx(roll, pitch, 0.0)), DOWN_NED)
        try:
            if sec[0] == "heading":
                if roll is None:
                    # body down = R_nb.T [0, 0, 1] = [-sin p, sin r cos p, cos r cos p]
                    pitch = math.asin(max(-1.0, min(1.0, -float(down_b[0]))))
                    roll = math.atan2(float(down_b[1]), float(down_b[2]))
                q = from_euler_zyx(roll, pitch, float(ms.z[0]))
            else:
                q = triad(down_b, DOWN_NED, ms.m, ms.r)
        except PolnavError:
            return False
        sig = self.init_attitude_sigma
        self._start(q, np.zeros(3), sig, max(tp, ts), f"{prim[0]}+{sec[0]}")
        self._pending.clear()
        return True

    # -- propagation ----------------------------------------------------------------------------
    def predict(self, gyro_rad_s, t: float) -> None:
        """Propagate to time ``t`` (s) with the body rate ``gyro_rad_s`` (rad/s, FRD) measured at
        ``t``; the sample is held over ``(t_previous, t]``. Before initialization the sample is
        kept and counted; a time that does not increase is ignored and counted."""
        w = _vec3(gyro_rad_s, "gyro_rad_s")
        t = _time(t)
        h = self._health
        if not self.initialized:
            self._last_gyro = w
            self._t_pre = t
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
            self.history.record_state(t, be.q, be.b, be.P)

    def _propagate(self, w: np.ndarray, t: float) -> None:
        self._be.predict(w, t - self._t)
        self._t = t
        self._last_gyro = w
        self._push_event(t, ("gyro", w))

    def _push_event(self, t: float, ev) -> None:
        """Remember the state after ``ev`` at time ``t`` (for delayed observations)."""
        evs = self._events
        evs.append((t, ev, self._be.get_state(), self._last_gyro))
        horizon = t - self.max_delay_s - 1e-9
        while len(evs) > 1 and evs[1][0] <= horizon:
            evs.popleft()

    # -- updates --------------------------------------------------------------------------------
    def update_sun(self, sun_body, sun_ned, cov_body, t: float | None = None) -> bool:
        """Fuse a sun direction measured in body (FRD) against the ephemeris sun in NED.
        ``cov_body``: 3x3 covariance of the measured unit vector (rad^2 in its tangent plane; full
        or rank 2). ``t``: measurement time (``None``: now). Returns whether it was accepted."""
        m = VectorModel(_vec3(sun_body, "sun_body"), _vec3(sun_ned, "sun_ned"), cov_body, name="sun")
        return self._fuse("sun", m, t)

    def update_mag(self, mag_body, mag_ned, cov_body, t: float | None = None) -> bool:
        """Fuse a magnetometer reading (body) against the field in NED (any units, same in both);
        ``cov_body`` (3x3) is in those units squared. Only the direction is used."""
        mb = _vec3(mag_body, "mag_body")
        n = float(np.linalg.norm(mb))
        if n == 0:
            raise PolnavError("mag_body must not be the zero vector")
        C = np.asarray(cov_body, dtype=np.float64) / (n * n)
        m = VectorModel(mb, _vec3(mag_ned, "mag_ned"), C, name="mag")
        return self._fuse("mag", m, t)

    def update_heading(self, heading_rad: float, sigma_rad: float, t: float | None = None) -> bool:
        """Fuse a heading (ZYX yaw, from north toward east, radians) of standard deviation
        ``sigma_rad``; the residual is wrapped."""
        return self._fuse("heading", heading_model(heading_rad, sigma_rad), t)

    def update_roll_pitch(self, roll_rad: float, pitch_rad: float, cov, t: float | None = None) -> bool:
        """Fuse roll and pitch (ZYX, radians; e.g. from the horizon) with their 2x2 covariance."""
        return self._fuse("roll_pitch", roll_pitch_model(roll_rad, pitch_rad, cov), t)

    def update_gravity(self, acc_m_s2, t: float | None = None, sigma_rad: float | None = None) -> bool:
        """Fuse the accelerometer's gravity direction (body specific force, m/s^2) with the
        adaptive noise of the module docstring (``sigma_rad``: its base, default
        ``gravity_sigma_rad``). Samples far from 1 g are skipped (counted, returns False)."""
        a = _vec3(acc_m_s2, "acc_m_s2")
        n = float(np.linalg.norm(a))
        dev = abs(n - self.g) / self.g
        if n == 0 or dev > self.gravity_max_dev:
            self._health["gravity_skipped"] += 1
            return False
        # the measured rate (not bias-corrected: the noise of a sample must not depend on
        # when a late observation is fused)
        w = self._last_gyro
        rate = math.sqrt(float(w[0]) ** 2 + float(w[1]) ** 2 + float(w[2]) ** 2)
        base = self.gravity_sigma if sigma_rad is None else float(sigma_rad)
        if not (math.isfinite(base) and base > 0):
            raise PolnavError(f"gravity sigma_rad must be a finite number > 0, got {sigma_rad!r}")
        s = base * math.sqrt(1.0 + (dev / self.gravity_acc_tol) ** 2 + (rate / self.gravity_rate_tol) ** 2)
        m = gravity_model(a, s)
        tt = self._t if t is None else _time(t)
        if tt is not None:
            self._last_down = (tt, m.m)
        return self._fuse("gravity", m, t)

    def update(self, obs: Observation) -> bool:
        """Fuse an :class:`~polnav.filter.observation.Observation` at its own time ``obs.t``."""
        if not isinstance(obs, Observation):
            raise PolnavError(f"update() takes an Observation, got {type(obs).__name__}")
        k = obs.kind
        if k == "sun":
            return self.update_sun(obs.z, obs.ref, obs.cov, obs.t)
        if k == "heading":
            return self.update_heading(float(obs.z[0]), math.sqrt(float(obs.cov[0, 0])), obs.t)
        if k == "roll_pitch":
            return self.update_roll_pitch(float(obs.z[0]), float(obs.z[1]), obs.cov, obs.t)
        if k == "gravity":
            lam = float(np.max(np.linalg.eigvalsh(obs.cov)))
            sig = math.sqrt(lam) / self.g if lam > 0 else None
            return self.update_gravity(obs.z, obs.t, sigma_rad=sig)
        return self.update_mag(obs.z, obs.ref, obs.cov, obs.t)

    def _fuse(self, kind: str, model, t) -> bool:
        if not self.initialized:
            tt = _time(t) if t is not None else (self._t_pre if self._t_pre is not None else 0.0)
            return self._try_init(kind, model, tt)
        if t is None or self._t is None:
            return self._fuse_now(kind, model)
        t = _time(t)
        now = self._t
        if t > now + 1e-9:
            if t > now + self.max_ahead_s:
                self._health["from_future"] += 1
                self._health[f"{kind}_rejected"] += 1
                return False
            # slightly ahead of the gyro: hold the latest rate up to the measurement time
            self._propagate(self._last_gyro, t)
            return self._fuse_now(kind, model)
        if t >= now - 1e-9:
            return self._fuse_now(kind, model)
        if t < now - self.max_delay_s - 1e-9 or not self._events or self._events[0][0] > t + 1e-9:
            self._health["too_old"] += 1
            self._health[f"{kind}_rejected"] += 1
            return False
        return self._fuse_delayed(kind, model, t)

    def _fuse_delayed(self, kind: str, model, t: float) -> bool:
        evs = self._events
        i = len(evs) - 1
        while i > 0 and evs[i][0] > t + 1e-9:
            i -= 1
        later = [evs.pop() for _ in range(len(evs) - 1 - i)][::-1]
        t0, _, state, gyro = evs[-1]
        self._be.set_state(state)
        self._t = t0
        # the gyro sample that covers (t0, t1] is the next one
        nxt = next((e[1][1] for e in later if e[1] is not None and e[1][0] == "gyro"), gyro)
        self._last_gyro = nxt
        if t > t0 + 1e-9:
            self._propagate(nxt, t)
        self._health["delayed"] += 1
        accepted = self._fuse_now(kind, model)
        self._replaying = True
        try:
            for te, ev, _, _ in later:
                if ev is None:
                    continue
                if ev[0] == "gyro":
                    if te > self._t + 1e-12:
                        self._propagate(ev[1], te)
                else:
                    self._fuse_now(ev[1], ev[2], replay=True)
        finally:
            self._replaying = False
        return accepted

    def _fuse_now(self, kind: str, model, replay: bool = False) -> bool:
        be = self._be
        nis, y, S = be.update(model)
        ratio = nis / self._gate[model.dim]
        accepted = bool(ratio <= 1.0) and math.isfinite(nis)
        if not accepted:
            be.restore()
        self._push_event(self._t, ("obs", kind, model))
        if replay or self._replaying:
            return accepted
        h = self._health
        h[f"{kind}_test_ratio"] = ratio
        h[f"{kind}_accepted" if accepted else f"{kind}_rejected"] += 1
        if self.history_every > 0:
            self.history.record_innovation(self._t, kind, y, S, nis, ratio, accepted)
        if kind in self._consecutive:
            if accepted:
                self._consecutive[kind] = 0
            else:
                self._consecutive[kind] += 1
                if self.realign_after > 0 and self._consecutive[kind] >= self.realign_after:
                    self._realign(kind, model)
                    self._consecutive[kind] = 0
        return accepted

    def _realign(self, kind: str, model) -> None:
        be = self._be
        q = be.q
        if isinstance(model, EulerModel):  # heading: keep roll and pitch
            roll, pitch, _ = euler_zyx_s(q)
            qn = from_euler_zyx(roll, pitch, float(model.z[0]))
        else:
            if self._last_down is not None and self._t is not None and abs(self._t - self._last_down[0]) < 1.0:
                down_b = self._last_down[1]
            else:
                down_b = np.array(rotate_inverse_s(q, DOWN_NED))
            try:
                qn = triad(down_b, DOWN_NED, model.m, model.r)
            except PolnavError:
                return
        P = np.array(be.P, copy=True)
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        P[0, 0] = P[1, 1] = P[2, 2] = self.init_attitude_sigma**2
        be.reset(normalize_s(tuple(float(v) for v in qn)), be.b, P)
        self._health["realignments"] += 1
        self._events.clear()
        self._push_event(self._t, None)


def _rotated_block_mean(t: np.ndarray, gyro: np.ndarray, acc: np.ndarray, k: int) -> np.ndarray:
    """The mean of the ``k`` accelerometer samples up to each one, each turned into the body frame
    of the last by the gyro's rotation since it (a boxcar anti-alias against vibration without
    the lag of a plain average: like EKF2's delta velocities rotated into one frame).
    First order in the rotation over the block: ``a_i -> a_i - (Theta_e - Theta_i) x a_i`` with
    ``Theta`` the integrated gyro, summed by cumulative sums."""
    n = t.size
    dt = np.diff(t, prepend=t[0])
    theta = np.cumsum(np.concatenate([np.zeros((1, 3)), gyro[:-1] * dt[1:, None]]), axis=0)
    zero = np.zeros((1, 3))
    c_a = np.concatenate([zero, np.cumsum(acc, axis=0)])
    c_ta = np.concatenate([zero, np.cumsum(np.cross(theta, acc), axis=0)])
    hi = np.arange(1, n + 1)
    lo = np.maximum(hi - k, 0)
    sum_a, sum_ta = c_a[hi] - c_a[lo], c_ta[hi] - c_ta[lo]
    return (sum_a - np.cross(theta, sum_a) + sum_ta) / (hi - lo)[:, None]


def run_filter(
    t_imu,
    gyro_rad_s,
    acc_m_s2=None,
    observations=(),
    *,
    kind: str = "ekf",
    q_nb0=None,
    record_every: int = 1,
    gravity_rate_hz: float = 50.0,
    **filter_kwargs,
) -> FilterHistory:
    """Run an :class:`AttitudeFilter` over logged or simulated data.

    ``t_imu`` (N,) seconds, increasing; ``gyro_rad_s`` (N, 3) body rates; ``acc_m_s2`` (N, 3)
    specific force or ``None``: the mean of every block of k samples, turned into the body frame
    of its last sample (:func:`_rotated_block_mean`), becomes a gravity update there, k chosen
    for about ``gravity_rate_hz`` (the average keeps airframe vibration from aliasing into the
    gravity direction); ``observations``: :class:`Observation` s, each fused when the IMU time
    reaches its ``t_arrival`` (at its own ``t``, so latency is simulated). ``q_nb0``: the initial
    attitude, or ``None`` to initialize from the first gravity and sun observations. Returns the
    :class:`FilterHistory` (a state row every ``record_every`` IMU samples, every innovation, and
    the final ``health``)."""
    t_imu = np.asarray(t_imu, dtype=np.float64)
    gyro = np.asarray(gyro_rad_s, dtype=np.float64)
    if t_imu.ndim != 1 or t_imu.size == 0:
        raise PolnavError(f"t_imu must be a non-empty 1-D array, got shape {t_imu.shape}")
    n = t_imu.size
    if gyro.shape != (n, 3):
        raise PolnavError(f"gyro_rad_s must have shape ({n}, 3), got {gyro.shape}")
    if not (np.all(np.isfinite(t_imu)) and np.all(np.isfinite(gyro))):
        raise PolnavError("t_imu and gyro_rad_s must be finite")
    acc = None
    k_acc = 1
    if acc_m_s2 is not None:
        acc = np.asarray(acc_m_s2, dtype=np.float64)
        if acc.shape != (n, 3) or not np.all(np.isfinite(acc)):
            raise PolnavError(f"acc_m_s2 must be a finite ({n}, 3) array, got shape {acc.shape}")
        if n > 1:
            rate = 1.0 / float(np.median(np.diff(t_imu)))
            k_acc = max(1, round(rate / float(gravity_rate_hz)))
        acc = _rotated_block_mean(t_imu, gyro, acc, k_acc)
    obs = sorted(observations, key=lambda o: o.t_arrival)
    for o in obs:
        if not isinstance(o, Observation):
            raise PolnavError(f"observations must be Observation objects, got {type(o).__name__}")
    if not int(record_every) >= 1:
        raise PolnavError(f"record_every must be >= 1, got {record_every}")
    f = AttitudeFilter(kind, history_every=int(record_every), **filter_kwargs)
    if q_nb0 is not None:
        f.initialize(q_nb0, t=float(t_imu[0]))
    j = 0
    n_obs = len(obs)
    for i in range(n):
        ti = float(t_imu[i])
        f.predict(gyro[i], ti)
        if acc is not None and (i + 1) % k_acc == 0:
            f.update_gravity(acc[i], ti)
        while j < n_obs and obs[j].t_arrival <= ti:
            f.update(obs[j])
            j += 1
    f.history.health = f.health
    return f.history
