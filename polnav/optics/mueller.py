"""Mueller calculus of a specular metallic reflection and its inversion (thesis ch. 4).

**Stokes frame convention.** A frame on a beam is an ordered pair of transverse unit axes
``(x, y)`` with ``y = view x x``, where ``view = -k`` points from the observer toward the source
(against the propagation ``k``); ``(x, y, view)`` is right-handed. This is the frame of
:meth:`polnav.sky.model.SkyRadiance.stokes` (``ref_y = d x ref_x``) and of the camera image
(x right, y down, view along the optical axis into the scene). With the complex field
amplitudes ``(Ex, Ey)`` (physical field ``Re(E exp(-i omega t))``)::

    S0 = |Ex|^2 + |Ey|^2,   S1 = |Ex|^2 - |Ey|^2,   S2 = 2 Re(Ex conj(Ey)),
    S3 = 2 Im(Ex conj(Ey))

so ``S2`` is ``S1`` measured at +45 deg (from x toward y), and a linear polarization at angle
``psi`` from x toward y has ``(S1, S2) = S0 (cos 2psi, sin 2psi)`` (the AoP of docs/conventions.md).
``S3 > 0`` when the E-vector turns from y toward x, i.e. counterclockwise as seen by an observer
looking toward the source (left-handed in Born & Wolf's naming, positive helicity). Stokes vectors
have 3 ``(S0, S1, S2)`` or 4 components on the last axis; Mueller matrices are ``(..., 4, 4)``
acting on column vectors (``S_out = M @ S_in``).

**Reflection.** The mirror is described in frames whose x axis is the s direction (perpendicular
to the plane of incidence, the same 3D axis ``s`` on both beams) and whose y axis follows the
rule above, ``y = view x s``; on each beam that is ``-p`` with the Born & Wolf ``p = k x s``
(:mod:`polnav.optics.fresnel`). The Jones matrix in these frames is ``diag(r_s, r_p)`` (the sign
of ``y = -p`` cancels between the two beams), giving :func:`specular_reflection` =
``partial_polarizer(R_s, R_p) @ retarder(delta)``. At normal incidence the incident and
reflected y axes are opposite: the physical E-vector line is kept while ``S2`` changes sign
(``M[2, 2] = -R``).

The thesis' partial polarizer, retarder, specular reflection and rotation matrices are its
eq. 4.2 to 4.7, the reflected Stokes vector eq. 4.8/4.9, the reflectances and retardance
eq. 4.12/4.13, the calibration its section 4.2.2.

**Per-pixel use.** :func:`linear_transfer`, :func:`linear_transfer_inverse`,
:func:`incident_from_reflected` and :func:`reflected_stokes` are closed forms that broadcast over
per-pixel maps of the incidence angle and of the s-direction angles (no per-pixel solve).

**The s angles.** With ``s`` the unit s direction (e.g. ``unit(k_in x normal)``; its sign does
not matter, nor, at normal incidence, its choice, as long as the same 3D axis serves both beams),
``s_angle_in = atan2(s . y_in, s . x_in)`` on the incident beam's frame ``(x_in, y_in)`` and
``s_angle_out = atan2(s . y_out, s . x_out)`` on the reflected beam's.
"""

from __future__ import annotations


import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.optics.fresnel import (
    _coefficients,
    check_incidence,
    check_index,
    check_real,
)

__all__ = [
    "MAX_INCIDENCE_RAD",
    "MIN_ABS_COS_DELTA",
    "incident_from_reflected",
    "linear_transfer",
    "linear_transfer_inverse",
    "partial_polarizer",
    "reflected_stokes",
    "retarder",
    "rotator",
    "specular_reflection",
]

#: Default of ``min_abs_cos_delta`` in :func:`incident_from_reflected`: S2 is recovered as
#: ``t2 / (sqrt(R_s R_p) cos delta)``, so its noise grows as ``1 / |cos delta|``; for aluminium
#: ``|cos delta| < 0.1`` from 78.88 to 80.75 deg around its principal angle, 79.86 deg.
MIN_ABS_COS_DELTA = 0.1

#: Default of ``max_incidence_rad`` in :func:`incident_from_reflected` (85 deg): near grazing the
#: reflection changes fastest with the incidence angle, so a small geometry error is a large
#: Stokes error, and the mirror's rim rays are the least reliable.
MAX_INCIDENCE_RAD = float(np.deg2rad(85.0))



# -- small helpers ---------------------------------------------------------------------------
def _shape(*arrays: NDArray | tuple[int, ...], what: str) -> tuple[int, ...]:
    """Broadcast shape of arrays (or shapes); PolnavError naming ``what`` if there is none."""
    shapes = [a if isinstance(a, tuple) else a.shape for a in arrays]
    try:
        return np.broadcast_shapes(*shapes)
    except ValueError as exc:
        raise PolnavError(f"{what}: shapes {', '.join(map(str, shapes))} do not broadcast") from exc


def _matrix(shape: tuple[int, ...], size: int) -> NDArray[np.float64]:
    return np.zeros(shape + (size, size))


def _stokes4(stokes: ArrayLike) -> NDArray[np.float64]:
    s = check_real(stokes, "stokes_in")
    if s.ndim < 1 or s.shape[-1] not in (3, 4):
        raise PolnavError(f"stokes_in must have shape (..., 3) or (..., 4), got {s.shape}")
    if s.shape[-1] == 3:
        s = np.concatenate([s, np.zeros(s.shape[:-1] + (1,))], axis=-1)
    return s


def _reflection_terms(n: NDArray, t: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """``(A, B, C, D)`` of the reflection in the s frames:
    ``M = [[A, B, 0, 0], [B, A, 0, 0], [0, 0, C, D], [0, 0, -D, C]]`` with
    ``A = (R_s + R_p)/2``, ``B = (R_s - R_p)/2``, ``C + iD = r_p conj(r_s) = sqrt(R_s R_p) e^(i delta)``."""
    r_s, r_p = _coefficients(n, t)
    R_s, R_p = np.abs(r_s) ** 2, np.abs(r_p) ** 2
    z = r_p * np.conj(r_s)
    return 0.5 * (R_s + R_p), 0.5 * (R_s - R_p), z.real, z.imag


def _geometry(incidence_rad, n_complex, s_angle_in_rad, s_angle_out_rad):
    t = check_incidence(incidence_rad)
    n = check_index(n_complex)
    a = check_real(s_angle_in_rad, "s_angle_in_rad")
    g = check_real(s_angle_out_rad, "s_angle_out_rad")
    shape = _shape(t, n, a, g, what="incidence, index and s angles")
    return t, n, a, g, shape


def _compose3(A, B, C, alpha, gamma, shape) -> NDArray[np.float64]:
    """``rotator3(-gamma/2) @ [[A, B, 0], [B, A, 0], [0, 0, C]] @ rotator3(alpha/2)`` in
    closed form (``alpha``, ``gamma`` are the doubled angles)."""
    ca, sa, cg, sg = np.cos(alpha), np.sin(alpha), np.cos(gamma), np.sin(gamma)
    T = np.empty(shape + (3, 3))
    T[..., 0, 0] = A
    T[..., 0, 1] = B * ca
    T[..., 0, 2] = B * sa
    T[..., 1, 0] = B * cg
    T[..., 1, 1] = A * ca * cg + C * sa * sg
    T[..., 1, 2] = A * sa * cg - C * ca * sg
    T[..., 2, 0] = B * sg
    T[..., 2, 1] = A * ca * sg - C * sa * cg
    T[..., 2, 2] = A * sa * sg + C * ca * cg
    return T


# -- elementary Mueller matrices (thesis eq. 4.2 to 4.7) -------------------------------------
def rotator(beta_rad: ArrayLike) -> NDArray[np.float64]:
    """Mueller matrix ``(..., 4, 4)`` that re-expresses Stokes given in a frame ``(x, y)`` in the
    frame ``(x', y')`` on the same beam whose ``x'`` is at angle ``beta`` from ``x`` toward ``y``
    (the rotation of the thesis' eq. 4.2 to 4.7)::

        S1' =  cos 2b S1 + sin 2b S2
        S2' = -sin 2b S1 + cos 2b S2          (S0, S3 unchanged)

    A linear polarization at angle ``psi`` in the old frame is at ``psi - beta`` in the new one.
    ``rotator(a) @ rotator(b) = rotator(a + b)``; ``rotator(pi)`` is the identity.
    """
    b = check_real(beta_rad, "beta_rad")
    c, s = np.cos(2 * b), np.sin(2 * b)
    M = _matrix(b.shape, 4)
    M[..., 0, 0] = 1.0
    M[..., 1, 1] = c
    M[..., 1, 2] = s
    M[..., 2, 1] = -s
    M[..., 2, 2] = c
    M[..., 3, 3] = 1.0
    return M


def partial_polarizer(k_x: ArrayLike, k_y: ArrayLike) -> NDArray[np.float64]:
    """Mueller matrix ``(..., 4, 4)`` of a partial (diattenuating) polarizer with intensity
    transmittances ``k_x`` along x and ``k_y`` along y (Jones ``diag(sqrt k_x, sqrt k_y)``;
    thesis eq. 4.2 to 4.7)::

        0.5 [[k_x + k_y, k_x - k_y, 0, 0],
             [k_x - k_y, k_x + k_y, 0, 0],
             [0, 0, 2 sqrt(k_x k_y), 0],
             [0, 0, 0, 2 sqrt(k_x k_y)]]

    Raises PolnavError unless ``0 <= k <= 1`` (NaN is an error too) and the shapes broadcast.
    """
    kx = check_real(k_x, "k_x")
    ky = check_real(k_y, "k_y")
    for name, k in (("k_x", kx), ("k_y", ky)):
        if not np.all((k >= 0) & (k <= 1)):
            raise PolnavError(f"{name} must be an intensity transmittance in [0, 1], got {k!r}")
    shape = _shape(kx, ky, what="partial_polarizer(k_x, k_y)")
    a, b, c = 0.5 * (kx + ky), 0.5 * (kx - ky), np.sqrt(kx * ky)
    M = _matrix(shape, 4)
    M[..., 0, 0] = a
    M[..., 0, 1] = b
    M[..., 1, 0] = b
    M[..., 1, 1] = a
    M[..., 2, 2] = c
    M[..., 3, 3] = c
    return M


def retarder(delta_rad: ArrayLike) -> NDArray[np.float64]:
    """Mueller matrix ``(..., 4, 4)`` of a linear retarder with its fast/slow axes on x and y,
    adding the phase ``delta`` to the y field component relative to the x one (Jones
    ``diag(1, exp(i delta))``; thesis eq. 4.2 to 4.7). With the S3 sign of this module::

        [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, cos d, sin d], [0, 0, -sin d, cos d]]
    """
    d = check_real(delta_rad, "delta_rad")
    c, s = np.cos(d), np.sin(d)
    M = _matrix(d.shape, 4)
    M[..., 0, 0] = 1.0
    M[..., 1, 1] = 1.0
    M[..., 2, 2] = c
    M[..., 2, 3] = s
    M[..., 3, 2] = -s
    M[..., 3, 3] = c
    return M


def specular_reflection(n_complex: ArrayLike, incidence_rad: ArrayLike) -> NDArray[np.float64]:
    """Mueller matrix ``(..., 4, 4)`` of specular reflection from air onto ``n_complex`` at
    ``incidence_rad``, in frames whose x axis is the s direction on both the incident and the
    reflected beam and whose y axes are ``view x s`` (module docstring; thesis eq. 4.2 to 4.7)::

        0.5 [[Rs + Rp, Rs - Rp, 0, 0],
             [Rs - Rp, Rs + Rp, 0, 0],
             [0, 0,  2 sqrt(Rs Rp) cos d, 2 sqrt(Rs Rp) sin d],
             [0, 0, -2 sqrt(Rs Rp) sin d, 2 sqrt(Rs Rp) cos d]]

    with ``(Rs, Rp, d)`` from :func:`~polnav.optics.fresnel.fresnel_reflectance`; equal to
    ``partial_polarizer(Rs, Rp) @ retarder(d)``. At normal incidence it is
    ``R diag(1, 1, -1, -1)``. Raises PolnavError for an invalid index or angle.
    """
    t = check_incidence(incidence_rad)
    n = check_index(n_complex)
    shape = _shape(t, n, what="specular_reflection(n_complex, incidence_rad)")
    A, B, C, D = _reflection_terms(n, t)
    M = _matrix(shape, 4)
    M[..., 0, 0] = A
    M[..., 0, 1] = B
    M[..., 1, 0] = B
    M[..., 1, 1] = A
    M[..., 2, 2] = C
    M[..., 2, 3] = D
    M[..., 3, 2] = -D
    M[..., 3, 3] = C
    return M


# -- the mirror in arbitrary beam frames (thesis eq. 4.8/4.9) --------------------------------
def reflected_stokes(
    stokes_in: ArrayLike,
    incidence_rad: ArrayLike,
    n_complex: ArrayLike,
    s_angle_in_rad: ArrayLike,
    s_angle_out_rad: ArrayLike,
) -> NDArray[np.float64]:
    """Stokes vector ``(..., 4)`` of the reflected beam (thesis eq. 4.8/4.9).

    ``stokes_in`` ``(..., 3)`` or ``(..., 4)`` (a missing S3 is 0) is given in a frame
    ``(x_in, y_in)`` on the incident beam; ``s_angle_in_rad`` is the angle of the s direction from
    ``x_in`` toward ``y_in``. The result is in a frame ``(x_out, y_out)`` on the reflected beam, in
    which the s direction is at ``s_angle_out_rad`` from ``x_out`` toward ``y_out``. Both frames
    follow the module's rule ``y = view x x``. So::

        S_out = rotator(-s_angle_out) @ specular_reflection(n, t) @ rotator(s_angle_in) @ S_in

    A linear polarization along s (AoP ``s_angle_in``) leaves along s (AoP ``s_angle_out``), one
    in the plane of incidence stays in it (AoP ``s_angle_out + pi/2``). All arguments broadcast
    against ``stokes_in[..., 0]``; NaN angles give NaN.
    """
    S = _stokes4(stokes_in)
    t, n, a, g, shape = _geometry(incidence_rad, n_complex, s_angle_in_rad, s_angle_out_rad)
    shape = _shape(S[..., 0], shape, what="reflected_stokes")
    A, B, C, D = _reflection_terms(n, t)
    ca, sa, cg, sg = np.cos(2 * a), np.sin(2 * a), np.cos(2 * g), np.sin(2 * g)
    s0, s1, s2, s3 = S[..., 0], S[..., 1], S[..., 2], S[..., 3]
    u1 = ca * s1 + sa * s2  # into the s frame of the incident beam
    u2 = -sa * s1 + ca * s2
    v0 = A * s0 + B * u1  # reflect (s frame of the reflected beam)
    v1 = B * s0 + A * u1
    v2 = C * u2 + D * s3
    v3 = -D * u2 + C * s3
    out = np.empty(shape + (4,))
    out[..., 0] = v0
    out[..., 1] = cg * v1 - sg * v2  # out of the s frame: rotator(-s_angle_out)
    out[..., 2] = sg * v1 + cg * v2
    out[..., 3] = v3
    return out


def linear_transfer(
    incidence_rad: ArrayLike, n_complex: ArrayLike, s_angle_in_rad: ArrayLike, s_angle_out_rad: ArrayLike
) -> NDArray[np.float64]:
    """``(..., 3, 3)`` matrix ``T`` with ``t = T @ S_in``: incident linear Stokes
    ``(S0, S1, S2)`` (``S3 = 0``) to reflected linear Stokes, in the frames of
    :func:`reflected_stokes`; the upper-left 3x3 block of its Mueller matrix::

        T = R3(-s_out) @ [[A, B, 0], [B, A, 0], [0, 0, C]] @ R3(s_in)

    with ``A = (Rs + Rp)/2``, ``B = (Rs - Rp)/2``, ``C = sqrt(Rs Rp) cos delta`` and ``R3`` the
    3x3 block of :func:`rotator`. Closed form, broadcast over its arguments.
    """
    t, n, a, g, shape = _geometry(incidence_rad, n_complex, s_angle_in_rad, s_angle_out_rad)
    A, B, C, _ = _reflection_terms(n, t)
    return _compose3(A, B, C, 2 * a, 2 * g, shape)


def linear_transfer_inverse(
    incidence_rad: ArrayLike, n_complex: ArrayLike, s_angle_in_rad: ArrayLike, s_angle_out_rad: ArrayLike
) -> NDArray[np.float64]:
    """The exact inverse ``(..., 3, 3)`` of :func:`linear_transfer`, in closed form::

        T^-1 = R3(-s_in) @ [[A/(Rs Rp), -B/(Rs Rp), 0], [-B/(Rs Rp), A/(Rs Rp), 0], [0, 0, 1/C]] @ R3(s_out)

    (the 2x2 block has determinant ``A^2 - B^2 = Rs Rp``). Entries are infinite or NaN where the
    block is singular: ``cos delta = 0`` (the principal angle) or ``Rp = 0`` (a dielectric at
    Brewster's angle). :func:`incident_from_reflected` applies it with validity checks.
    """
    t, n, a, g, shape = _geometry(incidence_rad, n_complex, s_angle_in_rad, s_angle_out_rad)
    A, B, C, _ = _reflection_terms(n, t)
    with np.errstate(divide="ignore", invalid="ignore"):
        det = A * A - B * B
        return _compose3(A / det, -B / det, 1.0 / C, 2 * g, 2 * a, shape)


def incident_from_reflected(
    t: ArrayLike,
    incidence_rad: ArrayLike,
    n_complex: ArrayLike,
    s_angle_in_rad: ArrayLike,
    s_angle_out_rad: ArrayLike,
    *,
    min_abs_cos_delta: float = MIN_ABS_COS_DELTA,
    max_incidence_rad: float = MAX_INCIDENCE_RAD,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
    """Incident linear Stokes from measured reflected ones (the thesis' calibration, section
    4.2.2): ``(stokes_in (..., 3), valid (...,), condition (...,))``.

    ``t`` ``(..., 3)`` = ``(t0, t1, t2)`` is the reflected linear Stokes vector in the reflected
    beam's frame, the other arguments as in :func:`reflected_stokes`; ``stokes_in`` is
    ``(S0, S1, S2)`` in the incident beam's frame, assuming the incident light has no circular part
    (``S3 = 0``, as skylight). Algebraically, per element: ``t`` is rotated into the s frame
    (``u = R3(s_out) t``), then ``S0 = (A u0 - B u1)/(Rs Rp)``, ``S1 = (A u1 - B u0)/(Rs Rp)``,
    ``S2 = u2 / (sqrt(Rs Rp) cos delta)`` and the result is rotated into the incident frame
    (``R3(-s_in)``); the same as ``linear_transfer_inverse(...) @ t``.

    ``condition`` is the 2-norm condition number of :func:`linear_transfer` (the rotations are
    orthogonal, so it is ``max(Rs, Rp) / min(Rs, Rp, sqrt(Rs Rp) |cos delta|)``): noise on ``t``
    is amplified up to that much relative to the largest gain. It is reported wherever the geometry
    is finite, valid or not (infinite at the principal angle).

    ``valid`` is False, and ``stokes_in`` NaN, where ``|cos delta| < min_abs_cos_delta`` (S2 is
    lost near the principal angle), ``incidence > max_incidence_rad`` (near grazing), ``Rs Rp = 0``,
    or any input (``t``, an angle) is not finite.

    Raises PolnavError for bad shapes, an invalid index, a finite incidence outside
    ``[0, pi/2]``, ``min_abs_cos_delta`` outside ``[0, 1]`` or ``max_incidence_rad`` outside
    ``(0, pi/2]``.
    """
    mcd = float(min_abs_cos_delta)
    mxi = float(max_incidence_rad)
    if not 0.0 <= mcd <= 1.0:
        raise PolnavError(f"min_abs_cos_delta must be in [0, 1], got {min_abs_cos_delta!r}")
    if not 0.0 < mxi <= np.pi / 2:
        raise PolnavError(f"max_incidence_rad must be in (0, pi/2], got {max_incidence_rad!r}")
    tt = check_real(t, "t")
    if tt.ndim < 1 or tt.shape[-1] != 3:
        raise PolnavError(f"t must be the reflected linear Stokes (t0, t1, t2), shape (..., 3), got {tt.shape}")
    inc, n, a, g, shape = _geometry(incidence_rad, n_complex, s_angle_in_rad, s_angle_out_rad)
    shape = _shape(tt[..., 0], shape, what="incident_from_reflected")

    A, B, C, _ = _reflection_terms(n, inc)
    R_s, R_p = A + B, A - B
    det = R_s * R_p
    root = np.sqrt(det)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos_delta = C / root
        condition = np.maximum(R_s, R_p) / np.minimum(np.minimum(R_s, R_p), np.abs(C))
    condition = np.broadcast_to(condition, shape).copy()

    finite = np.all(np.isfinite(tt), axis=-1) & np.isfinite(inc) & np.isfinite(a) & np.isfinite(g)
    with np.errstate(invalid="ignore"):
        valid = finite & (np.abs(cos_delta) >= mcd) & (inc <= mxi) & (det > 0)
    valid = np.broadcast_to(valid, shape).copy()

    t0, t1, t2 = tt[..., 0], tt[..., 1], tt[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):  # invalid pixels become NaN below
        ca, sa, cg, sg = np.cos(2 * a), np.sin(2 * a), np.cos(2 * g), np.sin(2 * g)
        u1 = cg * t1 + sg * t2  # into the s frame of the reflected beam
        u2 = -sg * t1 + cg * t2
        s0 = (A * t0 - B * u1) / det
        s1 = (A * u1 - B * t0) / det
        s2 = u2 / C
    out = np.empty(shape + (3,))
    out[..., 0] = s0
    out[..., 1] = ca * s1 - sa * s2  # out of the s frame of the incident beam: R3(-s_in)
    out[..., 2] = sa * s1 + ca * s2
    out[~valid] = np.nan
    return out, valid, condition
