"""Polarizer intensities to Stokes vectors, AoP and DoP, and their noise (the inverse camera
model; docs/conventions.md, "Polarization in images").

Everything is in the image frame: polarizer angles and the AoP are measured from image +x
toward image +y, in radians, modulo pi. Stokes vectors are stacked on the last axis
``(..., 3) = (S0, S1, S2)`` with ``S1 = S0 p cos 2AoP``, ``S2 = S0 p sin 2AoP``; a polarizer
at ``phi`` with extinction ratio ER passes ``I = A(phi) @ S`` with
``A(phi) = 0.5 [k1 + k2, (k1 - k2) cos 2phi, (k1 - k2) sin 2phi]``, ``k1 = 1``, ``k2 = 1/ER``
(:func:`polnav.camera.polarizer.analyzer_matrix`).

The thesis (its section 4.3) gives the closed forms of eq. 4.18 (0/45/90 deg) and 4.19
(0/60/120 deg); the DoFP 0/45/90/135 set has its own closed form; any other set of at least
three distinct angles is solved by (weighted) least squares. The closed forms are the least
squares solutions of their sets, so all paths agree.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.polarizer import analyzer_matrix, principal_transmittances
from polnav.errors import PolnavError

__all__ = [
    "MAX_CONDITION",
    "aop_dop",
    "aop_sigma",
    "stokes_covariance",
    "stokes_from_aop_dop",
    "stokes_from_intensities",
]

#: Largest accepted condition number of the analyzer matrix ``A`` (``n x 3``). The best sets
#: (0/60/120, 0/45/90/135) have sqrt(2); 0/45/90 has 2.41; 0/5/10 deg has 276; 0/1/2 deg
#: (about 7000) is rejected: its Stokes estimate would amplify the intensity noise thousands
#: of times.
MAX_CONDITION = 1e3

_ANGLE_TOL = 1e-9  # rad: two angles closer than this modulo pi are the same angle

_CLOSED_FORM_SETS_DEG = {
    "0/45/90": (0.0, 45.0, 90.0),
    "0/60/120": (0.0, 60.0, 120.0),
    "0/45/90/135": (0.0, 45.0, 90.0, 135.0),
}


#: The closed forms as rows ``(S0, S1, S2)`` over the set's canonical angle order.
_CLOSED_FORM_ROWS = {
    "0/45/90": np.array([[1.0, 0.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 2.0, -1.0]]),  # thesis eq. 4.18
    "0/60/120": np.array([[2 / 3, 2 / 3, 2 / 3], [4 / 3, -2 / 3, -2 / 3],
                          [0.0, 2 / np.sqrt(3.0), -2 / np.sqrt(3.0)]]),  # thesis eq. 4.19
    "0/45/90/135": np.array([[0.5, 0.5, 0.5, 0.5], [1.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, -1.0]]),
}


def _angle_diff(a: NDArray, b: NDArray) -> NDArray:
    """``a - b`` modulo pi, in ``[-pi/2, pi/2)``."""
    return np.mod(a - b + np.pi / 2, np.pi) - np.pi / 2


def _design(angles_rad: ArrayLike, extinction_ratio: float) -> tuple[NDArray, NDArray]:
    """Validated ``(angles (n,), A (n, 3))``; raises PolnavError for a set that cannot give
    the Stokes vector."""
    phi = np.asarray(angles_rad, dtype=np.float64)
    if phi.ndim != 1 or not np.all(np.isfinite(phi)):
        raise PolnavError(f"angles_rad must be a 1-D array of finite angles, got {angles_rad!r}")
    same = np.abs(_angle_diff(phi[:, None], phi[None, :])) < _ANGLE_TOL
    n_distinct = len({int(np.argmax(row)) for row in same})
    if n_distinct < 3:
        raise PolnavError(
            "the Stokes vector needs at least 3 distinct polarizer angles modulo 180 deg, got "
            f"{np.round(np.rad2deg(phi), 6).tolist()} deg"
        )
    A = analyzer_matrix(phi, extinction_ratio)
    cond = np.linalg.cond(A)
    if not cond <= MAX_CONDITION:
        raise PolnavError(
            f"polarizer angles {np.round(np.rad2deg(phi), 6).tolist()} deg are too close together "
            f"to separate S1 from S2 (condition number {cond:.3g} > {MAX_CONDITION:g})"
        )
    return phi, A


def _closed_form(phi: NDArray) -> tuple[str, NDArray] | None:
    """``(name, perm)`` when ``phi`` is one of the closed-form sets in some order:
    ``phi[perm]`` lists the set's canonical angles in canonical order."""
    for name, canon_deg in _CLOSED_FORM_SETS_DEG.items():
        if phi.size != len(canon_deg):
            continue
        hits = np.abs(_angle_diff(phi[:, None], np.deg2rad(canon_deg)[None, :])) < _ANGLE_TOL
        if np.all(hits.sum(axis=0) == 1) and np.all(hits.sum(axis=1) == 1):
            return name, np.argmax(hits, axis=0)
    return None


def stokes_from_intensities(
    intensities: ArrayLike,
    angles_rad: ArrayLike,
    *,
    extinction_ratio: float = np.inf,
    weights: ArrayLike | None = None,
    method: str = "auto",
) -> NDArray[np.float64]:
    """Stokes vectors ``(..., 3)`` (image frame) from intensities ``(..., n)`` behind linear
    polarizers at ``angles_rad`` ``(n,)`` (image frame, any order; the last axis of
    ``intensities`` follows it).

    * 0/45/90 deg (thesis eq. 4.18): ``S0 = I0 + I90``, ``S1 = I0 - I90``,
      ``S2 = 2 I45 - I0 - I90``.
    * 0/60/120 deg (thesis eq. 4.19): ``S0 = 2/3 (I0 + I60 + I120)``,
      ``S1 = 2/3 (2 I0 - I60 - I120)``, ``S2 = 2/sqrt(3) (I60 - I120)``.
    * 0/45/90/135 deg (DoFP): ``S0 = (I0 + I45 + I90 + I135) / 2``, ``S1 = I0 - I90``,
      ``S2 = I45 - I135``.
    * any other set of >= 3 distinct angles modulo 180 deg: least squares
      ``S = (A^T W A)^-1 A^T W I`` (``W = diag(weights)``, identity when ``weights`` is None).

    ``extinction_ratio`` (ER > 1) undoes a finite polarizer extinction exactly: the model is
    ``I = 0.5 ((1 + 1/ER) S0 + (1 - 1/ER)(S1 cos 2phi + S2 sin 2phi))``.

    ``weights``: optional non-negative inverse-variance weights, ``(n,)`` or broadcastable to
    ``intensities.shape`` (per pixel, e.g. 0 for a saturated sample). With more than 3 angles
    they select the weighted least squares (for exactly 3 angles the solution is exact and
    weights change nothing). Pixels whose weighted system is singular (fewer than 3 distinct
    angles of non-zero weight) get NaN.

    ``method``: ``"auto"`` (closed form where one applies) or ``"lstsq"`` (always least
    squares; the same numbers to rounding).

    Raises PolnavError for a shape mismatch or an angle set that cannot separate S1 and S2
    (fewer than 3 distinct angles modulo 180 deg, or condition number above
    :data:`MAX_CONDITION`).
    """
    if method not in ("auto", "lstsq"):
        raise PolnavError(f'method must be "auto" or "lstsq", got {method!r}')
    phi, A = _design(angles_rad, extinction_ratio)
    I = np.asarray(intensities, dtype=np.float64)
    n = phi.size
    if I.ndim < 1 or I.shape[-1] != n:
        raise PolnavError(f"intensities must have shape (..., {n}) for {n} angles, got {I.shape}")

    if weights is not None:
        w = np.asarray(weights, dtype=np.float64)
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise PolnavError("weights must be finite and non-negative")
        try:
            np.broadcast_shapes(w.shape, I.shape)
        except ValueError as exc:
            raise PolnavError(f"weights of shape {w.shape} do not broadcast against intensities {I.shape}") from exc
        if n > 3:
            return _weighted_lstsq(I, A, w)

    if method == "auto":
        cf = _closed_form(phi)
        if cf is not None:
            name, perm = cf
            k1, k2 = principal_transmittances(extinction_ratio)
            M = np.zeros((3, n))
            M[:, perm] = _CLOSED_FORM_ROWS[name]
            M[0] /= k1 + k2
            M[1:] /= k1 - k2
            return I @ M.T  # one BLAS pass; the rows are the closed forms above

    return I @ np.linalg.pinv(A).T


def _weighted_lstsq(I: NDArray, A: NDArray, w: NDArray) -> NDArray:
    if w.ndim <= 1:  # one weighting for every pixel
        N = A.T @ (w[:, None] * A) if w.ndim == 1 else w * (A.T @ A)
        b = (I * w) @ A
        if np.linalg.matrix_rank(N) < 3:
            return np.full(I.shape[:-1] + (3,), np.nan)
        return np.linalg.solve(N, b[..., None])[..., 0]
    shape = np.broadcast_shapes(w.shape, I.shape)
    I = np.broadcast_to(I, shape)
    w = np.broadcast_to(w, shape)
    N = np.einsum("...k,ki,kj->...ij", w, A, A)
    b = np.einsum("...k,ki->...i", w * I, A)
    # Singular per-pixel systems (too few weighted angles): NaN. Hadamard ratio of the normal
    # matrix, in [0, 1], is ~0 for a (near) singular one.
    diag = np.einsum("...ii->...i", N)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.linalg.det(N) / np.prod(diag, axis=-1)
    bad = ~(ratio > 1e-10)
    N = np.where(bad[..., None, None], np.eye(3), N)
    S = np.linalg.solve(N, b[..., None])[..., 0]
    S[bad] = np.nan
    return S


def aop_dop(stokes: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(aop_rad, dop)`` of Stokes vectors ``(..., 3)`` in the image frame (thesis eq.
    4.15/4.16 with atan2): ``AoP = 0.5 atan2(S2, S1)`` in ``[0, pi)`` (from image +x toward
    +y), ``DoP = sqrt(S1^2 + S2^2) / S0``.

    Both are NaN where ``S0 <= 0`` (or any component is NaN). An unpolarized vector
    (``S1 = S2 = 0``) gives AoP 0 and DoP 0. DoP is not clipped: noise can push it above 1.
    """
    s = np.asarray(stokes, dtype=np.float64)
    if s.ndim < 1 or s.shape[-1] != 3:
        raise PolnavError(f"stokes must have shape (..., 3), got {s.shape}")
    s0, s1, s2 = s[..., 0], s[..., 1], s[..., 2]
    aop = np.mod(0.5 * np.arctan2(s2, s1), np.pi)
    aop = np.where(aop >= np.pi, 0.0, aop)  # mod of a tiny negative rounds to pi
    with np.errstate(invalid="ignore", divide="ignore"):
        dop = np.hypot(s1, s2) / s0
    bad = ~(s0 > 0) | np.isnan(s1) | np.isnan(s2)
    aop = np.where(bad, np.nan, aop)
    dop = np.where(bad, np.nan, dop)
    return aop[()], dop[()]  # numpy scalars for a single vector


def stokes_from_aop_dop(s0: ArrayLike, aop_rad: ArrayLike, dop: ArrayLike) -> NDArray[np.float64]:
    """Stokes vectors ``(..., 3)`` (image frame) from total intensity, AoP (radians, from image
    +x toward +y) and DoP, broadcast together: ``(S0, S0 p cos 2AoP, S0 p sin 2AoP)``."""
    try:
        s0, a, p = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (s0, aop_rad, dop)))
    except ValueError as exc:
        raise PolnavError("s0, aop_rad and dop do not broadcast together") from exc
    return np.stack([s0, s0 * p * np.cos(2 * a), s0 * p * np.sin(2 * a)], axis=-1)


def stokes_covariance(
    angles_rad: ArrayLike, sigma_intensity: ArrayLike = 1.0, *, extinction_ratio: float = np.inf
) -> NDArray[np.float64]:
    """Covariance ``(..., 3, 3)`` of the unweighted Stokes estimate of
    :func:`stokes_from_intensities` (closed form or least squares, same estimator) when every
    intensity carries independent noise of standard deviation ``sigma_intensity`` (same units
    as the intensities; broadcast, e.g. per pixel):
    ``Cov = sigma^2 (A^T A)^-1``, ``A`` rows ``0.5 [k1 + k2, (k1 - k2) cos 2phi, (k1 - k2) sin 2phi]``.

    For 0/45/90/135 deg (ideal) that is ``sigma^2 diag(1, 2, 2)``; for 0/60/120 deg
    ``sigma^2 diag(4/3, 8/3, 8/3)``; for 0/45/90 deg S2 has variance ``6 sigma^2`` and
    covaries with S0.
    """
    _, A = _design(angles_rad, extinction_ratio)
    C = np.linalg.inv(A.T @ A)
    sig = np.asarray(sigma_intensity, dtype=np.float64)
    if np.any(sig < 0):
        raise PolnavError("sigma_intensity must be non-negative")
    return sig[..., None, None] ** 2 * C


def aop_sigma(
    s0: ArrayLike,
    dop: ArrayLike,
    sigma_intensity: ArrayLike,
    angles_rad: ArrayLike,
    *,
    aop_rad: ArrayLike | None = None,
    extinction_ratio: float = np.inf,
) -> NDArray[np.float64]:
    """First-order standard deviation (radians) of the AoP estimated from intensities with
    independent noise ``sigma_intensity`` behind polarizers at ``angles_rad`` (broadcast over
    ``s0``, ``dop``, ``sigma_intensity`` and ``aop_rad``).

    With ``P = p S0`` and ``C`` the S1/S2 block of :func:`stokes_covariance`:
    ``var(AoP) = (C11 sin^2 2AoP - 2 C12 sin 2AoP cos 2AoP + C22 cos^2 2AoP) / (4 P^2)``.
    For 0/45/90/135 deg that is ``sigma^2 / (2 P^2)``, for 0/60/120 deg ``2 sigma^2 / (3 P^2)``,
    independent of the AoP. For sets where it depends on the AoP (0/45/90 deg, most irregular
    sets) ``aop_rad`` is required.

    Valid while the result is small (``P >> sigma``). ``inf`` where ``P = 0`` (AoP undefined),
    NaN where ``S0 <= 0``. Meant as the compass weight (``1 / sigma^2``).
    """
    C = stokes_covariance(angles_rad, 1.0, extinction_ratio=extinction_ratio)
    c11, c12, c22 = C[1, 1], C[1, 2], C[2, 2]
    s0 = np.asarray(s0, dtype=np.float64)
    p = np.asarray(dop, dtype=np.float64)
    sig = np.asarray(sigma_intensity, dtype=np.float64)
    if np.any(sig < 0):
        raise PolnavError("sigma_intensity must be non-negative")
    isotropic = abs(c11 - c22) <= 1e-9 * (c11 + c22) and abs(c12) <= 1e-9 * (c11 + c22)
    if aop_rad is None:
        if not isotropic:
            deg = np.round(np.rad2deg(np.asarray(angles_rad, float)), 6).tolist()
            raise PolnavError(f"the AoP noise of polarizer angles {deg} deg depends on the AoP; pass aop_rad")
        g = 0.5 * (c11 + c22)
    else:
        a2 = 2.0 * np.asarray(aop_rad, dtype=np.float64)
        sn, cs = np.sin(a2), np.cos(a2)
        g = c11 * sn**2 - 2.0 * c12 * sn * cs + c22 * cs**2
    try:
        s0, p, sig, g = np.broadcast_arrays(s0, p, sig, np.asarray(g, dtype=np.float64))
    except ValueError as exc:
        raise PolnavError("s0, dop, sigma_intensity and aop_rad do not broadcast together") from exc
    P = np.abs(p * s0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sqrt(g) * sig / (2.0 * P)
    out = np.where(P == 0, np.inf, out)
    out = np.where(~(s0 > 0), np.nan, out)
    return out[()] if out.ndim == 0 else out
