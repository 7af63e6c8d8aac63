"""Sky intensity (luminance) distributions, relative to the zenith.

- ``"uniform"``: 1 everywhere, as the thesis' simulations assume.
- ``"cie_clear"``: the CIE standard general sky, type 12 "standard clear sky, low turbidity"
  (ISO 15469:2004 / CIE S 011), which brightens toward the sun and toward the horizon:
  ``L/Lz = f(g) phi(z) / (f(zs) phi(0))`` with gradation ``phi(z) = 1 + a exp(b / cos z)``
  and indicatrix ``f(g) = 1 + c (exp(d g) - exp(d pi/2)) + e cos^2 g``,
  ``(a, b, c, d, e) = (-1, -0.32, 10, -3, 0.45)``; ``z`` is the view zenith angle (clamped to
  the horizon), ``g`` the angle from the sun, ``zs`` the sun zenith angle.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError

__all__ = ["check_sky_parameters", "chord_angle", "luminance_at", "relative_luminance",
           "twilight_factor"]

LUMINANCE_MODELS = ("uniform", "cie_clear")
_CIE12 = (-1.0, -0.32, 10.0, -3.0, 0.45)


def _gradation(cos_z: NDArray, a: float, b: float) -> NDArray:
    with np.errstate(divide="ignore", over="ignore"):
        return 1.0 + a * np.exp(b / np.maximum(cos_z, 1e-9))


def _indicatrix(g: NDArray, cos_g: NDArray, c: float, d: float, e: float) -> NDArray:
    return 1.0 + c * (np.exp(d * g) - math.exp(d * np.pi / 2)) + e * (cos_g * cos_g)


def check_sky_parameters(dop_max: float, luminance: str) -> None:
    """The checks every clear-sky model shares: ``dop_max`` in [0, 1], a known luminance model."""
    if not 0.0 <= dop_max <= 1.0:
        raise PolnavError(f"dop_max must be in [0, 1], got {dop_max}")
    if luminance not in LUMINANCE_MODELS:
        raise PolnavError(f"unknown luminance model {luminance!r}; choose one of {LUMINANCE_MODELS}")


def twilight_factor(sun_elevation_rad: float) -> float:
    """1 with the sun above the horizon, ``10^(elevation / 2.5 deg)`` below it."""
    return float(10.0 ** (min(np.rad2deg(sun_elevation_rad), 0.0) / 2.5))


def chord_angle(chord2: NDArray) -> NDArray:
    """The angle ``2 asin(h / 2)`` (radians) between unit vectors from their squared chord
    ``h^2 = |d - s|^2``, in its dtype, overwriting it: accurate near 0, where ``arccos(d.s)``
    loses half the digits (a float32 ``d.s`` would put the sun's own pixel 1e-3 off)."""
    np.sqrt(chord2, out=chord2)
    chord2 *= 0.5
    np.minimum(chord2, 1.0, out=chord2)
    np.arcsin(chord2, out=chord2)
    chord2 *= 2.0
    return chord2


def relative_luminance(model: str, dirs_ned: NDArray, sun_ned: NDArray) -> NDArray[np.float64]:
    """Sky luminance along unit NED directions relative to the zenith of a daylight sky, for
    unit ``sun_ned`` (times :func:`twilight_factor`)."""
    g = chord_angle(np.sum((dirs_ned - sun_ned) ** 2, axis=-1))
    return luminance_at(model, -dirs_ned[:, 2], g, dirs_ned @ sun_ned, sun_ned)


def luminance_at(model: str, cos_view_zenith: NDArray, sun_angle_rad: NDArray, cos_sun_angle: NDArray,
                 sun_ned: NDArray) -> NDArray:
    """:func:`relative_luminance` from the cosine of the view zenith angle (``-d_z``), the angle
    ``g`` from the sun (:func:`chord_angle`) and its cosine (``d.s``), in their dtype (float32 or
    float64)."""
    night = twilight_factor(np.arcsin(np.clip(-sun_ned[2], -1.0, 1.0)))
    if model == "uniform":
        return np.full(cos_sun_angle.shape, night, dtype=cos_sun_angle.dtype)
    check_sky_parameters(0.0, model)
    a, b, c, d, e = _CIE12
    cos_z = np.clip(cos_view_zenith, 0.0, 1.0)
    cos_zs = float(np.clip(-sun_ned[2], -1.0, 1.0))
    zenith = float(_indicatrix(np.arccos(cos_zs), cos_zs, c, d, e) * _gradation(np.array(1.0), a, b))
    out = _indicatrix(sun_angle_rad, cos_sun_angle, c, d, e)
    out *= _gradation(cos_z, a, b)
    out *= night / zenith
    return out
