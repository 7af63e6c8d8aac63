"""Optics of the catadioptric sensor (thesis ch. 4): Fresnel reflection on a medium of complex
refractive index (:mod:`polnav.optics.fresnel`), the Mueller calculus of the mirror and the
inversion of the reflected Stokes vector to the incident one (:mod:`polnav.optics.mueller`),
unpolarized reflection (:mod:`polnav.optics.unpolarized`), and the four mirrors of the thesis
(:mod:`polnav.optics.mirror_spec`, :mod:`polnav.optics.mirrors`)."""

from polnav.optics.fresnel import ALUMINIUM_INDEX, fresnel_coefficients, fresnel_reflectance
from polnav.optics.mirror_spec import MIRROR_SHAPES, MirrorSpec
from polnav.optics.mirrors import (
    HyperbolicMirror,
    Mirror,
    ParabolicMirror,
    SphericalMirror,
    UniformMirror,
    mirror_from_spec,
)
from polnav.optics.mueller import (
    incident_from_reflected,
    linear_transfer,
    linear_transfer_inverse,
    reflected_stokes,
    specular_reflection,
)
from polnav.optics.unpolarized import (
    incidence_from_unpolarized_dop,
    max_unpolarized_dop,
    unpolarized_reflection_dop,
)

__all__ = [
    "ALUMINIUM_INDEX",
    "MIRROR_SHAPES",
    "HyperbolicMirror",
    "Mirror",
    "MirrorSpec",
    "ParabolicMirror",
    "SphericalMirror",
    "UniformMirror",
    "fresnel_coefficients",
    "fresnel_reflectance",
    "incidence_from_unpolarized_dop",
    "incident_from_reflected",
    "linear_transfer",
    "linear_transfer_inverse",
    "max_unpolarized_dop",
    "mirror_from_spec",
    "reflected_stokes",
    "specular_reflection",
    "unpolarized_reflection_dop",
]
