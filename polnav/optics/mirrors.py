"""The four convex mirrors of the thesis' catadioptric sensor (Shabayek 2012, appendix B).

Each mirror is a surface of revolution, dome up, described by its profile ``f(r)``: the height
(metres) of the surface above the plane of its rim, at distance ``r`` (metres) from the axis;
``f`` decreases from the apex (``r = 0``) to the rim (``r = R``, ``f(R) = 0``).

**Mirror frame** (right-handed, the OpenCV frame of a telecentric camera looking down the
axis, :mod:`polnav.camera.catadioptric`): ``x``, ``y`` in the rim plane, ``z`` along the axis
pointing *down*, from the camera into the mirror. A surface point at ``(x, y)`` has the polar
angle ``psi = atan2(y, x)`` and the outward unit normal
``n = (sin theta cos psi, sin theta sin psi, -cos theta)``, whose zenith angle from the axis is
``theta = -atan f'(r)`` (:meth:`Mirror.normal_zenith`). A viewing ray travelling along ``+z``
(the telecentric camera's) meets the surface at incidence angle ``theta`` and is reflected
into ``d = (sin 2theta cos psi, sin 2theta sin psi, -cos 2theta)``: the sky direction seen at
that point, ``2 theta`` from the upward axis ``-z`` at azimuth ``psi``
(:meth:`Mirror.sky_directions`).

* :class:`UniformMirror` -- ``theta = k r``: the sky zenith angle ``2 k r`` is linear in radius.
* :class:`SphericalMirror` -- a cap of a sphere (the thesis': a hemisphere).
* :class:`ParabolicMirror` -- ``f = h (1 - r^2 / R^2)``.
* :class:`HyperbolicMirror` -- one sheet of a hyperboloid of eccentricity ``e``.
* :func:`mirror_from_spec` -- the mirror a :class:`~polnav.optics.mirror_spec.MirrorSpec` describes.

For all four, ``theta(r)`` increases strictly on ``[0, R]`` (the surfaces are convex), so
:meth:`Mirror.radius_of_normal_zenith` inverts it in closed form. Everything is vectorized;
radii outside ``[0, R]`` and angles outside ``[0, theta(R)]`` give NaN, never an exception.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.checks import number
from polnav.errors import PolnavError
from polnav.optics.fresnel import ALUMINIUM_INDEX
from polnav.optics.mirror_spec import MIRROR_PARAMETERS, MirrorSpec

__all__ = [
    "HyperbolicMirror",
    "Mirror",
    "ParabolicMirror",
    "SphericalMirror",
    "UniformMirror",
    "mirror_from_spec",
]


class Mirror(ABC):
    """A convex (dome-up) mirror of revolution with rim radius :attr:`rim_radius_m`.

    Subclasses give the profile, its slope, ``theta(r)`` and its inverse on ``[0, R]``; this
    class adds the domain checks, the normals and the reflected sky directions. Immutable.
    """

    _R: float

    # -- description ---------------------------------------------------------------------
    @property
    def rim_radius_m(self) -> float:
        """Radius ``R`` of the rim (metres): the mirror is the disk ``r <= R``."""
        return self._R

    @property
    def max_normal_zenith_rad(self) -> float:
        """``theta(R)``: the normal's zenith angle (= the incidence angle of the vertical
        viewing ray) at the rim, the largest on the mirror."""
        return float(self._theta(np.array(self._R)))

    @property
    def max_sky_zenith_rad(self) -> float:
        """``2 theta(R)``: the largest sky zenith angle (from the mirror axis) the mirror shows."""
        return 2.0 * self.max_normal_zenith_rad

    @abstractmethod
    def to_spec(self, index: complex = ALUMINIUM_INDEX) -> MirrorSpec:
        """The :class:`~polnav.optics.mirror_spec.MirrorSpec` of this mirror (angles in degrees)
        with a surface of complex refractive index ``index``."""

    def __eq__(self, other: object) -> bool:
        if other.__class__ is not self.__class__:
            return NotImplemented
        return self.to_spec() == other.to_spec()

    def __hash__(self) -> int:
        return hash(self.to_spec())

    def __repr__(self) -> str:
        s = self.to_spec()
        params = ", ".join(f"{k}={getattr(s, k)!r}" for k in MIRROR_PARAMETERS if getattr(s, k) is not None)
        return f"{type(self).__name__}({params})"

    # -- profile -------------------------------------------------------------------------
    def profile(self, r: ArrayLike) -> NDArray[np.float64]:
        """Height ``f(r)`` (metres) above the rim plane at radius ``r`` (metres); NaN outside
        ``[0, R]``. ``f(R) = 0``, ``f(0)`` is the apex height."""
        r, ok = self._radius(r)
        return np.where(ok, self._f(np.where(ok, r, 0.0)), np.nan)

    def slope(self, r: ArrayLike) -> NDArray[np.float64]:
        """``f'(r)`` (dimensionless, <= 0); NaN outside ``[0, R]``."""
        r, ok = self._radius(r)
        return np.where(ok, self._df(np.where(ok, r, 0.0)), np.nan)

    def normal_zenith(self, r: ArrayLike) -> NDArray[np.float64]:
        """``theta(r) = -atan f'(r)`` (radians): the zenith angle of the outward normal from
        the mirror axis, which is also the incidence angle of a viewing ray parallel to the
        axis. 0 at the apex, increasing to :attr:`max_normal_zenith_rad`; NaN outside ``[0, R]``."""
        r, ok = self._radius(r)
        return np.where(ok, self._theta(np.where(ok, r, 0.0)), np.nan)

    #: The incidence angle of the vertical viewing ray equals the normal's zenith angle.
    incidence_angle = normal_zenith

    def sky_zenith(self, r: ArrayLike) -> NDArray[np.float64]:
        """``2 theta(r)``: zenith angle (from the mirror axis, upward) of the sky direction
        reflected into a viewing ray parallel to the axis at radius ``r``; NaN outside ``[0, R]``."""
        return 2.0 * self.normal_zenith(r)

    def radius_of_normal_zenith(self, theta_rad: ArrayLike) -> NDArray[np.float64]:
        """The inverse of :meth:`normal_zenith`: the radius (metres) where the normal is
        ``theta`` from the axis; NaN for ``theta`` outside ``[0, max_normal_zenith_rad]``."""
        t = np.asarray(theta_rad, dtype=np.float64)
        tmax = self.max_normal_zenith_rad
        with np.errstate(invalid="ignore"):
            ok = (t >= 0) & (t <= tmax * (1 + 1e-13))
        tt = np.where(ok, np.minimum(t, tmax), 0.0)
        r = np.minimum(self._radius_of_theta(tt), self._R)
        return np.where(ok, r, np.nan)

    # -- vectors in the mirror frame -----------------------------------------------------
    def normals(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Outward unit normals ``S + (3,)`` at surface points above ``(x, y)`` (metres, any
        broadcastable shape ``S``), mirror frame (``z`` down the axis):
        ``(sin theta cos psi, sin theta sin psi, -cos theta)``; NaN off the mirror. On the axis
        ``psi = 0`` (the normal is ``-z`` there anyway)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        th = self.normal_zenith(np.hypot(x, y))
        psi = np.arctan2(y, x)
        st = np.sin(th)
        return np.stack([st * np.cos(psi), st * np.sin(psi), -np.cos(th)], axis=-1)

    def sky_directions(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Unit sky directions ``S + (3,)`` (mirror frame, pointing toward the source) that the
        mirror reflects at ``(x, y)`` into a viewing ray along ``+z``: the viewing ray
        reflected about the normal, ``(sin 2theta cos psi, sin 2theta sin psi, -cos 2theta)``;
        NaN off the mirror."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        th2 = self.sky_zenith(np.hypot(x, y))
        psi = np.arctan2(y, x)
        s = np.sin(th2)
        return np.stack([s * np.cos(psi), s * np.sin(psi), -np.cos(th2)], axis=-1)

    # -- for subclasses ------------------------------------------------------------------
    def _radius(self, r: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        r = np.asarray(r, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            ok = (r >= 0) & (r <= self._R)
        return r, ok

    @abstractmethod
    def _f(self, r: NDArray) -> NDArray:
        """Profile on ``[0, R]``."""

    @abstractmethod
    def _df(self, r: NDArray) -> NDArray:
        """Slope on ``[0, R]``."""

    @abstractmethod
    def _theta(self, r: NDArray) -> NDArray:
        """``-atan f'`` on ``[0, R]`` (in a form accurate near the axis)."""

    @abstractmethod
    def _radius_of_theta(self, theta: NDArray) -> NDArray:
        """Inverse of ``_theta`` on ``[0, theta(R)]``."""


class UniformMirror(Mirror):
    """The thesis' "uniform" mirror: the normal zenith angle grows linearly with radius,
    ``theta = k r`` with ``k = tmax / R``, so the sky zenith angle seen at radius ``r`` is
    ``2 k r`` (uniform angular resolution). Profile ``f(r) = (ln cos(k r) - ln cos(tmax)) / k``
    (``f' = -tan(k r)``, ``f(R) = 0``).

    ``tmax_rad`` in ``(0, pi/2)``: the normal's zenith angle at the rim (the mirror shows the sky
    to ``2 tmax`` from its axis); ``R_m > 0`` the rim radius in metres.
    """

    def __init__(self, tmax_rad: float, R_m: float):
        self._R = _positive(R_m, "uniform mirror rim radius R_m (metres)")
        t = number(tmax_rad, "uniform mirror tmax_rad")
        if not 0 < t < math.pi / 2:
            raise PolnavError(
                f"uniform mirror tmax_rad (normal zenith angle at the rim) must be in (0, pi/2) radians, "
                f"got {tmax_rad!r} ({math.degrees(t):.6g} deg)"
            )
        self._tmax = t
        self._k = t / self._R

    @property
    def tmax_rad(self) -> float:
        """The normal zenith angle at the rim (radians)."""
        return self._tmax

    def to_spec(self, index: complex = ALUMINIUM_INDEX) -> MirrorSpec:
        return MirrorSpec(shape="uniform", R_m=self._R, tmax_deg=math.degrees(self._tmax), index=index)

    def _f(self, r):
        return (np.log(np.cos(self._k * r)) - math.log(math.cos(self._tmax))) / self._k

    def _df(self, r):
        return -np.tan(self._k * r)

    def _theta(self, r):
        return self._k * r

    def _radius_of_theta(self, theta):
        return theta / self._k


class SphericalMirror(Mirror):
    """A cap of a sphere of radius ``R_m``, centred on the axis: ``f(r) = sqrt(R^2 - r^2) -
    sqrt(R^2 - rim^2)``, ``theta = asin(r / R)``.

    ``rim_m`` is the rim radius, at most ``R_m``; by default ``R_m``: the thesis' mirror, a
    hemisphere whose rim is the sphere's equator (``theta`` reaches 90 deg there, a grazing
    reflection: the hemisphere shows the whole sphere of directions, the camera's own
    direction at the rim). A smaller rim is a shallower cap.
    """

    def __init__(self, R_m: float, rim_m: float | None = None):
        self._Rs = _positive(R_m, "spherical mirror radius R_m (metres)")
        if rim_m is None:
            self._R = self._Rs
        else:
            self._R = _positive(rim_m, "spherical mirror rim radius rim_m (metres)")
            if self._R > self._Rs:
                raise PolnavError(
                    f"spherical mirror rim radius rim_m = {rim_m!r} m must not exceed the sphere radius "
                    f"R_m = {R_m!r} m (the rim of a hemisphere is the sphere's equator)"
                )
        self._hemisphere = rim_m is None or self._R == self._Rs
        self._f_rim = 0.0 if self._hemisphere else math.sqrt(self._Rs**2 - self._R**2)

    @property
    def sphere_radius_m(self) -> float:
        """Radius of the sphere (metres)."""
        return self._Rs

    def to_spec(self, index: complex = ALUMINIUM_INDEX) -> MirrorSpec:
        return MirrorSpec(shape="spherical", R_m=self._Rs, rim_m=None if self._hemisphere else self._R, index=index)

    def _f(self, r):
        return np.sqrt(np.maximum((self._Rs - r) * (self._Rs + r), 0.0)) - self._f_rim

    def _df(self, r):
        with np.errstate(divide="ignore"):
            return -r / np.sqrt(np.maximum((self._Rs - r) * (self._Rs + r), 0.0))

    def _theta(self, r):
        return np.arcsin(np.clip(r / self._Rs, 0.0, 1.0))

    def _radius_of_theta(self, theta):
        return self._Rs * np.sin(theta)


class ParabolicMirror(Mirror):
    """A paraboloid of apex height ``h_m`` over its rim of radius ``R_m``:
    ``f(r) = h (1 - r^2 / R^2)``, ``f' = -2 h r / R^2``, ``theta = atan(2 h r / R^2)``."""

    def __init__(self, h_m: float, R_m: float):
        self._h = _positive(h_m, "parabolic mirror apex height h_m (metres)")
        self._R = _positive(R_m, "parabolic mirror rim radius R_m (metres)")
        self._c = 2.0 * self._h / self._R**2

    @property
    def apex_height_m(self) -> float:
        return self._h

    def to_spec(self, index: complex = ALUMINIUM_INDEX) -> MirrorSpec:
        return MirrorSpec(shape="parabolic", R_m=self._R, h_m=self._h, index=index)

    def _f(self, r):
        return self._h * (1.0 - (r / self._R) ** 2)

    def _df(self, r):
        return -self._c * r

    def _theta(self, r):
        return np.arctan(self._c * r)

    def _radius_of_theta(self, theta):
        return np.tan(theta) / self._c


class HyperbolicMirror(Mirror):
    """One sheet of a hyperboloid of revolution with eccentricity ``e > 1``, apex height ``h_m``
    over its rim of radius ``R_m``:
    ``f(r) = h + a - sqrt(a^2 + r^2 / (e^2 - 1))``, ``a = (R^2 / (e^2 - 1) - h^2) / (2 h)``
    (the semi-major axis, chosen so that ``f(R) = 0``; it must be positive, which is
    ``R^2 > h^2 (e^2 - 1)``: a taller mirror would need a steeper rim than the asymptotes allow).

    ``tan theta = r / sqrt(c^2 a^2 + c r^2)`` with ``c = e^2 - 1``; its inverse is
    ``r = c a tan(theta) / sqrt(1 - c tan^2 theta)``.
    """

    def __init__(self, e: float, h_m: float, R_m: float):
        e = number(e, "hyperbolic mirror eccentricity e")
        if not e > 1:
            raise PolnavError(f"hyperbolic mirror eccentricity e must be > 1, got {e!r}")
        self._e = e
        self._h = _positive(h_m, "hyperbolic mirror apex height h_m (metres)")
        self._R = _positive(R_m, "hyperbolic mirror rim radius R_m (metres)")
        c = (e - 1.0) * (e + 1.0)
        if not self._R**2 > self._h**2 * c:
            raise PolnavError(
                f"hyperbolic mirror parameters e = {e!r}, h_m = {h_m!r}, R_m = {R_m!r} break "
                f"R^2 > h^2 (e^2 - 1) ({self._R**2:.6g} <= {self._h**2 * c:.6g}): no hyperboloid of that "
                "eccentricity is that tall over that rim (lower h_m or e, or widen R_m)"
            )
        self._cc = c
        self._a = (self._R**2 / c - self._h**2) / (2.0 * self._h)

    @property
    def eccentricity(self) -> float:
        return self._e

    @property
    def apex_height_m(self) -> float:
        return self._h

    @property
    def semi_major_axis_m(self) -> float:
        """``a`` (metres), > 0."""
        return self._a

    def to_spec(self, index: complex = ALUMINIUM_INDEX) -> MirrorSpec:
        return MirrorSpec(shape="hyperbolic", R_m=self._R, h_m=self._h, e=self._e, index=index)

    def _f(self, r):
        a, c = self._a, self._cc
        q = r * r / c
        # h + a - sqrt(a^2 + q) = h - q / (a + sqrt(a^2 + q)), without cancellation near the apex
        return self._h - q / (a + np.sqrt(a * a + q))

    def _df(self, r):
        a, c = self._a, self._cc
        return -(r / c) / np.sqrt(a * a + r * r / c)

    def _theta(self, r):
        a, c = self._a, self._cc
        return np.arctan2(r, np.sqrt(c * c * a * a + c * r * r))

    def _radius_of_theta(self, theta):
        a, c = self._a, self._cc
        t = np.tan(theta)
        return c * a * t / np.sqrt(np.maximum(1.0 - c * t * t, 1e-300))


def mirror_from_spec(spec: MirrorSpec) -> Mirror:
    """The mirror surface a :class:`~polnav.optics.mirror_spec.MirrorSpec` describes (its
    ``index`` belongs to the reflection, :mod:`polnav.optics.mueller`); raises PolnavError for
    parameter values the shape cannot take."""
    if not isinstance(spec, MirrorSpec):
        raise PolnavError(f"expected a MirrorSpec, got {type(spec).__name__}")
    shape = spec.shape
    if shape == "spherical":
        return SphericalMirror(spec.R_m, spec.rim_m)
    if shape == "uniform":
        return UniformMirror(math.radians(number(spec.tmax_deg, "uniform mirror tmax_deg")), spec.R_m)
    if shape == "parabolic":
        return ParabolicMirror(spec.h_m, spec.R_m)
    return HyperbolicMirror(spec.e, spec.h_m, spec.R_m)


# -- helpers ------------------------------------------------------------------------------
def _positive(x: object, what: str) -> float:
    v = number(x, what)
    if not v > 0:
        raise PolnavError(f"{what} must be > 0, got {x!r}")
    return v
