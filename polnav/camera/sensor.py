"""Image sensor: radiance to raw digital numbers and back, and the thesis' image noise.

* :class:`SensorModel` -- a linear sensor with shot noise, Gaussian read noise, an ADC of
  ``bit_depth`` bits with a black level, and saturation; the inverse (:meth:`~SensorModel.to_signal`)
  and the per-pixel noise the estimators weight by (:meth:`~SensorModel.dn_noise_sigma`).
* :func:`thesis_gaussian_noise`, :func:`thesis_speckle_noise` -- the noise of the thesis'
  section 5.2.3 (MATLAB ``imnoise`` on images scaled to [0, 1]).

Raw frames keep their integer type (``uint8`` up to 8 bits, else ``uint16``) until
:meth:`~SensorModel.to_signal` converts them to float64 once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError

__all__ = ["GAUSSIAN_SHOT_THRESHOLD_E", "SensorModel", "SensorSpec", "thesis_gaussian_noise", "thesis_speckle_noise"]

#: Above this mean electron count shot noise is drawn from its Gaussian approximation
#: ``N(lambda, lambda)`` instead of Poisson (relative error of the approximation's skewness
#: ``1/sqrt(lambda)`` = 1 %).
GAUSSIAN_SHOT_THRESHOLD_E = 1e4

_NOISE_MODES = ("sensor", "none")


@dataclass(frozen=True)
class SensorSpec:
    """Radiometric sensor parameters used by rendering (the camera file's optional ``sensor``
    block; the defaults describe a Sony IMX250MZR-class global-shutter sensor). Raises
    PolnavError naming the bad field."""

    full_well_e: float = 10500.0
    read_noise_e: float = 2.5
    extinction_ratio: float = 300.0

    def __post_init__(self) -> None:
        _check_sensor(self.full_well_e, self.read_noise_e, self.extinction_ratio)


def _check_sensor(full_well_e: float, read_noise_e: float, extinction_ratio: float) -> None:
    for name, x in (("full_well_e", full_well_e), ("read_noise_e", read_noise_e),
                    ("extinction_ratio", extinction_ratio)):
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
            raise PolnavError(f"{name} must be a number, got {x!r}")
    if not (np.isfinite(full_well_e) and full_well_e > 0):
        raise PolnavError(f"full_well_e must be a positive number of electrons (> 0), got {full_well_e!r}")
    if not (np.isfinite(read_noise_e) and read_noise_e >= 0):
        raise PolnavError(f"read_noise_e must be >= 0 electrons, got {read_noise_e!r}")
    if not extinction_ratio > 1:
        raise PolnavError(f"extinction_ratio must be > 1 (inf for ideal), got {extinction_ratio!r}")


@dataclass(frozen=True)
class SensorModel:
    """A linear image sensor.

    ``electrons = radiance * exposure_e_per_unit``; the ADC maps ``[0, full_well_e]``
    electrons linearly onto ``[black_level, 2^bit_depth - 1]`` DN:
    ``DN = round(electrons * gain + black_level)``, ``gain = (2^b - 1 - black_level) /
    full_well_e`` DN per electron, clipped to ``[0, 2^b - 1]`` (so the full well saturates at
    the top code).

    ``extinction_ratio`` is the polarizer's (the renderer passes it to
    :func:`~polnav.camera.polarizer.analyzer_intensity`, the inverse to
    :func:`~polnav.camera.stokes.stokes_from_intensities`). Defaults: a Sony IMX250MZR-class
    sensor (:class:`SensorSpec`), 8 bits, black level 0.
    """

    bit_depth: int = 8
    black_level: int = 0
    full_well_e: float = SensorSpec.full_well_e
    read_noise_e: float = SensorSpec.read_noise_e
    extinction_ratio: float = SensorSpec.extinction_ratio

    def __post_init__(self) -> None:
        b = self.bit_depth
        if isinstance(b, bool) or not isinstance(b, (int, np.integer)) or not 1 <= b <= 16:
            raise PolnavError(f"bit_depth must be an integer from 1 to 16, got {b!r}")
        bl = self.black_level
        max_dn = 2 ** int(b) - 1
        if isinstance(bl, bool) or not isinstance(bl, (int, np.integer)) or not 0 <= bl < max_dn:
            raise PolnavError(f"black_level must be an integer in [0, {max_dn}) for {b} bits, got {bl!r}")
        _check_sensor(self.full_well_e, self.read_noise_e, self.extinction_ratio)

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_spec(cls, spec: SensorSpec, bit_depth: int = 8, black_level: int = 0) -> SensorModel:
        """From a camera file's ``sensor`` block plus its ``bit_depth`` and ``black_level``."""
        return cls(
            bit_depth=bit_depth,
            black_level=black_level,
            full_well_e=float(spec.full_well_e),
            read_noise_e=float(spec.read_noise_e),
            extinction_ratio=float(spec.extinction_ratio),
        )

    # -- derived numbers ------------------------------------------------------------------
    @property
    def max_dn(self) -> int:
        """Top code ``2^bit_depth - 1`` (saturation)."""
        return 2 ** int(self.bit_depth) - 1

    @property
    def gain_dn_per_e(self) -> float:
        """``(2^b - 1 - black_level) / full_well_e``."""
        return (self.max_dn - self.black_level) / float(self.full_well_e)

    @property
    def dtype(self) -> np.dtype:
        """``uint8`` for up to 8 bits, else ``uint16``."""
        return np.dtype(np.uint8 if self.bit_depth <= 8 else np.uint16)

    # -- forward --------------------------------------------------------------------------
    def expose(
        self,
        radiance: ArrayLike,
        exposure_e_per_unit: float,
        noise: str = "sensor",
        rng: np.random.Generator | int | None = None,
    ) -> NDArray:
        """Raw frame (``dtype``, same shape as ``radiance``) from a radiance image.

        ``electrons = radiance * exposure_e_per_unit`` (radiance >= 0, any units; the exposure
        says how many electrons one unit gives). ``noise="sensor"`` adds shot noise (Poisson;
        its Gaussian approximation above :data:`GAUSSIAN_SHOT_THRESHOLD_E` electrons) and
        Gaussian read noise of ``read_noise_e``, drawn from ``rng`` (a Generator or a seed;
        None for fresh entropy). ``noise="none"`` is deterministic: only quantization and
        saturation. Then ``DN = round(electrons * gain + black_level)`` clipped to
        ``[0, 2^b - 1]``.
        """
        L = np.asarray(radiance, dtype=np.float64)
        if not np.all(np.isfinite(L)) or np.any(L < 0):
            raise PolnavError("radiance must be finite and non-negative")
        k = float(exposure_e_per_unit)
        if not (np.isfinite(k) and k > 0):
            raise PolnavError(f"exposure_e_per_unit must be a positive number, got {exposure_e_per_unit!r}")
        if noise not in _NOISE_MODES:
            raise PolnavError(f"noise must be one of {_NOISE_MODES}, got {noise!r}")
        e = L * k
        if noise == "sensor":
            gen = np.random.default_rng(rng)
            e = np.array(e, copy=True)
            big = e > GAUSSIAN_SHOT_THRESHOLD_E
            small = ~big
            e[small] = gen.poisson(e[small])
            lam = e[big]
            e[big] = lam + np.sqrt(lam) * gen.standard_normal(lam.shape)
            if self.read_noise_e > 0:
                e = e + self.read_noise_e * gen.standard_normal(e.shape)
        dn = np.rint(e * self.gain_dn_per_e + self.black_level)
        return np.clip(dn, 0, self.max_dn).astype(self.dtype)

    # -- inverse --------------------------------------------------------------------------
    def to_signal(self, raw: ArrayLike) -> NDArray[np.float64]:
        """``DN - black_level`` as float64 (can be slightly negative in the dark)."""
        return np.asarray(raw, dtype=np.float64) - self.black_level

    def saturated(self, raw: ArrayLike) -> NDArray[np.bool_]:
        """True where a raw pixel sits at the top code ``2^b - 1`` (its value is a lower bound)."""
        return np.asarray(raw) >= self.max_dn

    def dn_noise_sigma(self, signal_dn: ArrayLike) -> NDArray[np.float64]:
        """Standard deviation in DN of a pixel whose mean signal (DN above black) is
        ``signal_dn``: ``sqrt(gain * signal + (gain * read_noise_e)^2 + 1/12)`` -- shot noise,
        read noise and the ADC's uniform quantization. Negative signals count as 0 shot noise.
        Use it (at the measured signal) to weight the Stokes / AoP estimators."""
        s = np.maximum(np.asarray(signal_dn, dtype=np.float64), 0.0)
        g = self.gain_dn_per_e
        out = np.sqrt(g * s + (g * self.read_noise_e) ** 2 + 1.0 / 12.0)
        return out[()] if out.ndim == 0 else out

    # -- normalized images (the thesis' [0, 1] scale) -------------------------------------
    def normalize(self, raw: ArrayLike) -> NDArray[np.float64]:
        """Raw frame to ``[0, 1]`` by its full scale: ``DN / (2^b - 1)`` (black level
        included, as MATLAB's ``im2double`` does). The scale of :func:`thesis_gaussian_noise`
        and :func:`thesis_speckle_noise`."""
        return np.asarray(raw, dtype=np.float64) / self.max_dn

    def from_normalized(self, img01: ArrayLike) -> NDArray:
        """Inverse of :meth:`normalize`: ``round(img01 * (2^b - 1))`` clipped, as ``dtype``."""
        x = np.asarray(img01, dtype=np.float64)
        if not np.all(np.isfinite(x)):
            raise PolnavError("a normalized image must be finite")
        return np.clip(np.rint(x * self.max_dn), 0, self.max_dn).astype(self.dtype)


# -- the thesis' noise (section 5.2.3) -------------------------------------------------------
def _check01(img01: ArrayLike) -> NDArray[np.float64]:
    x = np.asarray(img01, dtype=np.float64)
    if not np.all(np.isfinite(x)) or np.any(x < 0) or np.any(x > 1):
        raise PolnavError("the image must be scaled to [0, 1] (DN / (2^b - 1)), with finite values")
    return x


def thesis_gaussian_noise(
    img01: ArrayLike, mean: float = 0.0, var: float = 0.01, rng: np.random.Generator | int | None = None
) -> NDArray[np.float64]:
    """The thesis' Gaussian noise (its section 5.2.3): MATLAB ``imnoise(I, 'gaussian', mean, var)``,
    ``J = clip(I + mean + sqrt(var) * randn, 0, 1)``.

    Applied to each polarizer intensity image separately, on the raw frame normalized by its
    full scale (``DN / (2^b - 1)``, :meth:`SensorModel.normalize`). ``mean`` and ``var`` are
    in the units of that normalized image, and ``var`` is a variance, not a standard
    deviation (MATLAB's defaults: 0 and 0.01). Returns float64 in [0, 1].
    """
    x = _check01(img01)
    if not (np.isfinite(mean) and np.isfinite(var) and var >= 0):
        raise PolnavError(f"mean must be finite and var >= 0 (a variance), got mean={mean!r}, var={var!r}")
    gen = np.random.default_rng(rng)
    return np.clip(x + mean + np.sqrt(var) * gen.standard_normal(x.shape), 0.0, 1.0)


def thesis_speckle_noise(
    img01: ArrayLike, var: float = 0.05, rng: np.random.Generator | int | None = None
) -> NDArray[np.float64]:
    """The thesis' speckle (multiplicative) noise (its section 5.2.3): MATLAB
    ``imnoise(I, 'speckle', var)``, ``J = clip(I + n I, 0, 1)`` with ``n`` uniform of mean 0
    and variance ``var`` (``n = sqrt(12 var) (rand - 0.5)``).

    Applied to each polarizer intensity image separately, on the raw frame normalized by its
    full scale (``DN / (2^b - 1)``, :meth:`SensorModel.normalize`); ``var`` is a variance
    (dimensionless, relative to the intensity), not a standard deviation (MATLAB's default:
    0.05). Returns float64 in [0, 1].
    """
    x = _check01(img01)
    if not (np.isfinite(var) and var >= 0):
        raise PolnavError(f"var must be >= 0 (a variance), got {var!r}")
    gen = np.random.default_rng(rng)
    n = np.sqrt(12.0 * var) * (gen.random(x.shape) - 0.5)
    return np.clip(x + n * x, 0.0, 1.0)
