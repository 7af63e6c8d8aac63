"""Run an :class:`~polnav.filter.AttitudeFilter` over logged or simulated data in one call."""

from __future__ import annotations

import numpy as np

from polnav.errors import PolnavError
from polnav.filter.attitude import AttitudeFilter
from polnav.filter.history import FilterHistory
from polnav.observations import Observation

__all__ = ["rotated_block_mean", "run_filter"]


def rotated_block_mean(t: np.ndarray, gyro: np.ndarray, acc: np.ndarray, k: int) -> np.ndarray:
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
    of its last sample (:func:`rotated_block_mean`), becomes a gravity update there, k chosen
    for about ``gravity_rate_hz`` (the average keeps airframe vibration from aliasing into the
    gravity direction); ``observations``: typed observations (:mod:`polnav.observations`), each fused when the IMU time
    reaches its ``t_arrival`` (at its own ``t``, so latency is simulated). ``q_nb0``: the initial
    attitude, or ``None`` to initialize from the first gravity and sun observations.
    ``airspeed_m_s``: ``None``, a scalar or an (N,) array (m/s, >= 0, along body x) per IMU
    sample: each gravity update gets the mean of it over its block, for the centripetal
    compensation of :meth:`AttitudeFilter.update_gravity`. ``filter_kwargs``: the
    :class:`AttitudeFilter`'s options (``config=`` and :class:`~polnav.filter.config.FilterConfig`
    field names). Returns the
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
        acc = rotated_block_mean(t_imu, gyro, acc, k_acc)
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
