"""Solar position (the NREL Solar Position Algorithm, vectorized; :mod:`polnav.sun.spa`) and
Delta T (:mod:`polnav.sun.delta_t`). The sun vector in NED is ``solar_position(...).sun_ned``."""

from polnav.sun.delta_t import delta_t_espenak_meeus
from polnav.sun.spa import SPA_ATMOS_REFRACT_DEG, SUN_RADIUS_DEG, SolarPosition, solar_position

__all__ = ["SPA_ATMOS_REFRACT_DEG", "SUN_RADIUS_DEG", "SolarPosition", "delta_t_espenak_meeus", "solar_position"]
