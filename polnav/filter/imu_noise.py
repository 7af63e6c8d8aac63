"""Gyroscope (and accelerometer) noise from datasheet units, and the discrete process noise of
the attitude error state.

Continuous-time model (body frame, FRD)::

    omega_measured = omega_true + bias + n_g,     n_g white, density sigma_g   [rad/s/sqrt(Hz)]
    d(bias)/dt     = n_b,                         n_b white, density sigma_b   [rad/s^2/sqrt(Hz)]

(``rad/s^2/sqrt(Hz)`` is the same as ``rad/s/sqrt(s)``: the bias drifts by ``sigma_b sqrt(T)``
in ``T`` seconds.) Datasheets give ``sigma_g`` as a rate noise density (``deg/s/sqrt(Hz)``) or an
angle random walk (``deg/sqrt(h)``; ``1 deg/sqrt(h) = 1/60 deg/s/sqrt(Hz)``), and the bias as an
"instability" (the Allan deviation floor, ``deg/h``) which is no random walk; we model it as one
whose density reaches that instability over a correlation time ``tau`` (the driving noise of a
first-order Gauss-Markov process of standard deviation ``B`` and time constant ``tau`` is
``B sqrt(2 / tau)``), times a safety factor.

The error state is ``[dtheta (3), dbias (3)]`` with the body-frame (right) attitude error
``q = q_hat (x) Exp(dtheta)``; :meth:`ImuNoise.discrete_q` integrates the noise over ``dt``
with ``Phi_theta_b = -dt I``::

    Q_tt = (sigma_g^2 dt + sigma_b^2 dt^3 / 3) I,  Q_tb = -sigma_b^2 dt^2 / 2 I,  Q_bb = sigma_b^2 dt I

plus the gyro's sensitivity errors (scale factor and cross-axis, ``gyro_scale_sigma``, a
fraction): they turn a rate ``|w|`` into an error rate ``gyro_scale_sigma |w|`` that persists
(correlated, not white) between absolute fixes; it is covered as a white rate noise of density
``gyro_scale_sigma |w| sqrt(SCALE_TAU_S)``, i.e. ``Q_tt += (gyro_scale_sigma |w|)^2 dt SCALE_TAU_S``.
A hand-held IMU turning at 25 rad/s (BROAD) with a 1 % sensitivity error drifts 0.25 rad/s: the
datasheet noise alone would make every sun fix after such a turn look like an outlier.

With the sensitivity estimated (the 15-state filter, error ``[dtheta, dbias, dC]``, ``dC`` the
gyro correction ``C`` of :mod:`polnav.filter.backend` row-major) that term is left out: the error
is a state, of prior standard deviation ``gyro_scale_sigma`` per element of ``C`` (so that the
error rate ``dC w`` has the per-axis sigma ``gyro_scale_sigma |w|`` of the white form), and it
drifts as a random walk (temperature) that reaches that sigma in ``SENSITIVITY_WALK_S``:
``Q_CC = gyro_scale_sigma^2 / SENSITIVITY_WALK_S dt I``. (Its couplings into ``Q_tt`` and
``Q_tC``, of order ``|w|^2 Q_CC dt^2``, are below 1e-6 of ``Q_tt`` and left out.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError

__all__ = ["IMU_PRESETS", "ImuNoise"]

DEG = math.pi / 180.0
G0 = 9.80665
#: Correlation time (s) over which a sensitivity error is taken to act (about the time between
#: absolute fixes, and the time a manoeuvre lasts).
SCALE_TAU_S = 1.0
#: Time (s) in which the estimated sensitivity's random walk reaches its prior sigma (a
#: temperature drift over minutes).
SENSITIVITY_WALK_S = 600.0


@dataclass(frozen=True)
class ImuNoise:
    """Continuous noise densities of a gyro (and accelerometer), SI units.

    ``gyro_noise``: rate noise density, rad/s/sqrt(Hz). ``gyro_bias_walk``: bias random walk
    density, rad/s^2/sqrt(Hz). ``gyro_scale_sigma``: sensitivity error (scale factor and
    cross-axis), a fraction of the rate. ``acc_noise``: accelerometer noise density, m/s^2/sqrt(Hz)
    (informative: the gravity update's noise is dominated by vibration and manoeuvres, see
    :class:`polnav.filter.AttitudeFilter`). ``source``: where the figures come from.
    """

    gyro_noise: float
    gyro_bias_walk: float
    acc_noise: float = 70e-6 * G0
    gyro_scale_sigma: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("gyro_noise", "gyro_bias_walk", "acc_noise", "gyro_scale_sigma"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v >= 0):
                raise PolnavError(f"ImuNoise.{name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def from_datasheet(
        cls,
        *,
        gyro_noise_dps_rthz: float | None = None,
        gyro_arw_deg_rth: float | None = None,
        bias_instability_deg_h: float | None = None,
        bias_tau_s: float = 100.0,
        bias_safety: float = 3.0,
        bias_walk_dps_rts: float | None = None,
        acc_noise_ug_rthz: float = 70.0,
        gyro_scale_pct: float = 0.0,
        source: str = "",
    ) -> ImuNoise:
        """From datasheet units: the gyro noise as a density (``deg/s/sqrt(Hz)``) or an angle
        random walk (``deg/sqrt(h)``); the bias either as a random walk (``deg/s/sqrt(s)``) or as
        a bias instability (``deg/h``) turned into a random walk of density
        ``bias_safety * B * sqrt(2 / bias_tau_s)``; the accelerometer density in ``ug/sqrt(Hz)``;
        the sensitivity error (scale-factor tolerance and cross-axis sensitivity) in percent."""
        if (gyro_noise_dps_rthz is None) == (gyro_arw_deg_rth is None):
            raise PolnavError("give exactly one of gyro_noise_dps_rthz and gyro_arw_deg_rth")
        if gyro_noise_dps_rthz is not None:
            g = float(gyro_noise_dps_rthz) * DEG
        else:
            g = float(gyro_arw_deg_rth) / 60.0 * DEG
        if bias_walk_dps_rts is not None:
            b = float(bias_walk_dps_rts) * DEG
        elif bias_instability_deg_h is not None:
            if not bias_tau_s > 0:
                raise PolnavError(f"bias_tau_s must be > 0, got {bias_tau_s}")
            b = bias_safety * float(bias_instability_deg_h) * DEG / 3600.0 * math.sqrt(2.0 / bias_tau_s)
        else:
            raise PolnavError("give the bias as bias_walk_dps_rts or bias_instability_deg_h")
        return cls(gyro_noise=g, gyro_bias_walk=b, acc_noise=float(acc_noise_ug_rthz) * 1e-6 * G0,
                   gyro_scale_sigma=float(gyro_scale_pct) / 100.0, source=source)

    @classmethod
    def preset(cls, name: str) -> ImuNoise:
        """One of :data:`IMU_PRESETS` (case-insensitive)."""
        key = name.lower().replace("_", "-")
        if key not in IMU_PRESETS:
            raise PolnavError(f"unknown IMU preset {name!r}; known: {', '.join(IMU_PRESETS)}")
        return IMU_PRESETS[key]

    def discrete_q(self, dt: float, out: NDArray[np.float64] | None = None,
                   rate_rad_s: float = 0.0) -> NDArray[np.float64]:
        """Discrete process noise of ``[dtheta, dbias]`` (6x6) over ``dt`` seconds at the turn rate
        ``rate_rad_s`` (see the module docstring), or of ``[dtheta, dbias, dC]`` when ``out`` is
        15x15 (give ``rate_rad_s=0``: the sensitivity is a state). ``out``: an array to fill (no
        allocation; entries not named above are left as they are)."""
        if out is None:
            out = np.zeros((6, 6))
        g2 = self.gyro_noise * self.gyro_noise
        b2 = self.gyro_bias_walk * self.gyro_bias_walk
        sw = self.gyro_scale_sigma * rate_rad_s
        qtt = g2 * dt + b2 * dt * dt * dt / 3.0 + sw * sw * dt * SCALE_TAU_S
        qtb = -0.5 * b2 * dt * dt
        qbb = b2 * dt
        for i in range(3):
            out[i, i] = qtt
            out[i, i + 3] = qtb
            out[i + 3, i] = qtb
            out[i + 3, i + 3] = qbb
        if len(out) == 15:
            qcc = self.gyro_scale_sigma * self.gyro_scale_sigma / SENSITIVITY_WALK_S * dt
            for i in range(6, 15):
                out[i, i] = qcc
        return out


#: Presets with their sources (figures are the datasheets' typical values). The sensitivity
#: error is the spread of the datasheets' scale-factor tolerance and cross-axis sensitivity
#: before the autopilot's own calibration (assumed: about 0.5 to 1 % and 1 to 2 % for the
#: class), as the per-axis sigma of an isotropic error rate: a scale error uniform in +-s and
#: cross-axis terms uniform in +-c (:class:`polnav.flightsim.ImuSpec`) turn a rate ``w`` about
#: one axis into an error vector of variance ``(s^2 + 2 c^2) w^2 / 3``, i.e. a per-axis sigma of
#: ``sqrt((s^2 + 2 c^2) / 9)``: 0.5 % for +-0.5 % / +-1 %, 0.58 % for +-1 % / +-1 %.
IMU_PRESETS: dict[str, ImuNoise] = {
    # TDK InvenSense ICM-42688-P datasheet (DS-000347): gyro rate noise spectral density
    # 0.0028 deg/s/sqrt(Hz), accelerometer noise 70 ug/sqrt(Hz). Datasheets give no bias random
    # walk; we take 1.7e-3 deg/s/sqrt(s) (3e-5 rad/s/sqrt(s)), assumed for a consumer part: 1.5
    # times the ADIS16448's 1.94e-5 rad/s^2/sqrt(Hz) of the EuRoC MAV dataset's sensor.yaml, an
    # industrial MEMS. Sensitivity +-0.5 %, cross-axis +-1 % (assumed).
    "icm-42688-p": ImuNoise.from_datasheet(
        gyro_noise_dps_rthz=0.0028,
        bias_walk_dps_rts=1.7e-3,
        acc_noise_ug_rthz=70.0,
        gyro_scale_pct=0.5,
        source="TDK ICM-42688-P datasheet: gyro 0.0028 dps/rtHz, accel 70 ug/rtHz; bias walk 1.7e-3 dps/rts "
               "(assumed), sensitivity error 0.5 % per axis (assumed +-0.5 % scale, +-1 % cross-axis)",
    ),
    # Bosch BMI088 datasheet (BST-BMI088-DS001): gyro rate noise density 0.014 deg/s/sqrt(Hz),
    # accelerometer noise density 175 ug/sqrt(Hz). Bias random walk 2.9e-3 deg/s/sqrt(s)
    # (5e-5 rad/s/sqrt(s), assumed: 2.6 times EuRoC's ADIS16448, for a part with five times
    # the ICM-42688-P's noise; Bosch's bias instability of about 2 deg/h would give 2.4e-4 by
    # from_datasheet(bias_instability_deg_h=2), a floor the airframe's temperature swings
    # exceed). Sensitivity +-1 %, cross-axis +-1 % (assumed).
    "bmi088": ImuNoise.from_datasheet(
        gyro_noise_dps_rthz=0.014,
        bias_walk_dps_rts=2.9e-3,
        acc_noise_ug_rthz=175.0,
        gyro_scale_pct=0.58,
        source="Bosch BMI088 datasheet: gyro 0.014 dps/rtHz, accel 175 ug/rtHz; bias walk 2.9e-3 dps/rts "
               "(assumed), sensitivity error 0.58 % per axis (assumed +-1 % scale, +-1 % cross-axis)",
    ),
}

#: The filter's default: the BMI088 gyro noise (five times the ICM-42688-P figure, covering the
#: vibration of a small multirotor) and bias walk (the larger of the presets') and a sensitivity
#: error of 1 % per axis (about twice the presets': an IMU of unknown calibration, as BROAD's).
DEFAULT_IMU = ImuNoise.from_datasheet(
    gyro_noise_dps_rthz=0.014,
    bias_walk_dps_rts=2.9e-3,
    acc_noise_ug_rthz=175.0,
    gyro_scale_pct=1.0,
    source="default: BMI088 gyro noise 0.014 dps/rtHz (covers ICM-42688-P 0.0028) and bias walk 2.9e-3 dps/rts, "
           "sensitivity error 1 %",
)
