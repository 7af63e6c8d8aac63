"""The attitude filter: gyro propagation, sun / heading / roll-pitch / gravity (and magnetometer)
updates, innovation gating, realignment, delayed observations and a history.

Frames (CONVENTIONS.md): ``q_nb`` is scalar-first Hamilton and rotates body (FRD) vectors to NED;
Euler angles are ZYX (yaw from north toward east); gyro rates are body rad/s; accelerometer
readings are the body specific force in m/s^2 (level and at rest: ``[0, 0, -g]``). Times are
seconds on the IMU clock.

Two backends share the process noise (:mod:`polnav.filter.imu_noise`) and the measurement models
(:mod:`polnav.filter.models`): ``kind="ekf"``, a multiplicative error-state EKF on filterpy's
``KalmanFilter`` (:mod:`polnav.filter.ekf` says why not its ``ExtendedKalmanFilter``), and
``kind="ukf"``, an USQUE-style unscented filter on filterpy's ``UnscentedKalmanFilter``
(:mod:`polnav.filter.ukf`). Both use the right (body-frame) error ``q = q_hat (x) Exp(dtheta)``,
with the error state ``[dtheta, dbias, dC]`` and its 15x15 covariance ``P``: ``C`` is the gyro
correction, the body rate being ``(I + C) (omega_measured - bias)``, which takes out the gyro's
sensitivity error (scale factor and cross-axis, :attr:`AttitudeFilter.gyro_sensitivity`); with
``estimate_gyro_sensitivity=False`` (or an IMU whose sensitivity sigma is 0) the state is
``[dtheta, dbias]`` (6x6) and the sensitivity error is process noise instead
(:mod:`polnav.filter.imu_noise`).

Behaviour (all counted in :attr:`AttitudeFilter.health`):

- **Gating**: every update computes ``nis = y.T S^-1 y`` and the test ratio
  ``nis / chi2.ppf(gate_probability, dof)`` (``gate_sigma`` instead: the threshold of a
  ``gate_sigma``-sigma scalar gate carried to ``dof`` degrees of freedom through its
  probability); a ratio above 1 rejects the update and leaves the state untouched.
- **Realignment**: after ``realign_after`` consecutive rejected sun (or heading, roll/pitch or
  magnetometer) observations the attitude is reset from the observation (sun/mag: TRIAD with the
  latest gravity direction, or the current estimate's, as primary; heading: the yaw, keeping roll
  and pitch; roll/pitch: those, keeping the yaw) and the attitude block of ``P`` reset to
  ``init_attitude_sigma_deg`` (cross terms cleared), once the last two rejected observations ask
  for the same correction (within ``REALIGN_AGREE_DEG``; a corrupted one is not taken as the new
  attitude). So a start from a corrupted first fix, or a tilt the turns pulled away, is undone
  by the observations that keep disagreeing with it.
- **Adaptive gravity noise**: the accelerometer direction's standard deviation is
  ``gravity_sigma_rad * sqrt(1 + (dev / gravity_acc_tol)^2 + (rate / gravity_rate_tol)^2)`` with
  ``dev = | |a| - g | / g`` and ``rate`` the latest measured turn rate (rad/s); beyond
  ``dev > gravity_max_dev`` the sample is skipped. The defaults make the two terms the tilt
  that a manoeuvre gives the specific force: a non-gravitational acceleration ``dev g`` tilts it
  by up to ``dev`` rad (``gravity_acc_tol = gravity_sigma_rad``), and a coordinated turn at
  ``rate`` and airspeed ``V`` by ``atan(V rate / g)`` (``gravity_rate_tol = gravity_sigma_rad g / V``,
  0.02 rad/s for ``V`` = 15 m/s, a small UAV). Between manoeuvres the gravity direction holds
  roll and pitch; during them the gyro does. This is ``gravity_mode="block"``: every
  accelerometer sample (block mean) given to :meth:`AttitudeFilter.update_gravity` is an update.
- **Averaged gravity** (``gravity_mode="inertial"``, the default, VQF-style): the samples are instead averaged
  over ``gravity_tau_s`` in a quasi-inertial frame, so that zero-mean linear accelerations (a
  hand-held or vibrating body, the centripetal acceleration of an IMU off the rotation axis)
  cancel, and the average's direction is fused every ``gravity_fuse_every_s`` (``tau/3``).
  The average is kept in the *current body frame, turned by the gyro only*: with
  ``dR_k = Exp((omega_k - b_hat) dt_k)`` the body rotation of a propagation step and ``a_k`` the
  samples (body specific force), ``abar <- dR_k.T abar`` at every step and, at a sample,
  ``W <- c W + (1 - c)``, ``abar <- abar + (1 - c)/W (a_k - abar)`` with ``c = exp(-dt/tau)``
  (an exponential average normalized by its weight ``W``, so it starts as a plain mean); the
  turns are applied lazily, the product of the steps' ``dR_k`` since the last sample at the next
  one (the same average; the predict only multiplies a quaternion). So
  ``abar(t) = sum_k w_k R_bt_bk a_k`` with ``R_bt_bk`` the gyro-integrated rotation from the
  body at ``t_k`` to the body at ``t``. In NED with the filter's attitude,
  ``a_ned_avg = R_hat(t) abar(t) = sum_k w_k R_hat(t) R_bt_bk a_k``: this is the average of the
  samples expressed in NED with the attitudes ``R_hat(t) R_bt_bk`` -- the *current* estimate carried
  back by the gyro -- i.e. the NED average formed with the past estimates and then corrected by
  every state correction made since (which VQF does by rotating its filter state). Nothing stored
  depends on past attitude estimates, so corrections, realignments and replays need no fix-up.
  The measurement is the tilt of ``a_ned_avg`` from the vertical: with ``R = R_hat Exp(dtheta)``,
  ``R_hat.T down_ned ~ Exp(dtheta) (-abar/|abar|)``, whose world-frame form is the tilt of
  ``-a_ned_avg`` from down equal to the horizontal part of ``R_hat dtheta`` (2 DOF, ``H`` maps the
  body error to the world error ``R_hat dtheta``); in body coordinates it is the ordinary gravity
  direction model (:func:`~polnav.filter.models.gravity_model`) on ``-abar`` (the same residual,
  ``H = T.T`` in the tangent basis of ``abar``, rotated by ``R_hat.T``). Its variance (rad^2, per
  tangent axis)::

      sigma^2 = gravity_avg_sigma_rad^2 + (s2 T_c/(T_c + tau) + v2)/g^2 + dev^2
                + tau^2 sigma_b^2 + turn^2

  - ``s2``: the linear acceleration the average still holds, from the exponentially weighted
    (``tau``) spread ``|f - abar|^2`` of a fast average ``f`` (time constant 0.1 s, also kept
    gyro-turned) about ``abar``: an exponentially correlated acceleration of variance ``s2`` and
    correlation time ``T_c = gravity_acc_corr_s`` leaves ``s2 T_c/(T_c + tau)`` in the average;
  - ``v2``: the faster (white: vibration, sensor noise) part, the weighted ``|a_k - f|^2`` times
    ``dt/(2 tau)`` (the variance of an exponential average of white samples ``dt`` apart);
  - ``dev = ||abar| - g|/g``: a sustained acceleration;
  - ``sigma_b``: the largest gyro-bias standard deviation across ``abar`` (of ``T.T P_bb T``; a
    bias error ``db`` turns a sample of age ``s`` by ``db s``, the weighted mean age is ``tau``;
    a bias along ``abar`` does not tilt it);
  - ``turn = atan(V |wbar| / g) / sqrt(1 + (|wbar| tau)^2)``: the coordinated-turn tilt of the
    block mode (``V = gravity_sigma_rad g / gravity_rate_tol``) at the *average* body rate
    ``wbar`` (bias-corrected, averaged like ``abar`` in the gyro-turned frame, with the mean
    rate between accelerometer samples, ``Log(prod dR_k) / dt``, as the sample: it cancels for
    an oscillating hand-held motion and persists for a sustained turn), shrunk by the turning of
    the centripetal force over the average (an exponential average of a vector turning at ``w``
    is ``1/(1 + i w tau)`` of it).

  Successive averages share most of their samples (correlation ``rho = exp(-dt_fuse/tau)``
  between fusions), so ``R = sigma^2 (1 + rho)/(1 - rho)``: the information per unit time of the
  sequence treated as independent is then that of the correlated one. Samples are accumulated
  whatever their magnitude; a fusion is skipped (``gravity_skipped``) when ``dev >
  gravity_max_dev``. Limits: a linear acceleration constant in body while the body spins at ``w``
  (IMU off the axis) is only reduced to ``1/|1 + i w tau|`` of its tilt; a sustained acceleration
  slower than ``tau`` (a long turn's onset, a speed-up) is not averaged out at all. The event
  snapshot holds the average too, so late observations replay it exactly; a late accelerometer
  sample is inserted at its own time likewise.
- **Centripetal compensation** (``update_gravity(..., airspeed_m_s=V)``, ``run_filter(...,
  airspeed_m_s=)``; fixed-wing autopilots do this with the airspeed or GNSS speed, e.g.
  ArduPilot's DCM): flying at ``V`` along body x, the non-gravitational specific force is
  ``c = omega x (V e_x) = V [0, w_z, -w_y]`` (body); it is subtracted from the sample
  (block mode: from the block mean; inertial mode: from every sample before it is averaged),
  and the coordinated-turn term of the noise is replaced by what an airspeed error
  ``dV = gravity_airspeed_sigma_m_s`` (2 m/s: gusts, angle of attack, pitot error) and the rate
  error across x leave: ``turn^2 = atan(dV |omega| / g)^2 + (V / g)^2 sigma_w^2`` (block mode;
  inertial: ``atan(dV_avg |wbar| / g) / sqrt(1 + (|wbar| tau)^2)`` and the averaged ``V``).
  ``omega`` is the measured rate of the sample's own time (default; ``sigma_w^2`` = the largest
  bias variance across x plus the bias estimate's ``b_y^2 + b_z^2``) or, with
  ``gravity_airspeed_bias_corrected=True``, ``omega_meas - b_hat`` (``sigma_w^2`` = the bias
  variance). The corrected form is not the default: the measurement then depends on the bias
  state, which the measurement models have no Jacobian for (their bias columns are zero), so
  ``b_hat``'s error is fed back as an unmodelled, state-correlated tilt; in the simulated-flight
  Monte Carlo it did worse than the measured rate (whose own error, the true bias across x
  times ``V / g``, is a constant tilt of up to 0.76 deg for a 0.5 deg/s bias at 15 m/s). Measured
  (16 simulated 15 s flights, EKF): the compensation pays in the block mode (a perfect IMU's
  heading RMSE 0.49 -> 0.16 deg, the ICM-42688-P flight's 0.92 -> 0.69 deg), not in the inertial
  mode (about equal, worse with a 3 mg offset), whose average is fused weakly in turns either
  way. The proper form is the corrected rate with the bias Jacobian of the compensation,
  ``d(a - c)/d(db) = [V e_x]x``, in ``H`` (the gravity direction then observes the bias, and
  its error is no longer fed back unmodelled): not done (the backends' measurement models are
  attitude-only). The events store the raw sample and ``V``
  (``("gacc", a, V, base)`` in block mode, ``("acc", a, V)`` inertial) and a replay rebuilds
  the compensation and its noise from the replayed state, so delayed fusion stays exact.
- **Timestamp uncertainty** (``obs_time_sigma_s``, default 1 ms): a camera observation (sun,
  heading, roll/pitch) stamped ``dt`` off the IMU clock sees the attitude the body had ``dt``
  later, turned by the body rotation ``w dt``; at its fusion its covariance gets that
  rotation's variance, ``R + s^2 (H w)(H w).T`` with ``H`` the model's attitude Jacobian and
  ``w`` the corrected rate of the propagation step that ends at the observation's time (so a
  late observation replays exactly). It matters in fast turns only: 1 ms at BROAD's 25 rad/s
  is 1.4 deg, ten times its sun fixes' noise; at a UAV's 40 deg/s it is 0.04 deg. Gravity and
  magnetometer samples share the IMU's clock.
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
from dataclasses import replace

import numpy as np
from scipy.stats import chi2

from polnav.errors import PolnavError
from polnav.filter.backend import corrected_rate_s, sensitivity_of
from polnav.filter.ekf import ErrorStateEKF
from polnav.filter.history import FilterHistory
from polnav.filter.imu_noise import DEFAULT_IMU, G0, ImuNoise
from polnav.filter.models import (
    DOWN_NED,
    EulerModel,
    VectorModel,
    as_vec3,
    gravity_model,
    heading_model,
    roll_pitch_model,
    tangent_basis,
    wrap_angle,
)
from polnav.observations import Observation
from polnav.filter.quaternion import (
    angle_s,
    conjugate_s,
    euler_zyx_s,
    exp_s,
    from_euler_zyx,
    from_matrix,
    inverse_matrix_s,
    log_s,
    matvec_s,
    mul_s,
    normalize_s,
    rotate_inverse_s,
)
from polnav.filter.ukf import UsqueUKF

__all__ = ["AttitudeFilter", "run_filter", "triad"]

DEG = math.pi / 180.0
_Q_ID = (1.0, 0.0, 0.0, 0.0)
#: the time constant (s) of the fast average whose spread about the slow one is the linear
#: acceleration of the inertial gravity mode (faster sample-to-sample noise is treated as white)
_GAV_FAST_S = 0.1
_REALIGN_KINDS = ("sun", "heading", "roll_pitch", "mag")
#: the camera's observations, whose timestamps are uncertain against the IMU clock
_CAMERA_KINDS = frozenset(("sun", "heading", "roll_pitch"))
#: two successive rejected observations agree on a realignment when the corrections they ask
#: for differ by at most this (deg): far above a compass' noise, far below a corrupted fix
REALIGN_AGREE_DEG = 3.0
#: the health keys of each observation kind: (test ratio, accepted, rejected)
_KEYS = {k: (f"{k}_test_ratio", f"{k}_accepted", f"{k}_rejected") for k in ("sun", "heading", "roll_pitch", "gravity", "mag")}


def _vec3(v, name: str) -> np.ndarray:
    a = as_vec3(v, name)
    x, y, z = a.tolist()
    # x - x is 0.0 for a finite x and NaN for an infinite or NaN one
    if (x - x) + (y - y) + (z - z) != 0.0:
        raise PolnavError(f"{name} must be finite, got {a.tolist()}")
    return a


def _time(t, name: str = "t") -> float:
    if type(t) is float:
        if t - t != 0.0:
            raise PolnavError(f"{name} must be finite, got {t}")
        return t
    return _time_slow(t, name)


def _time_slow(t, name: str) -> float:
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
    - ``estimate_gyro_sensitivity`` (True): estimate the gyro's scale-factor and cross-axis
      error (9 states, initial sigma the IMU's ``gyro_scale_sigma`` per element) rather than
      cover it with process noise; False: the 6-state filter (its EKF step 5 % faster, its
      UKF step 10 %).
    - ``gate_probability`` (0.9999) or ``gate_sigma``: the innovation gate (module docstring).
    - ``realign_after`` (10, at least 2 to realign): consecutive rejected sun / heading /
      roll-pitch / mag observations before a realignment, which the last two must agree on
      (0: never).
    - ``max_delay_s`` (0.3): how far in the past an observation may be stamped.
    - ``obs_time_sigma_s`` (0.001): the standard deviation of a camera observation's timestamp
      against the IMU clock (module docstring); 0 for hardware-synchronized sensors.
    - ``gravity_sigma_rad`` (0.03), ``gravity_acc_tol`` (0.03), ``gravity_rate_tol`` (0.02 rad/s),
      ``gravity_max_dev`` (0.5), ``g`` (9.80665): the adaptive gravity update.
    - ``gravity_mode`` (``"inertial"``): ``"block"`` fuses every accelerometer sample given to
      :meth:`update_gravity`; ``"inertial"`` averages them in the gyro-turned body frame and fuses
      the average (module docstring), with ``gravity_tau_s`` (1), ``gravity_fuse_every_s``
      (``None``: ``tau/3``), ``gravity_avg_sigma_rad`` (0.005, the floor), ``gravity_acc_corr_s``
      (0.5, the correlation time of the linear acceleration). ``health["gravity_samples"]``
      counts the samples averaged, ``gravity_accepted`` / ``_rejected`` the fusions.
    - ``gravity_airspeed_sigma_m_s`` (2), ``gravity_airspeed_bias_corrected`` (False): the
      centripetal compensation with an airspeed (module docstring, :meth:`update_gravity`).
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
        estimate_gyro_sensitivity: bool = True,
        gate_probability: float = 0.9999,
        gate_sigma: float | None = None,
        realign_after: int = 10,
        max_delay_s: float = 0.3,
        obs_time_sigma_s: float = 0.001,
        gravity_sigma_rad: float = 0.03,
        gravity_acc_tol: float = 0.03,
        gravity_rate_tol: float = 0.02,
        gravity_max_dev: float = 0.5,
        gravity_mode: str = "inertial",
        gravity_tau_s: float = 1.0,
        gravity_fuse_every_s: float | None = None,
        gravity_avg_sigma_rad: float = 0.005,
        gravity_acc_corr_s: float = 0.5,
        gravity_airspeed_sigma_m_s: float = 2.0,
        gravity_airspeed_bias_corrected: bool = False,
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
            imu = replace(
                imu,
                gyro_noise=imu.gyro_noise if gyro_noise is None else float(gyro_noise),
                gyro_bias_walk=imu.gyro_bias_walk if gyro_bias_walk is None else float(gyro_bias_walk),
                source=f"user, over {imu.source}",
            )
        self.imu = imu
        #: whether the gyro's sensitivity is estimated (15 states) or process noise (6)
        self.estimates_sensitivity = bool(estimate_gyro_sensitivity) and imu.gyro_scale_sigma > 0
        n = 15 if self.estimates_sensitivity else 6
        if kind == "ekf":
            self._be = ErrorStateEKF(imu, n)
        elif kind == "ukf":
            self._be = UsqueUKF(imu, alpha=ukf_alpha, beta=ukf_beta, kappa=ukf_kappa, n=n)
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
            ("gravity_tau_s", gravity_tau_s),
            ("gravity_avg_sigma_rad", gravity_avg_sigma_rad),
            ("gravity_acc_corr_s", gravity_acc_corr_s),
            ("g", g),
        ):
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise PolnavError(f"{name} must be a finite number > 0, got {v!r}")
        va = gravity_airspeed_sigma_m_s
        if isinstance(va, bool) or not isinstance(va, (int, float, np.integer, np.floating)) or not (
                math.isfinite(float(va)) and float(va) >= 0):
            raise PolnavError(f"gravity_airspeed_sigma_m_s must be a finite number >= 0, got {va!r}")
        #: the airspeed error (m/s) of the centripetal compensation (``update_gravity(airspeed_m_s=)``)
        self.gravity_airspeed_sigma = float(va)
        #: compensate with the bias-corrected rate (True) or the measured one (False, default)
        self.gravity_airspeed_bias_corrected = bool(gravity_airspeed_bias_corrected)
        if not 0 <= max_delay_s < 10:
            raise PolnavError(f"max_delay_s must be in [0, 10) s, got {max_delay_s}")
        ots = obs_time_sigma_s
        if isinstance(ots, bool) or not isinstance(ots, (int, float, np.integer, np.floating)) or not 0 <= ots < 1:
            raise PolnavError(f"obs_time_sigma_s must be a number of seconds in [0, 1), got {ots!r}")
        #: the variance (s^2) of a camera observation's timestamp
        self._time_var = float(ots) ** 2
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
        if gravity_mode not in ("block", "inertial"):
            raise PolnavError(f"gravity_mode must be 'block' or 'inertial', got {gravity_mode!r}")
        self.gravity_mode = gravity_mode
        self.gravity_tau = float(gravity_tau_s)
        fe = self.gravity_tau / 3.0 if gravity_fuse_every_s is None else float(gravity_fuse_every_s)
        if not (math.isfinite(fe) and fe > 0):
            raise PolnavError(f"gravity_fuse_every_s must be a finite number > 0, got {gravity_fuse_every_s!r}")
        self.gravity_fuse_every = fe
        self.gravity_avg_sigma = float(gravity_avg_sigma_rad)
        self.gravity_acc_corr = float(gravity_acc_corr_s)
        rho = math.exp(-fe / self.gravity_tau)
        self._gav_inflation = (1.0 + rho) / (1.0 - rho)
        self._gav_corr = self.gravity_acc_corr / (self.gravity_acc_corr + self.gravity_tau)
        self.g = float(g)
        #: the airspeed the turn term of the uncompensated gravity update implies (m/s)
        self._v_implied = self.gravity_sigma * self.g / self.gravity_rate_tol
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
        #: the gyro samples (t, w) before the initialization, the last max_delay_s + 1 s of them:
        #: a start from late observations begins at their time and propagates through these
        self._pre: deque = deque()
        self._events: deque = deque()
        self._replaying = False
        self._n_predict = 0
        self._consecutive = dict.fromkeys(_REALIGN_KINDS, 0)
        #: per kind, the correction the last rejected observation asked for (realignment)
        self._realign_prev: dict[str, tuple] = {}
        self._pending: dict = {}  # kind -> (t, model) for the initialization from observations
        self._last_down: tuple[float, np.ndarray] | None = None  # (t, body down) from gravity
        # inertial gravity mode: (W, abar (body, gyro-turned), s2, t_last_sample, t_next_fusion,
        # wbar, fast average, v2, ve (turn-term speed), vc (compensation airspeed))
        self._gav: tuple | None = None
        #: the body rotation (quaternion, body then -> body now) since the average's last sample
        self._gav_rot = _Q_ID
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
            gravity_samples=0,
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
    def gyro_sensitivity(self) -> np.ndarray:
        """Estimated gyro sensitivity error ``S`` (3x3; ``omega_measured = (I + S) omega_true +
        bias``: scale factors on the diagonal, cross-axis terms off it), ``(I + C)^-1 - I``; zero
        when not estimated."""
        return sensitivity_of(self._be.c)

    @property
    def P(self) -> np.ndarray:
        """Covariance of ``[dtheta (rad, body frame), dbias (rad/s), dC]`` (15x15; ``dC`` the
        gyro correction row-major), or of ``[dtheta, dbias]`` (6x6) without the sensitivity."""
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
        t_pre, gyro, pre = self._t_pre, self._last_gyro, self._pre
        self._reset_runtime()
        self._t_pre, self._last_gyro, self._pre = t_pre, gyro, pre
        if q_nb is None:
            return
        q = np.asarray(q_nb, dtype=np.float64)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or not 0.5 < np.linalg.norm(q) < 2:
            raise PolnavError(f"q_nb must be a finite unit quaternion [w, x, y, z], got {q.tolist()}")
        b = np.zeros(3) if gyro_bias is None else _vec3(gyro_bias, "gyro_bias")
        s = self.init_attitude_sigma if attitude_sigma_deg is None else float(attitude_sigma_deg) * DEG
        self._start(q, b, s, None if t is None else _time(t), "given")

    def _start(self, q, b, att_sigma: float, t: float | None, source: str) -> None:
        P = np.diag([att_sigma**2] * 3 + [self.init_bias_sigma**2] * 3
                    + [self.imu.gyro_scale_sigma**2] * (self._be.n - 6))
        self._be.reset(q, b, P)
        self.initialized = True
        self._health["initialized"] = True
        self._health["init_source"] = source
        if t is None:
            t = self._t_pre
        self._t = t
        self._events.clear()
        if t is not None:
            self._push_event(t, None)
        # a start in the past (late observations): on through the gyro samples kept since then
        for tk, wk in list(self._pre):
            if tk > self._t + 1e-12:
                self._propagate(wk, tk)
        self._pre.clear()

    def _try_init(self, kind: str, model, t: float) -> bool:
        """Store ``model`` for the initialization; start when a primary (gravity / roll-pitch) and a
        secondary (sun / heading / mag) are at hand within 1 s. A roll/pitch fix becomes a
        primary only when the one before it, within 1 s, agrees with it to ``REALIGN_AGREE_DEG``
        (one corrupted horizon would otherwise set the tilt; the accelerometer's gravity is
        taken as it comes)."""
        if kind == "roll_pitch":
            prev = self._pending.get("roll_pitch_candidate")
            self._pending["roll_pitch_candidate"] = (t, model)
            if prev is None or abs(t - prev[0]) > 1.0 or np.max(np.abs(wrap_angle(model.z - prev[1].z))) > (
                    math.radians(REALIGN_AGREE_DEG)):
                return False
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
        # TRIAD at the earlier of the two times (later observations, late ones too, are fused
        # after it): the later vector turned back by the gyro's rotation in between
        t0 = min(tp, ts)
        sec_b = ms.m if sec[0] != "heading" else None
        if tp > ts:
            down_b = np.array(rotate_inverse_s(conjugate_s(self._pre_turn(ts, tp)), down_b))
            roll = pitch = None  # of the turned down_b
        elif sec_b is not None and ts > tp:
            sec_b = np.array(rotate_inverse_s(conjugate_s(self._pre_turn(tp, ts)), sec_b))
        try:
            if sec[0] == "heading":
                if roll is None:
                    # body down = R_nb.T [0, 0, 1] = [-sin p, sin r cos p, cos r cos p]
                    pitch = math.asin(max(-1.0, min(1.0, -float(down_b[0]))))
                    roll = math.atan2(float(down_b[1]), float(down_b[2]))
                q = from_euler_zyx(roll, pitch, float(ms.z[0]))
            else:
                q = triad(down_b, DOWN_NED, sec_b, ms.r)
        except PolnavError:
            return False
        sig = self.init_attitude_sigma
        self._start(q, np.zeros(3), sig, t0, f"{prim[0]}+{sec[0]}")
        self._pending.clear()
        return True

    def _pre_turn(self, t_a: float, t_b: float):
        """The body's rotation from ``t_a`` to ``t_b`` (``t_a <= t_b``; ``R(t_b) = R(t_a)
        R(dq)``) from the gyro samples kept before the initialization (each held over its
        interval; before the first kept and after the last, the nearest one's rate)."""
        dq = (1.0, 0.0, 0.0, 0.0)
        t_prev = None
        last = self._last_gyro
        for tk, wk in self._pre:
            lo = t_a if t_prev is None else max(t_a, t_prev)
            hi = min(t_b, tk)
            if hi > lo:
                x, y, z = (float(v) * (hi - lo) for v in wk)
                dq = mul_s(dq, exp_s(x, y, z))
            t_prev, last = tk, wk
        if t_prev is not None and t_b > max(t_a, t_prev):
            span = t_b - max(t_a, t_prev)
            x, y, z = (float(v) * span for v in last)
            dq = mul_s(dq, exp_s(x, y, z))
        return normalize_s(dq)

    # -- propagation ----------------------------------------------------------------------------
    def predict(self, gyro_rad_s, t: float) -> None:
        """Propagate to time ``t`` (s) with the body rate ``gyro_rad_s`` (rad/s, FRD) measured at
        ``t``; the sample is held over ``(t_previous, t]``. Before initialization the sample is
        kept and counted; a time that does not increase is ignored and counted."""
        w = _vec3(gyro_rad_s, "gyro_rad_s")
        t = _time(t)
        h = self._health
        if not self.initialized:
            if self._t_pre is None or t > self._t_pre:
                pre = self._pre
                pre.append((t, w))
                while len(pre) > 1 and pre[1][0] < t - self.max_delay_s - 1.0:
                    pre.popleft()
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
            self.history.record_state(t, be.q, be.b, be.P, be.c)

    def _propagate(self, w: np.ndarray, t: float) -> None:
        dq = self._be.predict(w, t - self._t)
        if self._gav is not None:
            # the body rotation since the average's last sample, applied to it at the next one
            self._gav_rot = mul_s(self._gav_rot, dq)
        self._t = t
        self._last_gyro = w
        self._push_event(t, ("gyro", w))

    def _push_event(self, t: float, ev) -> None:
        """Remember the state after ``ev`` at time ``t`` (for delayed observations)."""
        evs = self._events
        evs.append((t, ev, self._be.get_state(), self._last_gyro, self._gav, self._gav_rot))
        horizon = t - self.max_delay_s - 1e-9
        while len(evs) > 1 and evs[1][0] <= horizon:
            evs.popleft()

    # -- updates --------------------------------------------------------------------------------
    def update_sun(self, sun_body, sun_ned, cov_body, t: float | None = None) -> bool:
        """Fuse a sun direction measured in body (FRD) against the ephemeris sun in NED.
        ``cov_body``: 3x3 covariance of the measured unit vector (rad^2 in its tangent plane; full
        or rank 2). ``t``: measurement time (``None``: now). Returns whether it was accepted."""
        m = VectorModel(sun_body, sun_ned, cov_body, name="sun")  # it checks its vectors and covariance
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

    def update_gravity(self, acc_m_s2, t: float | None = None, sigma_rad: float | None = None,
                       airspeed_m_s: float | None = None) -> bool:
        """Fuse the accelerometer's gravity direction (body specific force, m/s^2) with the
        adaptive noise of the module docstring (``sigma_rad``: its base, default
        ``gravity_sigma_rad``). Samples far from 1 g are skipped (counted, returns False).

        ``airspeed_m_s``: the speed ``V`` (m/s, >= 0) along the body x axis (a fixed-wing's pitot
        airspeed or GNSS ground speed), for the centripetal compensation (module docstring): the
        non-gravitational specific force a flight at ``V`` along body x has at the body rate
        ``omega``, ``c = omega x (V e_x) = V [0, w_z, -w_y]`` (``omega``: the measured rate at
        the sample's time ``t``, or ``omega_meas - b_hat`` with
        ``gravity_airspeed_bias_corrected``), is subtracted from the sample, and the
        coordinated-turn term of the noise is replaced by what an airspeed error
        ``dV = gravity_airspeed_sigma_m_s`` and the rate error leave of it: with
        ``w = |omega|``, ``turn^2 = atan(dV w / g)^2 + (V / g)^2 sigma_w^2`` (``sigma_w^2``: the
        largest eigenvalue of the bias covariance across x, ``P_bb[1:, 1:]``, plus
        ``b_y^2 + b_z^2`` of the estimate when it is not removed); block mode::

            sigma^2 = base^2 (1 + (dev / gravity_acc_tol)^2) + turn^2

        with ``dev`` that of the compensated sample (inertial mode: the compensated samples are
        averaged, the average's turn term uses the averaged ``dV`` and ``V``, see the module
        docstring). The compensation uses the rate and bias of the sample's own time, and a late
        observation replays it from the raw sample, so delayed fusion stays exact."""
        a = _vec3(acc_m_s2, "acc_m_s2")
        V = None
        if airspeed_m_s is not None:
            try:
                V = float(airspeed_m_s)
            except (TypeError, ValueError):
                raise PolnavError(f"airspeed_m_s must be a number of m/s, got {airspeed_m_s!r}") from None
            if not (math.isfinite(V) and V >= 0):
                raise PolnavError(f"airspeed_m_s must be a finite number >= 0, got {airspeed_m_s!r}")
        if self.gravity_mode == "inertial" and self.initialized and self._t is not None:
            if sigma_rad is not None:
                raise PolnavError("update_gravity: sigma_rad is not used with gravity_mode='inertial'")
            if float(a @ a) == 0:
                self._health["gravity_skipped"] += 1
                return False
            return self._at_time("gravity", t, lambda: self._acc_step(a, V))
        base = self.gravity_sigma if sigma_rad is None else float(sigma_rad)
        if not (math.isfinite(base) and base > 0):
            raise PolnavError(f"gravity sigma_rad must be a finite number > 0, got {sigma_rad!r}")
        if V is not None:
            if self.initialized:
                return self._at_time("gravity", t, lambda: self._gravity_block_step(a, V, base))
            m = self._gravity_block_model(a, V, base)
            if m is None:
                self._health["gravity_skipped"] += 1
                return False
            tt = self._t if t is None else _time(t)
            if tt is not None:
                self._last_down = (tt, m.m)
            return self._fuse("gravity", m, t)
        n = float(np.linalg.norm(a))
        dev = abs(n - self.g) / self.g
        if n == 0 or dev > self.gravity_max_dev:
            self._health["gravity_skipped"] += 1
            return False
        # the measured rate (not bias-corrected: the noise of a sample must not depend on
        # when a late observation is fused)
        w = self._last_gyro
        rate = math.sqrt(float(w[0]) ** 2 + float(w[1]) ** 2 + float(w[2]) ** 2)
        s = base * math.sqrt(1.0 + (dev / self.gravity_acc_tol) ** 2 + (rate / self.gravity_rate_tol) ** 2)
        m = gravity_model(a, s)
        tt = self._t if t is None else _time(t)
        if tt is not None:
            self._last_down = (tt, m.m)
        return self._fuse("gravity", m, t)

    def _centripetal(self, V: float) -> tuple[tuple[float, float, float], float, float]:
        """The predicted centripetal specific force ``omega x (V e_x) = V [0, w_z, -w_y]`` (body,
        at the current state's time: its latest gyro sample and bias), with ``omega`` the
        measured rate (default) or, with ``gravity_airspeed_bias_corrected``, ``omega_meas -
        b_hat``; the rate's norm; and the variance (rad^2/s^2) of the rate error across x that
        the compensation keeps: the largest eigenvalue of ``P_bb[1:, 1:]``, plus ``b_y^2 + b_z^2``
        of the estimate when the bias is not removed."""
        w, b = self._last_gyro, self._be.b
        Pb = self._be.P[4:6, 4:6]
        p, q, r = float(Pb[0, 0]), float(Pb[1, 1]), float(Pb[0, 1])
        sb2 = 0.5 * (p + q) + math.sqrt(0.25 * (p - q) ** 2 + r * r)
        if self.gravity_airspeed_bias_corrected:
            wx, wy, wz = corrected_rate_s(w, b, self._be.c)
        else:
            wx, wy, wz = float(w[0]), float(w[1]), float(w[2])
            sb2 += float(b[1]) ** 2 + float(b[2]) ** 2
        return (0.0, V * wz, -V * wy), math.sqrt(wx * wx + wy * wy + wz * wz), sb2

    def _gravity_block_model(self, a: np.ndarray, V: float, base: float):
        """Block mode with an airspeed: the compensated sample's gravity model (``None``: skip)."""
        c, wn, sb2 = self._centripetal(V)
        ac = np.array((float(a[0]) - c[0], float(a[1]) - c[1], float(a[2]) - c[2]))
        n = float(np.linalg.norm(ac))
        dev = abs(n - self.g) / self.g
        if n == 0 or dev > self.gravity_max_dev:
            return None
        turn = math.atan(self.gravity_airspeed_sigma * wn / self.g)
        var = base * base * (1.0 + (dev / self.gravity_acc_tol) ** 2) + turn * turn + (V / self.g) ** 2 * sb2
        return gravity_model(ac, math.sqrt(var))

    def _gravity_block_step(self, a: np.ndarray, V: float, base: float) -> bool:
        """Block mode with an airspeed, at the current state: compensate, fuse, and record a
        ``("gacc", a, V, base)`` event, which a replay rebuilds with the replayed rate and bias."""
        m = self._gravity_block_model(a, V, base)
        accepted = False
        if m is None:
            if not self._replaying:
                self._health["gravity_skipped"] += 1
        else:
            self._last_down = (self._t, m.m)
            accepted = self._fuse_now("gravity", m, record=False)
        self._push_event(self._t, ("gacc", a, V, base))
        return accepted

    def update(self, obs: Observation) -> bool:
        """Fuse an :class:`~polnav.observations.Observation` at its own time ``obs.t``."""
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
        if t is None or (type(t) is float and self._t is not None and abs(t - self._t) <= 1e-9):
            return self._fuse_now(kind, model)  # now: the common case, without _at_time's closure
        return self._at_time(kind, t, lambda: self._fuse_now(kind, model))

    def _at_time(self, kind: str, t, action) -> bool:
        """Run ``action`` (an update at the current state, which records its event) at time
        ``t``: now, after holding the rate a little ahead, or in the past by replay."""
        if t is None or self._t is None:
            return action()
        t = _time(t)
        now = self._t
        if t > now + 1e-9:
            if t > now + self.max_ahead_s:
                self._health["from_future"] += 1
                self._health[f"{kind}_rejected"] += 1
                return False
            # slightly ahead of the gyro: hold the latest rate up to the measurement time
            self._propagate(self._last_gyro, t)
            return action()
        if t >= now - 1e-9:
            return action()
        if t < now - self.max_delay_s - 1e-9 or not self._events or self._events[0][0] > t + 1e-9:
            self._health["too_old"] += 1
            self._health[f"{kind}_rejected"] += 1
            return False
        return self._fuse_delayed(action, t)

    def _fuse_delayed(self, action, t: float) -> bool:
        evs = self._events
        i = len(evs) - 1
        while i > 0 and evs[i][0] > t + 1e-9:
            i -= 1
        later = [evs.pop() for _ in range(len(evs) - 1 - i)][::-1]
        t0, _, state, gyro, self._gav, self._gav_rot = evs[-1]
        self._be.set_state(state)
        self._t = t0
        # the gyro sample that covers (t0, t1] is the next one
        # (at t0 itself the snapshot's own sample stays the latest rate)
        self._last_gyro = gyro
        if t > t0 + 1e-9:
            nxt = next((e[1][1] for e in later if e[1] is not None and e[1][0] == "gyro"), gyro)
            self._last_gyro = nxt
            self._propagate(nxt, t)
        self._health["delayed"] += 1
        accepted = action()
        self._replaying = True
        try:
            for te, ev, *_ in later:
                if ev is None:
                    continue
                if ev[0] == "gyro":
                    if te > self._t + 1e-12:
                        self._propagate(ev[1], te)
                elif ev[0] == "acc":
                    self._acc_step(ev[1], ev[2])
                elif ev[0] == "gacc":
                    self._gravity_block_step(ev[1], ev[2], ev[3])
                else:
                    self._fuse_now(ev[1], ev[2], replay=True)
        finally:
            self._replaying = False
        return accepted

    def _acc_step(self, a: np.ndarray, V: float | None = None) -> bool:
        """Inertial gravity mode: add the sample ``a`` (body, now; with an airspeed ``V``,
        minus the centripetal ``(omega_meas - b_hat) x (V e_x)`` of now) to the average and fuse
        the average when due (module docstring); records an ``("acc", a, V)`` event (its replay
        repeats both). Returns whether a fusion happened and was accepted."""
        t = self._t
        gav = self._gav
        tau = self.gravity_tau
        ax, ay, az = float(a[0]), float(a[1]), float(a[2])
        if V is None:
            # the turn term's speed: the implied one, no compensation
            ve_k, vc_k = self._v_implied, 0.0
        else:
            cen, _, _ = self._centripetal(V)
            ay, az = ay - cen[1], az - cen[2]
            # the turn term's speed: the airspeed error; the bias term's: the airspeed
            ve_k, vc_k = self.gravity_airspeed_sigma, V
        if gav is None:
            W, (mx, my, mz), s2, t_next = 1.0, (ax, ay, az), 0.0, t + self.gravity_fuse_every
            wb = corrected_rate_s(self._last_gyro, self._be.b, self._be.c)
            fast, v2 = (ax, ay, az), 0.0
            ve, vc = ve_k, vc_k
        else:
            W0, m0, s2, t_last, t_next, wb, fast, v2, ve, vc = gav
            ds = max(t - t_last, 0.0)
            c = math.exp(-ds / tau)
            # turn the averages into the body frame of now; the mean bias-corrected rate since
            # the last sample joins the rate average
            rot = normalize_s(self._gav_rot)
            Rt = inverse_matrix_s(rot)
            mx, my, mz = matvec_s(Rt, m0)
            fast = matvec_s(Rt, fast)
            ux, uy, uz = matvec_s(Rt, wb)
            rx, ry, rz = log_s(rot)
            k = (1.0 - c) / ds if ds > 0 else 0.0
            wb = (c * ux + k * rx, c * uy + k * ry, c * uz + k * rz)
            W = c * W0 + (1.0 - c)
            k = (1.0 - c) / W
            # the fast average (vibration removed) and the raw spread about it
            cf = math.exp(-ds / _GAV_FAST_S)
            ex, ey, ez = ax - fast[0], ay - fast[1], az - fast[2]
            fast = (fast[0] + (1.0 - cf) * ex, fast[1] + (1.0 - cf) * ey, fast[2] + (1.0 - cf) * ez)
            v2 = c * v2 + (1.0 - c) * (ex * ex + ey * ey + ez * ez) * ds / (2.0 * tau)
            dx, dy, dz = ax - mx, ay - my, az - mz
            mx, my, mz = mx + k * dx, my + k * dy, mz + k * dz
            dx, dy, dz = fast[0] - mx, fast[1] - my, fast[2] - mz
            s2 = c * s2 + (1.0 - c) * (dx * dx + dy * dy + dz * dz)
            ve, vc = ve + k * (ve_k - ve), vc + k * (vc_k - vc)
        h = self._health
        if not self._replaying:
            h["gravity_samples"] += 1
        accepted = False
        if t >= t_next - 1e-9:
            t_next = max(t_next + self.gravity_fuse_every, t + 0.5 * self.gravity_fuse_every)
            n = math.sqrt(mx * mx + my * my + mz * mz)
            g = self.g
            dev = abs(n - g) / g
            if n == 0 or dev > self.gravity_max_dev:
                if not self._replaying:
                    h["gravity_skipped"] += 1
            else:
                # the bias error across the average (a bias along it does not tilt it)
                Tb = tangent_basis((mx / n, my / n, mz / n))
                sb2 = float(np.linalg.eigvalsh(Tb.T @ self._be.P[3:6, 3:6] @ Tb)[-1])
                # a sustained turn at the average rate wbar: the coordinated-turn tilt
                # atan(ve wbar / g) (ve: the average over the samples of V = gravity_sigma g /
                # gravity_rate_tol, the block mode's, for an uncompensated sample and of the
                # airspeed error for a compensated one), reduced by the turning of the
                # centripetal force over the average; plus the compensation's bias error
                # (vc: the average airspeed, 0 for uncompensated samples) across x
                wn = math.sqrt(wb[0] ** 2 + wb[1] ** 2 + wb[2] ** 2)
                if ve == self._v_implied:  # no compensated sample (the same figure as ever)
                    turn = math.atan(self.gravity_sigma * wn / self.gravity_rate_tol)
                else:
                    turn = math.atan(ve * wn / g)
                turn /= math.sqrt(1.0 + (wn * tau) ** 2)
                var = (self.gravity_avg_sigma**2 + (s2 * self._gav_corr + v2) / (g * g) + dev * dev
                       + tau * tau * sb2 + turn * turn) * self._gav_inflation
                if vc > 0:
                    _, _, sbc2 = self._centripetal(0.0)
                    var += (vc / g) ** 2 * sbc2 * self._gav_inflation
                m = gravity_model(np.array((mx, my, mz)), math.sqrt(var))
                self._last_down = (t, m.m)
                accepted = self._fuse_now("gravity", m, record=False)
        self._gav = (W, (mx, my, mz), s2, t, t_next, wb, fast, v2, ve, vc)
        self._gav_rot = _Q_ID
        self._push_event(t, ("acc", a, V))
        return accepted

    def _fuse_now(self, kind: str, model, replay: bool = False, record: bool = True) -> bool:
        be = self._be
        if self._time_var > 0 and kind in _CAMERA_KINDS:
            nis, y, S = be.update(model, model.turning_cov(be.q, be.w, self._time_var))
        else:
            nis, y, S = be.update(model)
        ratio = nis / self._gate[model.dim]
        accepted = bool(ratio <= 1.0) and math.isfinite(nis)
        if not accepted:
            be.restore()
        if record:
            self._push_event(self._t, ("obs", kind, model))
        if replay or self._replaying:
            return accepted
        h = self._health
        k_ratio, k_acc, k_rej = _KEYS[kind]
        h[k_ratio] = ratio
        h[k_acc if accepted else k_rej] += 1
        if self.history_every > 0:
            self.history.record_innovation(self._t, kind, y, S, nis, ratio, accepted)
        if kind in self._consecutive:
            if accepted:
                if self._consecutive[kind]:  # (a run of rejections ends)
                    self._consecutive[kind] = 0
                    self._realign_prev.pop(kind, None)
            else:
                self._consecutive[kind] += 1
                if self.realign_after > 0 and self._consecutive[kind] >= self.realign_after - 1:
                    self._consider_realign(kind, model)
        return accepted

    def _consider_realign(self, kind: str, model) -> None:
        """After ``realign_after`` rejections in a row, realign from the latest observation if it
        and the one rejected before it ask for the same correction of the estimate (within
        ``REALIGN_AGREE_DEG``): a corrupted observation at the end of the run is not taken as
        the new attitude; the count goes on until two agree."""
        qn = self._realign_target(model)
        if qn is None:
            return
        d = mul_s(conjugate_s(self._be.q), qn)  # the correction, body frame: q_hat (x) d = qn
        prev = self._realign_prev.get(kind)
        self._realign_prev[kind] = d
        if self._consecutive[kind] < self.realign_after or prev is None:
            return
        if math.degrees(angle_s(mul_s(conjugate_s(prev), d))) <= REALIGN_AGREE_DEG:
            self._realign(qn)
            self._consecutive[kind] = 0
            self._realign_prev.pop(kind, None)

    def _realign_target(self, model):
        """The attitude an observation implies (``None`` when it cannot give one)."""
        q = self._be.q
        if isinstance(model, EulerModel):  # heading / roll-pitch: the measured angles, keep the rest
            rpy = list(euler_zyx_s(q))
            for i, v in zip(model.which, model.z.tolist()):
                rpy[i] = v
            qn = from_euler_zyx(*rpy)
        else:
            if self._last_down is not None and self._t is not None and abs(self._t - self._last_down[0]) < 1.0:
                down_b = self._last_down[1]
            else:
                down_b = np.array(rotate_inverse_s(q, DOWN_NED))
            try:
                qn = triad(down_b, DOWN_NED, model.m, model.r)
            except PolnavError:
                return None
        return normalize_s(tuple(float(v) for v in qn))

    def _realign(self, qn) -> None:
        """Reset the attitude to ``qn``, its covariance block to the initial one."""
        be = self._be
        P = np.array(be.P, copy=True)
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        P[0, 0] = P[1, 1] = P[2, 2] = self.init_attitude_sigma**2
        be.reset(qn, be.b, P, be.c)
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
    airspeed_m_s=None,
    **filter_kwargs,
) -> FilterHistory:
    """Run an :class:`AttitudeFilter` over logged or simulated data.

    ``t_imu`` (N,) seconds, increasing; ``gyro_rad_s`` (N, 3) body rates; ``acc_m_s2`` (N, 3)
    specific force or ``None``: the mean of every block of k samples, turned into the body frame
    of its last sample (:func:`_rotated_block_mean`), becomes a gravity update there, k chosen
    for about ``gravity_rate_hz`` (the average keeps airframe vibration from aliasing into the
    gravity direction); ``observations``: :class:`Observation` s, each fused when the IMU time
    reaches its ``t_arrival`` (at its own ``t``, so latency is simulated). ``q_nb0``: the initial
    attitude, or ``None`` to initialize from the first gravity and sun observations.
    ``airspeed_m_s``: ``None``, a scalar or an (N,) array (m/s, >= 0, along body x) per IMU
    sample: each gravity update gets the mean of it over its block, for the centripetal
    compensation of :meth:`AttitudeFilter.update_gravity`. Returns the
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
    speed = None
    if airspeed_m_s is not None:
        try:
            speed = np.asarray(airspeed_m_s, dtype=np.float64)
        except (TypeError, ValueError):
            raise PolnavError(f"airspeed_m_s must be a number or an ({n},) array of m/s") from None
        if speed.ndim == 0:
            speed = np.full(n, float(speed))
        if speed.shape != (n,):
            raise PolnavError(f"airspeed_m_s must be a scalar or have shape ({n},), got {speed.shape}")
        if not (np.all(np.isfinite(speed)) and np.all(speed >= 0)):
            raise PolnavError("airspeed_m_s must be finite and >= 0")
        if acc is not None:
            c = np.concatenate([[0.0], np.cumsum(speed)])
            hi = np.arange(1, n + 1)
            lo = np.maximum(hi - k_acc, 0)
            speed = (c[hi] - c[lo]) / (hi - lo)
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
            f.update_gravity(acc[i], ti, airspeed_m_s=None if speed is None else float(speed[i]))
        while j < n_obs and obs[j].t_arrival <= ti:
            f.update(obs[j])
            j += 1
    f.history.health = f.health
    return f.history
