"""The Rayleigh single-scattering sky, and the thesis' own formulas for it.

Vector form (docs/conventions.md): the E-vector along ``s x d``, the degree of polarization
``p = p_max sin^2 g / (1 + cos^2 g)`` with ``g`` the scattering angle between ``s`` and ``d``.

The thesis (Shabayek 2012, ch. 3 and 4) writes the same pattern in spherical coordinates:
the angle of polarization ``alpha`` in the local frame of the sky point (eq. 3.1 in vector
form, eq. 3.2 in closed form), the DoP (eq. 4.20) and the incident Stokes (eq. 4.21).
The local frame used here, fixed by docs/conventions.md ("alpha is 0 on the solar-antisolar
meridian"): ``R`` the horizontal unit tangent toward increasing azimuth (north toward east) and
``B`` the unit tangent toward the zenith; ``alpha`` is the angle of ``E`` from ``R`` toward ``B``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.geometry import wrap_axial
from polnav.sky.luminance import check_sky_parameters, chord_angle, luminance_at, relative_luminance
from polnav.sky.model import (
    SkyModel,
    SkyRadiance,
    ViewFrames,
    check_directions,
    check_sun,
    cross_e_stokes,
    rayleigh_dop,
    rayleigh_e_vector,
)

__all__ = [
    "RayleighSky",
    "thesis_aop",
    "thesis_aop_vector",
    "thesis_dop",
    "thesis_incident_stokes",
    "thesis_local_frame",
]


@dataclass(frozen=True)
class RayleighSky(SkyModel):
    """Single-scattering Rayleigh sky with maximum DoP ``dop_max`` (clear skies: 0.6 to 0.8)
    and a luminance model from :mod:`polnav.sky.luminance`."""

    dop_max: float = 0.75
    luminance: str = "cie_clear"

    def __post_init__(self) -> None:
        check_sky_parameters(self.dop_max, self.luminance)

    def evaluate(self, dirs_ned: ArrayLike, sun_ned: ArrayLike) -> SkyRadiance:
        d, s = check_directions(dirs_ned, sun_ned)
        return SkyRadiance(
            rayleigh_e_vector(d, s),
            rayleigh_dop(d @ s, self.dop_max),
            relative_luminance(self.luminance, d, s),
        )

    def frame_stokes(self, views: ViewFrames, sun_ned: ArrayLike) -> NDArray:
        """:meth:`SkyModel.frame_stokes` in closed form, from the sun's components in each view's
        frame ``(d, x, y)``, ``s = c d + sx x + sy y``: the E-vector is along ``s x d`` and
        ``p / |s x d|^2 = p_max / (1 + c^2)`` (eq. 4.20), so
        :func:`~polnav.sky.model.cross_e_stokes` with ``v = s``, ``k = I p_max / (1 + c^2)`` (no
        special case at the sun); the angle from the sun from the chord
        ``|d - s|^2 = (1 - c)^2 + sx^2 + sy^2``."""
        s_ned = check_sun(sun_ned)
        s = views.in_frame(s_ned)
        c, sx, sy = views.d @ s, views.x @ s, views.y @ s
        chord2 = 1.0 - c
        chord2 *= chord2
        chord2 += sx * sx
        chord2 += sy * sy
        intensity = luminance_at(self.luminance, views.d @ views.in_frame([0.0, 0.0, -1.0]), chord_angle(chord2), c,
                                 s_ned)
        k = c * c
        k += 1.0
        np.divide(intensity, k, out=k)
        k *= self.dop_max
        return cross_e_stokes(sx, sy, intensity, k)


def thesis_local_frame(zenith_rad: ArrayLike, azimuth_rad: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """``(C, R, B)`` at sky points, NED: ``C`` the view direction, ``R`` the horizontal tangent
    toward increasing azimuth, ``B`` the tangent toward the zenith (both perpendicular to C)."""
    z, a = np.broadcast_arrays(np.asarray(zenith_rad, float), np.asarray(azimuth_rad, float))
    sz, cz, sa, ca = np.sin(z), np.cos(z), np.sin(a), np.cos(a)
    C = np.stack([sz * ca, sz * sa, -cz], -1)
    R = np.stack([-sa, ca, np.zeros_like(a)], -1)
    B = np.stack([-cz * ca, -cz * sa, -sz], -1)
    return C, R, B


def thesis_aop_vector(zenith_rad: ArrayLike, azimuth_rad: ArrayLike, sun_zenith_rad: ArrayLike, sun_azimuth_rad: ArrayLike) -> NDArray:
    """Thesis eq. 3.1 (vector form): ``E = S x C``, ``alpha = arctan((E.B) / (E.R))`` in (-pi/2, pi/2]."""
    C, R, B = thesis_local_frame(zenith_rad, azimuth_rad)
    S, _, _ = thesis_local_frame(sun_zenith_rad, sun_azimuth_rad)
    E = np.cross(S, C)
    return wrap_axial(np.arctan2(np.sum(E * B, -1), np.sum(E * R, -1)))


def thesis_aop(zenith_rad: ArrayLike, azimuth_rad: ArrayLike, sun_zenith_rad: ArrayLike, sun_azimuth_rad: ArrayLike) -> NDArray:
    """Thesis eq. 3.2, the AoP of the Rayleigh sky in closed form, radians in (-pi/2, pi/2]:

    ``alpha = arctan( sin(zs) sin(a - as) / (sin z cos zs - cos z sin zs cos(a - as)) )``

    with ``z, a`` the zenith angle and azimuth of the sky point and ``zs, as`` the sun's (any
    common azimuth origin, so the thesis' east-to-north azimuths work unchanged as long as both
    use them and both increase the same way). 0 on the solar-antisolar meridian.
    """
    z, a, zs, as_ = (np.asarray(x, float) for x in (zenith_rad, azimuth_rad, sun_zenith_rad, sun_azimuth_rad))
    num = np.sin(zs) * np.sin(a - as_)
    den = np.sin(z) * np.cos(zs) - np.cos(z) * np.sin(zs) * np.cos(a - as_)
    with np.errstate(divide="ignore", invalid="ignore"):
        return wrap_axial(np.arctan(num / den))


def thesis_dop(zenith_rad: ArrayLike, azimuth_rad: ArrayLike, sun_zenith_rad: ArrayLike, sun_azimuth_rad: ArrayLike,
               dop_max: float = 1.0) -> NDArray:
    """Thesis eq. 4.20: ``p = p_max sin^2 g / (1 + cos^2 g)``,
    ``cos g = cos z cos zs + sin z sin zs cos(a - as)``."""
    z, a, zs, as_ = (np.asarray(x, float) for x in (zenith_rad, azimuth_rad, sun_zenith_rad, sun_azimuth_rad))
    cos_g = np.cos(z) * np.cos(zs) + np.sin(z) * np.sin(zs) * np.cos(a - as_)
    return rayleigh_dop(cos_g, dop_max)


def thesis_incident_stokes(zenith_rad: ArrayLike, azimuth_rad: ArrayLike, sun_zenith_rad: ArrayLike,
                           sun_azimuth_rad: ArrayLike,
                           dop_max: float = 1.0, intensity: ArrayLike = 1.0) -> NDArray:
    """Thesis eq. 4.21: incident Stokes ``[I, I p cos 2 alpha, I p sin 2 alpha]`` in the local
    frame ``(R, B)`` of the sky point, shape ``(..., 3)``."""
    alpha = thesis_aop(zenith_rad, azimuth_rad, sun_zenith_rad, sun_azimuth_rad)
    p = thesis_dop(zenith_rad, azimuth_rad, sun_zenith_rad, sun_azimuth_rad, dop_max)
    i = np.broadcast_to(np.asarray(intensity, float), alpha.shape)
    return np.stack([i, i * p * np.cos(2 * alpha), i * p * np.sin(2 * alpha)], -1)
