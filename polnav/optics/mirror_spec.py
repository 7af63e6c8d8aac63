"""A catadioptric camera's mirror as plain immutable data: its shape, the shape's parameters
and the complex refractive index of its surface (thesis appendix B and ch. 4)."""

from __future__ import annotations

from dataclasses import dataclass

from polnav.errors import PolnavError
from polnav.optics.fresnel import ALUMINIUM_INDEX, check_index

__all__ = ["MIRROR_PARAMETERS", "MIRROR_SHAPES", "MirrorSpec"]

#: The mirror shapes of the thesis (appendix B) and the parameters each takes.
MIRROR_SHAPES: dict[str, dict[str, tuple[str, ...]]] = {
    "spherical": {"required": ("R_m",), "optional": ("rim_m",)},
    "uniform": {"required": ("R_m", "tmax_deg"), "optional": ()},
    "parabolic": {"required": ("R_m", "h_m"), "optional": ()},
    "hyperbolic": {"required": ("R_m", "h_m", "e"), "optional": ()},
}
#: Every shape parameter a :class:`MirrorSpec` has, in file order.
MIRROR_PARAMETERS: tuple[str, ...] = ("R_m", "h_m", "e", "tmax_deg", "rim_m")


@dataclass(frozen=True)
class MirrorSpec:
    """A convex mirror of revolution, dome up, metres and degrees
    (:mod:`polnav.optics.mirrors`). ``R_m`` is the rim radius, except for ``spherical`` where it
    is the sphere's radius and the rim is at ``rim_m`` (default: ``R_m``, a hemisphere). ``h_m``
    is the apex height above the rim plane (``parabolic``, ``hyperbolic``), ``e`` the
    eccentricity (``hyperbolic``), ``tmax_deg`` the normal's zenith angle at the rim
    (``uniform``). Parameters a shape does not take are None (:data:`MIRROR_SHAPES`). ``index``
    is the surface's complex refractive index ``n + ik`` (default aluminium).

    Checks the shape and which parameters are given; their values are checked by the mirror
    they build (:func:`~polnav.optics.mirrors.mirror_from_spec`)."""

    shape: str
    R_m: float
    h_m: float | None = None
    e: float | None = None
    tmax_deg: float | None = None
    rim_m: float | None = None
    index: complex = ALUMINIUM_INDEX

    def __post_init__(self) -> None:
        if not isinstance(self.shape, str) or self.shape not in MIRROR_SHAPES:
            raise PolnavError(f"mirror shape must be one of {', '.join(MIRROR_SHAPES)}, got {self.shape!r}")
        need = MIRROR_SHAPES[self.shape]
        takes = need["required"] + need["optional"]
        for k in MIRROR_PARAMETERS:
            v = getattr(self, k)
            if k in need["required"] and v is None:
                raise PolnavError(f"a {self.shape} mirror needs the parameter {k} (its parameters: {', '.join(takes)})")
            if k not in takes and v is not None:
                raise PolnavError(f"{k} is not a parameter of a {self.shape} mirror (its parameters: "
                                  f"{', '.join(takes)})")
        object.__setattr__(self, "index", complex(check_index(self.index)))
