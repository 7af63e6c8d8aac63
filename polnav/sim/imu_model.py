"""A part's errors drawn from its datasheet (:class:`polnav.imu.ImuDatasheet`, whose docstring
gives the model) and the airframe vibration its accelerometer feels."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from polnav.imu import ImuDatasheet

__all__ = ["ImuSamples", "sample_imu", "vibration"]


class ImuSamples(NamedTuple):
    """One flight's IMU output and its true errors: ``gyro`` (n, 3) rad/s, ``acc`` (n, 3) m/s^2,
    the biases ``gyro_bias``, ``acc_bias`` (n, 3) and the gyro sensitivity error ``S`` (3, 3)."""

    gyro: NDArray[np.float64]
    acc: NDArray[np.float64]
    gyro_bias: NDArray[np.float64]
    acc_bias: NDArray[np.float64]
    S: NDArray[np.float64]


def sample_imu(omega_body: NDArray[np.float64], f_body: NDArray[np.float64], vibration_body: NDArray[np.float64],
               imu: ImuDatasheet, rate_hz: float, imu_rng: np.random.Generator,
               sens_rng: np.random.Generator) -> ImuSamples:
    """The part's samples of the true rates ``omega_body`` and specific force ``f_body`` plus
    ``vibration_body`` (all (n, 3), at ``rate_hz``)::

        gyro = clip((I + S) omega + b_g + sigma_g n),  acc = clip(f + vibration + b_a + sigma_a n)

    with ``b = b0 + cumsum(walk sqrt(dt) n)`` (``b0`` uniform in +-turn-on, the walk starting at
    the first sample), ``S`` from ``sens_rng`` (diagonal in +-scale error, off-diagonal in
    +-cross-axis error) and everything else from ``imu_rng``, in this order: gyro bias, accel
    bias, gyro noise, accel noise."""
    n = len(omega_body)
    dt = 1.0 / rate_hz

    def bias(turn_on: float, walk: float) -> NDArray:
        b0 = imu_rng.uniform(-turn_on, turn_on, 3)
        steps = imu_rng.standard_normal((n, 3)) * (walk * np.sqrt(dt))
        steps[0] = 0.0
        return b0 + np.cumsum(steps, axis=0)

    gb = bias(imu.gyro_turn_on_bias_rad_s, imu.gyro_bias_walk_rad_s_rts)
    ab = bias(imu.accel_turn_on_bias_m_s2, imu.accel_bias_walk_m_s2_rts)
    S = sens_rng.uniform(-imu.gyro_cross_axis_error, imu.gyro_cross_axis_error, (3, 3))
    S[np.diag_indices(3)] = sens_rng.uniform(-imu.gyro_scale_error, imu.gyro_scale_error, 3)
    gyro = np.clip(omega_body + omega_body @ S.T + gb + imu.gyro_sigma(rate_hz) * imu_rng.standard_normal((n, 3)),
                   -imu.gyro_range_rad_s, imu.gyro_range_rad_s)
    acc = np.clip(f_body + vibration_body + ab + imu.accel_sigma(rate_hz) * imu_rng.standard_normal((n, 3)),
                  -imu.accel_range_m_s2, imu.accel_range_m_s2)
    return ImuSamples(gyro, acc, gb, ab, S)


def vibration(n: int, rate_hz: float, rms: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """``(n, 3)`` band-limited airframe vibration: half its power in the propeller's tones
    (a fundamental 60-120 Hz and its second harmonic where below 0.45 rate), half in broadband
    noise band-passed to 50-200 Hz (capped at 0.45 rate) by an FFT mask; each axis scaled to
    ``rms`` m/s^2."""
    if rms == 0.0 or n < 4:
        return np.zeros((n, 3))
    t = np.arange(n) / rate_hz
    f_hi = min(200.0, 0.45 * rate_hz)
    f_lo = min(50.0, 0.5 * f_hi)
    f0 = float(rng.uniform(min(60.0, f_hi), min(120.0, f_hi)))
    tones = [f for f in (f0, 2.0 * f0) if f <= f_hi]
    amp = rng.uniform(0.5, 1.0, (len(tones), 3))
    phase = rng.uniform(0.0, 2 * np.pi, (len(tones), 3))
    tone = np.zeros((n, 3))
    for f, a, p in zip(tones, amp, phase):
        tone += a * np.sin(2 * np.pi * f * t[:, None] + p)
    spec = np.fft.rfft(rng.standard_normal((n, 3)), axis=0)
    freqs = np.fft.rfftfreq(n, 1.0 / rate_hz)
    spec[(freqs < f_lo) | (freqs > f_hi)] = 0.0
    broad = np.fft.irfft(spec, n=n, axis=0)

    def scaled(x: NDArray, target: float) -> NDArray:
        r = np.sqrt(np.mean(x**2, axis=0))
        return x * np.where(r > 0, target / np.where(r > 0, r, 1.0), 0.0)

    return scaled(scaled(tone, 1.0) + scaled(broad, 1.0), rms)


