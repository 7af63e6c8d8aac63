"""The attitude filter's configuration: one frozen dataclass, units in the field names.

:class:`FilterConfig` validates itself (a :class:`~polnav.errors.PolnavError` names the field)
and derives what the filter computes once from it: the IMU noise with its overrides, the gate
thresholds, the gravity average's noise factors (docs/filter.md explains the choices).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import Any

import numpy as np
from scipy.stats import chi2

from polnav.checks import number
from polnav.errors import PolnavError
from polnav.filter.imu_noise import DEFAULT_IMU, ImuNoise
from polnav.geometry import STANDARD_GRAVITY_M_S2

__all__ = ["REALIGN_AGREE_DEG", "FilterConfig"]

#: two observations agree (on a realignment, or on a roll/pitch start) when the corrections they
#: ask for differ by at most this (deg): far above a compass' noise, far below a corrupted fix
REALIGN_AGREE_DEG = 3.0

_GRAVITY_MODES = ("block", "inertial")
_POSITIVE = ("init_attitude_sigma_deg", "init_bias_sigma_deg_s", "gravity_sigma_rad", "gravity_acc_tol_g",
             "gravity_rate_tol_rad_s", "gravity_max_dev_g", "gravity_tau_s", "gravity_avg_sigma_rad",
             "gravity_acc_corr_s", "gravity_m_s2")


@dataclass(frozen=True)
class FilterConfig:
    """What :class:`~polnav.filter.AttitudeFilter` is configured with (SI units unless the name
    says otherwise; every field has the default shown).

    - ``imu``: an :class:`~polnav.filter.imu_noise.ImuNoise` or a preset name
      (``"icm-42688-p"``, ``"bmi088"``); ``None``: :data:`~polnav.filter.imu_noise.DEFAULT_IMU`.
      ``gyro_noise_rad_s_rthz`` and ``gyro_bias_walk_rad_s_rts`` override its gyro noise
      density and bias random walk.
    - ``init_attitude_sigma_deg``, ``init_bias_sigma_deg_s``: initial standard deviations per axis.
    - ``estimate_gyro_sensitivity``: the gyro's scale-factor and cross-axis error as 9 states
      (initial sigma the IMU's ``gyro_scale_sigma``) rather than process noise.
    - ``gate_probability`` or ``gate_sigma``: the chi-square innovation gate
      (:mod:`polnav.filter.gating`).
    - ``realign_after``: consecutive rejected sun / heading / roll-pitch / mag observations before
      a realignment (at least 2 to realign; 0: never).
    - ``max_delay_s``: how far in the past an observation may be stamped; ``obs_time_sigma_s``:
      a camera observation's timestamp standard deviation against the IMU clock.
    - ``gravity_mode``: ``"inertial"`` (average in the gyro-turned body frame, fuse the average)
      or ``"block"`` (fuse every sample given); ``gravity_sigma_rad``, ``gravity_acc_tol_g``,
      ``gravity_rate_tol_rad_s``, ``gravity_max_dev_g``: the adaptive gravity noise
      (:mod:`polnav.filter.gravity`); ``gravity_tau_s``, ``gravity_fuse_every_s`` (``None``:
      ``tau/3``), ``gravity_avg_sigma_rad``, ``gravity_acc_corr_s``: the average;
      ``gravity_airspeed_sigma_m_s``, ``gravity_airspeed_bias_corrected``: the centripetal
      compensation; ``gravity_m_s2``: the magnitude of gravity.
    - ``ukf_alpha``, ``ukf_beta``, ``ukf_kappa``: Merwe's sigma-point parameters.
    - ``history_every``: record the state every n-th propagation step (0: none; innovations are
      recorded whenever it is > 0).
    """

    imu: ImuNoise | str | None = None
    gyro_noise_rad_s_rthz: float | None = None
    gyro_bias_walk_rad_s_rts: float | None = None
    init_attitude_sigma_deg: float = 5.0
    init_bias_sigma_deg_s: float = 1.0
    estimate_gyro_sensitivity: bool = True
    gate_probability: float = 0.9999
    gate_sigma: float | None = None
    realign_after: int = 10
    max_delay_s: float = 0.3
    obs_time_sigma_s: float = 0.001
    gravity_mode: str = "inertial"
    gravity_sigma_rad: float = 0.03
    gravity_acc_tol_g: float = 0.03
    gravity_rate_tol_rad_s: float = 0.02
    gravity_max_dev_g: float = 0.5
    gravity_tau_s: float = 1.0
    gravity_fuse_every_s: float | None = None
    gravity_avg_sigma_rad: float = 0.005
    gravity_acc_corr_s: float = 0.5
    gravity_airspeed_sigma_m_s: float = 2.0
    gravity_airspeed_bias_corrected: bool = False
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    ukf_alpha: float = 0.5
    ukf_beta: float = 2.0
    ukf_kappa: float = 0.0
    history_every: int = 0

    def __post_init__(self) -> None:
        if self.gravity_mode not in _GRAVITY_MODES:
            raise PolnavError(f"gravity_mode must be 'block' or 'inertial', got {self.gravity_mode!r}")
        imu = self.imu
        if isinstance(imu, str):
            object.__setattr__(self, "imu", ImuNoise.preset(imu))
        elif imu is not None and not isinstance(imu, ImuNoise):
            raise PolnavError(f"imu must be an ImuNoise or a preset name, got {imu!r}")
        for name in ("gyro_noise_rad_s_rthz", "gyro_bias_walk_rad_s_rts"):  # 1 rad/s/sqrt(Hz): no gyro
            if getattr(self, name) is not None:
                number(getattr(self, name), name, 0.0, 1.0)
        for name in _POSITIVE:
            number(getattr(self, name), name, 0.0, lo_open=True)
        # averaging and fusion intervals below a millisecond are no average (and divide by ~0)
        number(self.gravity_tau_s, "gravity_tau_s", 1e-3, 1e4)
        if self.gravity_fuse_every_s is not None:
            number(self.gravity_fuse_every_s, "gravity_fuse_every_s", 1e-3, 1e4)
        number(self.gravity_airspeed_sigma_m_s, "gravity_airspeed_sigma_m_s", 0.0)
        if number(self.max_delay_s, "max_delay_s", 0.0, 10.0) == 10.0:
            raise PolnavError("max_delay_s must be in [0, 10) s, got 10")
        if number(self.obs_time_sigma_s, "obs_time_sigma_s", 0.0, 1.0) == 1.0:
            raise PolnavError("obs_time_sigma_s must be a number of seconds in [0, 1), got 1")
        if self.gate_sigma is not None:
            number(self.gate_sigma, "gate_sigma", 0.0, 1e3, lo_open=True)
        else:
            number(self.gate_probability, "gate_probability", 0.0, 1.0, lo_open=True)
            if self.gate_probability >= 1:
                raise PolnavError(f"gate_probability must be in (0, 1), got {self.gate_probability}")
        for name in ("realign_after", "history_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise PolnavError(f"{name} must be an integer >= 0, got {v!r}")
        # Merwe's points: 0 < alpha <= 1, beta >= 0, and n + kappa > 0 for every state size n >= 6
        number(self.ukf_alpha, "ukf_alpha", 1e-4, 1.0)
        number(self.ukf_beta, "ukf_beta", 0.0, 1e3)
        number(self.ukf_kappa, "ukf_kappa", -5.0, 1e3)

    @classmethod
    def from_options(cls, config: FilterConfig | None = None, **overrides: Any) -> FilterConfig:
        """``config`` (default: the defaults) with ``overrides`` (field names) replaced; an unknown
        name is an error that lists the known ones."""
        base = cls() if config is None else config
        if not isinstance(base, cls):
            raise PolnavError(f"config must be a FilterConfig, got {type(base).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise PolnavError(f"unknown filter option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return replace(base, **overrides) if overrides else base

    # -- derived (computed once per configuration) --------------------------------------------
    @cached_property
    def noise(self) -> ImuNoise:
        """The IMU noise the filter uses: ``imu`` with the gyro overrides."""
        imu = DEFAULT_IMU if self.imu is None else self.imu
        gn, gw = self.gyro_noise_rad_s_rthz, self.gyro_bias_walk_rad_s_rts
        if gn is None and gw is None:
            return imu
        return replace(imu, gyro_noise=imu.gyro_noise if gn is None else float(gn),
                       gyro_bias_walk=imu.gyro_bias_walk if gw is None else float(gw),
                       source=f"user, over {imu.source}")

    @property
    def n_states(self) -> int:
        """The error state's length: 15 with the gyro sensitivity estimated, else 6."""
        return 15 if self.estimate_gyro_sensitivity and self.noise.gyro_scale_sigma > 0 else 6

    @property
    def gate_probability_effective(self) -> float:
        """The gate's probability: ``gate_probability``, or that of a ``gate_sigma``-sigma
        scalar gate, ``erf(gate_sigma / sqrt(2))``."""
        if self.gate_sigma is not None:
            return math.erf(float(self.gate_sigma) / math.sqrt(2.0))
        return float(self.gate_probability)

    @cached_property
    def gate_thresholds(self) -> dict[int, float]:
        """``chi2.ppf(p, dof)`` per measurement dimension (1, 2, 3)."""
        p = self.gate_probability_effective
        return {d: float(chi2.ppf(p, d)) for d in (1, 2, 3)}

    @property
    def init_attitude_sigma_rad(self) -> float:
        return math.radians(float(self.init_attitude_sigma_deg))

    @property
    def init_bias_sigma_rad_s(self) -> float:
        return math.radians(float(self.init_bias_sigma_deg_s))

    @property
    def obs_time_var_s2(self) -> float:
        return float(self.obs_time_sigma_s) ** 2

    @property
    def gravity_fuse_every(self) -> float:
        """Seconds between fusions of the gravity average (``gravity_tau_s / 3`` by default)."""
        tau = float(self.gravity_tau_s)
        return tau / 3.0 if self.gravity_fuse_every_s is None else float(self.gravity_fuse_every_s)

    @property
    def gravity_inflation(self) -> float:
        """``(1 + rho) / (1 - rho)``, ``rho = exp(-dt_fuse / tau)``: the variance factor of
        successive averages that share most of their samples."""
        rho = math.exp(-self.gravity_fuse_every / float(self.gravity_tau_s))
        return (1.0 + rho) / (1.0 - rho)

    @property
    def gravity_corr_share(self) -> float:
        """``T_c / (T_c + tau)``: the share of a correlated acceleration the average keeps."""
        tc = float(self.gravity_acc_corr_s)
        return tc / (tc + float(self.gravity_tau_s))

    @property
    def gravity_implied_speed_m_s(self) -> float:
        """The airspeed the coordinated-turn term of the uncompensated update implies,
        ``gravity_sigma_rad g / gravity_rate_tol_rad_s``."""
        return float(self.gravity_sigma_rad) * float(self.gravity_m_s2) / float(self.gravity_rate_tol_rad_s)
