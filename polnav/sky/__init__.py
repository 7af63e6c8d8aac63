"""Sky models (NED directions, the sun as a unit NED vector): the Rayleigh sky and the thesis'
formulas for it (:mod:`~polnav.sky.rayleigh`), the four-neutral-point sky
(:mod:`~polnav.sky.berry`), clouds, an unpolarized sky, the CIE luminance models and the ground
(:mod:`~polnav.sky.model`)."""

from polnav.sky.berry import BerrySky
from polnav.sky.clouds import CloudySky
from polnav.sky.model import Ground, SkyModel, SkyRadiance, sky_and_ground
from polnav.sky.rayleigh import RayleighSky, thesis_aop, thesis_dop, thesis_incident_stokes
from polnav.sky.unpolarized import UnpolarizedSky

__all__ = [
    "BerrySky",
    "CloudySky",
    "Ground",
    "RayleighSky",
    "SkyModel",
    "SkyRadiance",
    "UnpolarizedSky",
    "sky_and_ground",
    "thesis_aop",
    "thesis_dop",
    "thesis_incident_stokes",
]
