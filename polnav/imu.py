"""MEMS IMU datasheets: one model of a part's errors, in SI units, and the preset table.

The same datasheet feeds the simulator (:mod:`polnav.sim`, which draws a part's errors from it)
and the attitude filter (:meth:`polnav.filter.imu_noise.ImuNoise.from_imu`, its noise densities).

Error model of one part (body frame, FRD), per axis::

    omega_meas = (I + S) omega + b_g + n_g,    a_meas = f + b_a + n_a
    b(t) = b0 + integral of w,                 b0 uniform in [-turn_on, +turn_on]

* ``n_g``, ``n_a``: white noise of the datasheet's noise spectral density ``N`` (per sqrt(Hz)),
  ``sigma = N sqrt(rate)`` per sample at ``rate`` Hz (:meth:`ImuDatasheet.gyro_sigma`);
* ``b0``: the turn-on bias (zero-rate / zero-g offset tolerance), drawn once per power-up;
* ``w``: the bias random walk's white noise, density ``*_bias_walk_*_rts`` (per sqrt(s)), so
  the bias drifts by ``walk sqrt(T)`` in ``T`` seconds (datasheets do not give it: assumed);
* ``S``: the gyro sensitivity error, diagonal (scale factor) uniform in
  ``+-gyro_scale_error``, off-diagonal (cross-axis) uniform in ``+-gyro_cross_axis_error``.
  A rate ``w`` about one axis then errs by a vector of variance ``(s^2 + 2 c^2) w^2 / 3``, a
  per-axis sigma of ``sqrt((s^2 + 2 c^2) / 9) |w|``: ``gyro_sensitivity_sigma`` (that figure,
  to two significant digits) is what the filter takes;
* samples are clipped to the full-scale ranges.

Sources and the assumptions behind each figure: ``docs/simulation.md``.
"""

from __future__ import annotations

import math
from numbers import Real
from dataclasses import dataclass, fields, replace

from polnav.errors import PolnavError
from polnav.geometry import STANDARD_GRAVITY_M_S2

__all__ = ["BMI088", "ICM42688P", "IMU_DATASHEETS", "ImuDatasheet", "imu_datasheet"]

_DEG = math.pi / 180.0
_UG = 1e-6 * STANDARD_GRAVITY_M_S2  # one micro-g in m/s^2
_MG = 1e-3 * STANDARD_GRAVITY_M_S2  # one milli-g in m/s^2


@dataclass(frozen=True)
class ImuDatasheet:
    """A MEMS IMU part's datasheet figures, SI units (the module docstring gives the model).

    ``key`` names the part in :data:`IMU_DATASHEETS` (the filter's ``imu=`` takes it);
    ``name`` is its display name; ``source`` where the figures come from.
    """

    key: str
    name: str
    gyro_noise_density_rad_s_rthz: float
    accel_noise_density_m_s2_rthz: float
    gyro_turn_on_bias_rad_s: float
    accel_turn_on_bias_m_s2: float
    gyro_bias_walk_rad_s_rts: float
    accel_bias_walk_m_s2_rts: float
    gyro_range_rad_s: float
    accel_range_m_s2: float
    gyro_scale_error: float = 0.0
    gyro_cross_axis_error: float = 0.0
    gyro_sensitivity_sigma: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.type != "float":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v) or v < 0:
                raise PolnavError(f"ImuDatasheet.{f.name} must be a finite number >= 0, got {v!r}")
        if self.gyro_range_rad_s <= 0 or self.accel_range_m_s2 <= 0:
            raise PolnavError("ImuDatasheet ranges must be > 0")
        if self.gyro_scale_error >= 0.5 or self.gyro_cross_axis_error >= 0.5:
            raise PolnavError("ImuDatasheet gyro_scale_error and gyro_cross_axis_error are fractions below 0.5")

    @property
    def filter_preset(self) -> str:
        """The key under which the attitude filter knows this part (its ``imu=`` argument)."""
        return self.key

    def gyro_sigma(self, rate_hz: float) -> float:
        """Per-sample gyro white-noise standard deviation at ``rate_hz`` (rad/s): ``N sqrt(rate)``."""
        return self.gyro_noise_density_rad_s_rthz * math.sqrt(rate_hz)

    def accel_sigma(self, rate_hz: float) -> float:
        """Per-sample accelerometer white-noise standard deviation at ``rate_hz`` (m/s^2)."""
        return self.accel_noise_density_m_s2_rthz * math.sqrt(rate_hz)

    def ideal(self) -> ImuDatasheet:
        """The same part with no noise, no bias and no sensitivity error (truth through its ranges)."""
        return replace(self, name=self.name + " (ideal)", gyro_noise_density_rad_s_rthz=0.0,
                       accel_noise_density_m_s2_rthz=0.0, gyro_turn_on_bias_rad_s=0.0, accel_turn_on_bias_m_s2=0.0,
                       gyro_bias_walk_rad_s_rts=0.0, accel_bias_walk_m_s2_rts=0.0, gyro_scale_error=0.0,
                       gyro_cross_axis_error=0.0, gyro_sensitivity_sigma=0.0)

    def summary(self) -> str:
        """One line in datasheet units."""
        return (f"{self.name}: gyro {self.gyro_noise_density_rad_s_rthz / _DEG:.4f} deg/s/sqrt(Hz), turn-on bias "
                f"+-{self.gyro_turn_on_bias_rad_s / _DEG:.2f} deg/s, bias RW {self.gyro_bias_walk_rad_s_rts / _DEG:.1e} "
                f"deg/s/sqrt(s); accel {self.accel_noise_density_m_s2_rthz / _UG:.0f} ug/sqrt(Hz), turn-on bias "
                f"+-{self.accel_turn_on_bias_m_s2 / _MG:.0f} mg, bias RW {self.accel_bias_walk_m_s2_rts:.1e} "
                f"m/s^2/sqrt(s); gyro sensitivity +-{100 * self.gyro_scale_error:g} %, cross-axis "
                f"+-{100 * self.gyro_cross_axis_error:g} %")


#: TDK InvenSense ICM-42688-P (datasheet DS-000347).
ICM42688P = ImuDatasheet(
    key="icm-42688-p", name="ICM-42688-P",
    gyro_noise_density_rad_s_rthz=0.0028 * _DEG, accel_noise_density_m_s2_rthz=70.0 * 1e-6 * STANDARD_GRAVITY_M_S2,
    gyro_turn_on_bias_rad_s=0.5 * _DEG, accel_turn_on_bias_m_s2=20.0 * _MG,
    gyro_bias_walk_rad_s_rts=1.7e-3 * _DEG, accel_bias_walk_m_s2_rts=1e-4,
    gyro_range_rad_s=2000.0 * _DEG, accel_range_m_s2=16.0 * STANDARD_GRAVITY_M_S2,
    gyro_scale_error=0.005, gyro_cross_axis_error=0.01, gyro_sensitivity_sigma=0.5 / 100.0,
    source="TDK InvenSense ICM-42688-P datasheet DS-000347: gyro 0.0028 dps/rtHz, ZRO +-0.5 dps, +-2000 dps; "
           "accel 70 ug/rtHz, zero-g +-20 mg, +-16 g; bias walks 1.7e-3 dps/rts and 1e-4 m/s^2/rts, "
           "sensitivity +-0.5 % and cross-axis +-1 % assumed",
)

#: Bosch Sensortec BMI088 (datasheet BST-BMI088-DS001).
BMI088 = ImuDatasheet(
    key="bmi088", name="BMI088",
    gyro_noise_density_rad_s_rthz=0.014 * _DEG, accel_noise_density_m_s2_rthz=175.0 * 1e-6 * STANDARD_GRAVITY_M_S2,
    gyro_turn_on_bias_rad_s=1.0 * _DEG, accel_turn_on_bias_m_s2=20.0 * _MG,
    gyro_bias_walk_rad_s_rts=2.9e-3 * _DEG, accel_bias_walk_m_s2_rts=2e-4,
    gyro_range_rad_s=2000.0 * _DEG, accel_range_m_s2=24.0 * STANDARD_GRAVITY_M_S2,
    gyro_scale_error=0.01, gyro_cross_axis_error=0.01, gyro_sensitivity_sigma=0.58 / 100.0,
    source="Bosch BMI088 datasheet BST-BMI088-DS001: gyro 0.014 dps/rtHz, ZRO +-1 dps, +-2000 dps; "
           "accel 175 ug/rtHz, zero-g +-20 mg, +-24 g; bias walks 2.9e-3 dps/rts and 2e-4 m/s^2/rts, "
           "sensitivity +-1 % and cross-axis +-1 % assumed",
)

#: The parts polnav knows, by key (one spelling; :func:`imu_datasheet` accepts variants).
IMU_DATASHEETS: dict[str, ImuDatasheet] = {d.key: d for d in (ICM42688P, BMI088)}


def _normal_key(name: str) -> str:
    return "".join(c for c in name.lower() if c not in "-_ ")


def imu_datasheet(name: str) -> ImuDatasheet:
    """The datasheet of a known part by key, ignoring case, ``-``, ``_`` and spaces
    (``"ICM_42688_P"``, ``"icm42688p"`` and ``"icm-42688-p"`` are one part)."""
    if isinstance(name, str):
        want = _normal_key(name)
        for key, sheet in IMU_DATASHEETS.items():
            if _normal_key(key) == want:
                return sheet
    raise PolnavError(f"unknown IMU {name!r}; known: {', '.join(IMU_DATASHEETS)}")
