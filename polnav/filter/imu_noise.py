"""Gyroscope (and accelerometer) noise densities, from a part's datasheet
(:class:`polnav.imu.ImuDatasheet`) or datasheet units, and the discrete process noise of the
attitude error state.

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
from polnav.geometry import STANDARD_GRAVITY_M_S2 as G0
from polnav.imu import IMU_DATASHEETS, ImuDatasheet, imu_datasheet

__all__ = ["DEFAULT_IMU", "IMU_PRESETS", "ImuNoise", "q_diagonals"]

DEG = math.pi / 180.0
#: Correlation time (s) over which a sensitivity error is taken to act (about the time between
#: absolute fixes, and the time a manoeuvre lasts).
SCALE_TAU_S = 1.0
#: Time (s) in which the estimated sensitivity's random walk reaches its prior sigma (a
#: temperature drift over minutes).
SENSITIVITY_WALK_S = 600.0


def q_diagonals(g2: float, b2: float, sw: float, dt: float) -> tuple[float, float, float]:
    """``(Q_tt, Q_tb, Q_bb)``, the diagonals of the discrete process noise of ``[dtheta, dbias]``
    over ``dt`` (the module docstring): ``g2``, ``b2`` the squared gyro noise and bias-walk
    densities, ``sw`` the sensitivity's rate noise ``gyro_scale_sigma |w|`` (0 when it is a state).
    Plain float arithmetic, also compiled into :mod:`polnav.filter.propagation`."""
    return g2 * dt + b2 * dt * dt * dt / 3.0 + sw * sw * dt * SCALE_TAU_S, -0.5 * b2 * dt * dt, b2 * dt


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
    def from_imu(cls, sheet: ImuDatasheet) -> ImuNoise:
        """The noise densities of a part's datasheet (:class:`polnav.imu.ImuDatasheet`): its gyro
        and accelerometer noise densities, gyro bias random walk and gyro sensitivity sigma."""
        if not isinstance(sheet, ImuDatasheet):
            raise PolnavError(f"from_imu takes a polnav.imu.ImuDatasheet, got {type(sheet).__name__}")
        return cls(gyro_noise=sheet.gyro_noise_density_rad_s_rthz, gyro_bias_walk=sheet.gyro_bias_walk_rad_s_rts,
                   acc_noise=sheet.accel_noise_density_m_s2_rthz, gyro_scale_sigma=sheet.gyro_sensitivity_sigma,
                   source=sheet.source)

    @classmethod
    def preset(cls, name: str) -> ImuNoise:
        """The noise of a known part (:func:`polnav.imu.imu_datasheet`: case, ``-`` and ``_``
        ignored)."""
        return IMU_PRESETS[imu_datasheet(name).key]

    @property
    def sensitivity_walk_q(self) -> float:
        """``Q_CC`` per second: ``gyro_scale_sigma^2 / SENSITIVITY_WALK_S`` (1/s)."""
        return self.gyro_scale_sigma * self.gyro_scale_sigma / SENSITIVITY_WALK_S

    def discrete_q(self, dt: float, out: NDArray[np.float64] | None = None,
                   rate_rad_s: float = 0.0) -> NDArray[np.float64]:
        """Discrete process noise of ``[dtheta, dbias]`` (6x6) over ``dt`` seconds at the turn rate
        ``rate_rad_s`` (see the module docstring), or of ``[dtheta, dbias, dC]`` when ``out`` is
        15x15 (give ``rate_rad_s=0``: the sensitivity is a state). ``out``: an array to fill (no
        allocation; entries not named above are left as they are)."""
        if out is None:
            out = np.zeros((6, 6))
        qtt, qtb, qbb = q_diagonals(self.gyro_noise * self.gyro_noise, self.gyro_bias_walk * self.gyro_bias_walk,
                                    self.gyro_scale_sigma * rate_rad_s, dt)
        for i in range(3):
            out[i, i] = qtt
            out[i, i + 3] = qtb
            out[i + 3, i] = qtb
            out[i + 3, i + 3] = qbb
        if len(out) == 15:
            qcc = self.sensitivity_walk_q * dt
            for i in range(6, 15):
                out[i, i] = qcc
        return out


#: The noise of every part in :data:`polnav.imu.IMU_DATASHEETS`, by the same keys.
IMU_PRESETS: dict[str, ImuNoise] = {key: ImuNoise.from_imu(sheet) for key, sheet in IMU_DATASHEETS.items()}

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
