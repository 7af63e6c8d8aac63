"""Fresnel reflection from air (n = 1) onto a medium of complex refractive index ``n + ik``
(thesis section 4.2, eq. 4.10 to 4.13).

**Index.** ``n_complex = n + ik`` with ``n > 0`` and ``k >= 0`` (``k > 0`` absorbing, ``k = 0``
a dielectric), i.e. the ``exp(i (k.r - omega t))`` time convention in which an absorbing medium
has a positive imaginary index. :data:`ALUMINIUM_INDEX` is the thesis' value ``1.44 + 5.23i``.

**Amplitude coefficients** (Born & Wolf sign convention)::

    w   = sqrt(n^2 - sin^2 t),   branch Im(w) >= 0 (the transmitted wave decays into the medium)
    r_s = (cos t - w) / (cos t + w)
    r_p = (n^2 cos t - w) / (n^2 cos t + w)

``r_s`` is the ratio of reflected to incident field along ``s`` (perpendicular to the plane of
incidence, the same 3D axis on both beams). ``r_p`` is the ratio of the field components along
``p = k x s`` of each beam (``k`` its propagation direction, so ``(s, p, k)`` is right-handed on
both beams): the incident and reflected magnetic fields then point the same way for positive
amplitudes. With this convention ``r_p(0) = -r_s(0) = (n - 1)/(n + 1)``: at normal incidence the
two ``p`` axes are opposite, and a perfect mirror reverses the tangential field in both
components alike.

**Reflectances and retardance.** ``R_s = |r_s|^2``, ``R_p = |r_p|^2`` (thesis eq. 4.12:
``F_perp = R_s``, ``F_par = R_p``) and the retardance ``delta = arg(r_p) - arg(r_s)``, the
phase of the p component relative to the s component gained on reflection, wrapped to
``[0, 2 pi)``. The thesis writes eq. 4.13 as ``arg(f_par - f_perp)``; the physical quantity is
this phase difference. ``delta = pi`` at normal incidence. For an absorbing medium it then
rises through ``3 pi/2`` at the principal angle (``cos delta = 0``, :func:`principal_angle`)
toward ``2 pi`` at grazing incidence (the grazing value itself, ``2 pi = 0``, folds to 0): with
this time convention ``sin delta <= 0``. Texts with the opposite time convention (index
``n - ik``) or with ``arg(r_s) - arg(r_p)`` see ``delta`` fall from ``pi`` through ``pi/2`` to 0;
the physics is the same, the sign of ``sin delta`` is opposite. For a dielectric (``k = 0``,
``n > 1``) ``delta`` is ``pi`` below Brewster's angle and 0 above it (undefined at Brewster's
angle itself, where ``r_p = 0``).

Angles are radians; every function broadcasts its arguments (numpy rules) and returns float64
(complex128 for the amplitude coefficients). An incidence angle of NaN (a pixel that misses the
mirror) gives NaN; a finite angle outside ``[0, pi/2]`` or an infinite one raises
:class:`~polnav.errors.PolnavError`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError

__all__ = [
    "ALUMINIUM_INDEX",
    "brewster_angle",
    "check_incidence",
    "check_index",
    "check_real",
    "fresnel_coefficients",
    "fresnel_reflectance",
    "principal_angle",
    "retardance_from_coefficients",
]

#: Complex refractive index of aluminium used by the thesis (Shabayek 2012, ch. 4).
ALUMINIUM_INDEX = 1.44 + 5.23j

_ANGLE_SLACK = 1e-12  # rad: incidence angles this far outside [0, pi/2] are rounding, clipped
_WRAP_SNAP = 1e-12  # rad: a retardance this close below 2 pi folds to 0


def check_index(n_complex: ArrayLike) -> NDArray[np.complex128]:
    """``n_complex`` as a complex128 array; raises PolnavError unless every entry is finite
    with ``Re > 0`` and ``Im >= 0``."""
    try:
        n = np.asarray(n_complex, dtype=np.complex128)
    except (TypeError, ValueError) as exc:
        raise PolnavError(f"refractive index must be a complex number n + ik, got {n_complex!r}") from exc
    if not np.all(np.isfinite(n)) or np.any(n.real <= 0) or np.any(n.imag < 0):
        raise PolnavError(
            "refractive index must be finite with real part > 0 and imaginary part >= 0 "
            f"(n + ik, k >= 0 absorbing), got {n_complex!r}"
        )
    return n


def check_real(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """``x`` as a float64 array; raises PolnavError naming ``name`` unless it is real."""
    a = np.asarray(x)
    if a.dtype.kind not in "biuf":
        raise PolnavError(f"{name} must be real, got {x!r}")
    return a.astype(np.float64)


def check_incidence(incidence_rad: ArrayLike) -> NDArray[np.float64]:
    """``incidence_rad`` as a float64 array in ``[0, pi/2]`` (NaN kept); raises PolnavError for
    complex, infinite or out-of-range angles."""
    a = np.asarray(incidence_rad)
    if a.dtype.kind not in "biuf":
        raise PolnavError(f"incidence angle must be real (radians), got {incidence_rad!r}")
    a = a.astype(np.float64)
    bad = np.isinf(a) | (a < -_ANGLE_SLACK) | (a > np.pi / 2 + _ANGLE_SLACK)
    if np.any(bad):
        raise PolnavError(
            "incidence angle must be in [0, pi/2] rad (NaN marks a missing pixel), got "
            f"{a[bad].ravel()[:5].tolist()}"
        )
    return np.clip(a, 0.0, np.pi / 2)  # NaN passes through clip


def _broadcast(n: NDArray, t: NDArray) -> None:
    try:
        np.broadcast_shapes(n.shape, t.shape)
    except ValueError as exc:
        raise PolnavError(
            f"refractive index of shape {n.shape} does not broadcast against incidence angles {t.shape}"
        ) from exc


def _w(n: NDArray, t: NDArray) -> NDArray[np.complex128]:
    """``sqrt(n^2 - sin^2 t)`` on the branch ``Im >= 0``."""
    w = np.sqrt(n * n - np.sin(t) ** 2)  # principal root: Im >= 0 since Im(n^2) >= 0 ...
    return np.where(w.imag < 0, -w, w)  # ... except for a -0.0 imaginary part: force the branch


def _coefficients(n: NDArray, t: NDArray) -> tuple[NDArray, NDArray]:
    """Unvalidated ``(r_s, r_p)`` for a checked index and checked angles."""
    c = np.cos(t)
    n2 = n * n
    w = _w(n, t)
    with np.errstate(invalid="ignore", divide="ignore"):  # n = 1 at grazing: 0/0
        r_s = (c - w) / (c + w)
        r_p = (n2 * c - w) / (n2 * c + w)
    return r_s, r_p


def fresnel_coefficients(n_complex: ArrayLike, incidence_rad: ArrayLike) -> tuple[NDArray, NDArray]:
    """Complex amplitude reflection coefficients ``(r_s, r_p)`` from air onto ``n_complex``.

    ``r_s = (cos t - w)/(cos t + w)``, ``r_p = (n^2 cos t - w)/(n^2 cos t + w)``,
    ``w = sqrt(n^2 - sin^2 t)`` with ``Im(w) >= 0`` (Born & Wolf convention: ``p = k x s`` on
    each beam, so ``r_p(0) = -r_s(0)``; see the module docstring). ``incidence_rad`` in
    ``[0, pi/2]`` (NaN gives NaN) broadcasts against ``n_complex``. Returns complex128 arrays.

    Raises PolnavError for an index with ``Re <= 0`` or ``Im < 0`` or not finite, an angle outside
    ``[0, pi/2]``, or shapes that do not broadcast.
    """
    n = check_index(n_complex)
    t = check_incidence(incidence_rad)
    _broadcast(n, t)
    return _coefficients(n, t)


def retardance_from_coefficients(r_s: NDArray, r_p: NDArray) -> NDArray[np.float64]:
    """``arg(r_p) - arg(r_s)`` wrapped to ``[0, 2 pi)`` (values within 1e-12 of 2 pi fold to 0)."""
    d = np.mod(np.angle(r_p * np.conj(r_s)), 2 * np.pi)
    return np.where(d > 2 * np.pi - _WRAP_SNAP, 0.0, d)


def fresnel_reflectance(n_complex: ArrayLike, incidence_rad: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """``(R_s, R_p, delta_rad)``: intensity reflectances and retardance from air onto
    ``n_complex`` at ``incidence_rad`` (thesis eq. 4.12/4.13).

    * ``R_s = |r_s|^2`` (the thesis' ``F_perp``), ``R_p = |r_p|^2`` (``F_par``), with ``r_s, r_p``
      from :func:`fresnel_coefficients` (Born & Wolf convention).
    * ``delta = arg(r_p) - arg(r_s)`` in ``[0, 2 pi)``: the phase of the p field component (along
      ``p = k x s``) relative to the s component gained on reflection, time convention
      ``exp(-i omega t)``. The thesis writes eq. 4.13 as ``arg(f_par - f_perp)``; this phase
      difference is what it means. ``delta = pi`` at normal incidence; for a metal it rises
      through ``3 pi/2`` at the principal angle toward ``2 pi`` (folded to 0) at grazing; for a
      dielectric it is ``pi`` below Brewster's angle and 0 above it (at Brewster's angle
      ``R_p = 0`` and ``delta`` is whichever the rounding of ``r_p`` gives).

    Arguments broadcast; NaN angles give NaN. Raises PolnavError as
    :func:`fresnel_coefficients` does.
    """
    r_s, r_p = fresnel_coefficients(n_complex, incidence_rad)
    return np.abs(r_s) ** 2, np.abs(r_p) ** 2, retardance_from_coefficients(r_s, r_p)


def brewster_angle(n_real: ArrayLike) -> NDArray[np.float64]:
    """Brewster's angle ``atan(n)`` (radians) from air onto a dielectric of real index
    ``n_real > 0``, where ``R_p = 0`` and reflected light is fully s-polarized.

    Raises PolnavError for a non-positive, non-finite or absorbing (``Im != 0``) index; use
    :func:`principal_angle` for a metal.
    """
    n = check_index(n_real)
    if np.any(n.imag != 0):
        raise PolnavError(
            f"Brewster's angle needs a real (dielectric) index, got {n_real!r}; an absorbing "
            "medium has a principal angle instead (principal_angle)"
        )
    return np.arctan(n.real)


def principal_angle(n_complex: ArrayLike) -> NDArray[np.float64]:
    """Principal angle (radians) of ``n_complex``: the incidence where the retardance is a
    quarter wave, ``cos delta = 0`` (``delta = 3 pi/2`` in the convention of
    :func:`fresnel_reflectance`, ``pi/2`` in the opposite one), i.e. ``Re(r_p conj(r_s)) = 0``;
    found by bisection to about 1e-15 rad. Aluminium (1.44 + 5.23i): 79.86 deg.

    For a dielectric with ``n > 1`` it is Brewster's angle (where ``delta`` jumps from pi to 0).
    ``Re(r_p conj(r_s))`` is ``-R_s < 0`` at normal incidence and ``1`` at grazing, so a root
    always exists; it is unique for absorbing media and for dielectrics with ``n > 1`` (for
    ``n < 1`` total reflection can add others, and one of them is returned). Accepts an array of
    indices (returns one angle each). Raises PolnavError for an invalid index.
    """
    n = check_index(n_complex)
    lo = np.zeros(n.shape)
    hi = np.full(n.shape, np.pi / 2)
    for _ in range(64):  # (pi/2) / 2^64 is far below one ulp
        mid = 0.5 * (lo + hi)
        r_s, r_p = _coefficients(n, mid)
        neg = (r_p * np.conj(r_s)).real < 0
        lo = np.where(neg, mid, lo)
        hi = np.where(neg, hi, mid)
    return 0.5 * (lo + hi)
