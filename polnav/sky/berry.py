"""The Berry-Dennis-Lee sky: Rayleigh's two neutral points each split in two.

M. V. Berry, M. R. Dennis, R. L. Lee Jr., "Polarization singularities in the clear sky",
New J. Phys. 6, 162 (2004). In stereographic coordinates ``zeta = tan(z/2) exp(i (a - a_sun))``
(``z`` view zenith angle, ``a`` azimuth, the zenith at 0) the Rayleigh pattern is
``w_R ~ -(zeta - zeta_s)^2 (zeta - zeta_a)^2`` with ``arg w = 2 x`` (``x`` the E-vector
angle in the projected plane); its two +1 singularities (sun, anti-sun) split into four +1/2
singularities on the solar meridian: Babinet and Brewster at ``delta`` above and below the
sun, Arago and the fourth point at ``delta`` above and below the anti-sun:

``w_B = w_R (zeta - A1)(zeta - A2)(zeta - B1)(zeta - B2) / ((zeta - zeta_s)^2 (zeta - zeta_a)^2)``.

The E-vector is the Rayleigh one turned about the view direction by half ``arg(w_B / w_R)``
(exactly Berry's orientation field; the projection is conformal). For the degree of
polarization polnav uses ``p = min(p_max, p_R |w_B / w_R|)``, which vanishes at the four
points, is Rayleigh's far from them and reduces to it as ``delta -> 0`` (this DoP is our
choice, not the paper's). Between Babinet and Brewster (and Arago and the fourth point) the
E-vector lies in the scattering plane: the "negative polarization" of real skies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from polnav.errors import PolnavError
from polnav.geometry import rotate_about_axis, zenith_azimuth_ned
from polnav.sky.luminance import check_sky_parameters, relative_luminance
from polnav.sky.model import (
    SkyModel,
    SkyRadiance,
    check_directions,
    rayleigh_dop,
    rayleigh_e_vector,
)

__all__ = ["BerrySky", "berry_ratio"]


def berry_ratio(dirs_ned: np.ndarray, sun_ned: np.ndarray, separation_rad: float) -> np.ndarray:
    """``w_B / w_R`` at unit view directions (complex, shape (N,)).

    Written with the anti-sun pair in reciprocal form, ``(1 - zeta/B)/(1 - zeta/zeta_a)``,
    so that a neutral point passing through the nadir (``zeta = inf``) stays continuous.
    """
    z, a = zenith_azimuth_ned(dirs_ned)
    zs, as_ = zenith_azimuth_ned(sun_ned)
    zeta = np.tan(z / 2) * np.exp(1j * (a - as_))
    t0 = np.tan(zs / 2)
    tm, tp = np.tan((zs - separation_rad) / 2), np.tan((zs + separation_rad) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        sun_pair = (zeta - tm) * (zeta - tp) / (zeta - t0) ** 2
        anti_pair = (1 + zeta * tm) * (1 + zeta * tp) / (1 + zeta * t0) ** 2
        r = sun_pair * anti_pair
    return np.where(np.isfinite(r), r, 1.0 + 0j)


@dataclass(frozen=True)
class BerrySky(SkyModel):
    """Four-neutral-point clear sky; ``separation_deg`` is the angle of each neutral point from
    the sun or anti-sun (about 15 deg in clear air; 0 gives the Rayleigh sky)."""

    separation_deg: float = 15.0
    dop_max: float = 0.75
    luminance: str = "cie_clear"

    def __post_init__(self) -> None:
        if not 0.0 <= self.separation_deg < 45.0:
            raise PolnavError(f"separation_deg must be in [0, 45), got {self.separation_deg}")
        check_sky_parameters(self.dop_max, self.luminance)

    def evaluate(self, dirs_ned: ArrayLike, sun_ned: ArrayLike) -> SkyRadiance:
        d, s = check_directions(dirs_ned, sun_ned)
        ratio = berry_ratio(d, s, np.deg2rad(self.separation_deg))
        # A turn by +x in the stereographic plane (north toward east) is a turn by -x about d.
        e = rotate_about_axis(rayleigh_e_vector(d, s), d, -0.5 * np.angle(ratio))
        p = np.minimum(self.dop_max, rayleigh_dop(d @ s, self.dop_max) * np.abs(ratio))
        return SkyRadiance(e, p, relative_luminance(self.luminance, d, s))
