"""Compass: from a polarization image to the sun direction, roll/pitch and heading.

- :func:`estimate_sun_vector`: the sun axis in the camera frame with its covariance (robust
  maximum likelihood on ``E . s = 0``), or an explicit "no fix";
- :func:`resolve_sun`: sun or anti-sun; :func:`estimate_roll_pitch`: the horizon found by
  polarization; :func:`heading_from_sun`: heading from the sun in body and the ephemeris;
- :func:`observe_exposure`: all of it on one exposure, as a :class:`CompassFix` that gives the
  filter's typed observations; :func:`sun_crlb`, :func:`heading_crlb`: the Cramer-Rao bounds.
"""

from polnav.compass.ambiguity import SunChoice, resolve_sun, up_in_camera
from polnav.compass.crlb import heading_crlb, sun_crlb
from polnav.compass.exposure import CompassFix, Ephemeris, observe_exposure
from polnav.compass.heading import NIGHT_ELEVATION_DEG, HeadingFix, heading_from_sun
from polnav.compass.horizon import HorizonFix, estimate_roll_pitch
from polnav.compass.sun_vector import SunFix, SunFixQuality, estimate_sun_vector

__all__ = [
    "NIGHT_ELEVATION_DEG",
    "CompassFix",
    "Ephemeris",
    "HeadingFix",
    "HorizonFix",
    "SunChoice",
    "SunFix",
    "SunFixQuality",
    "estimate_roll_pitch",
    "estimate_sun_vector",
    "heading_crlb",
    "heading_from_sun",
    "observe_exposure",
    "resolve_sun",
    "sun_crlb",
    "up_in_camera",
]
