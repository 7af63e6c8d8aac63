"""The sky-model interface: what a sky looks like along view directions.

A sky model maps view directions ``d`` (N x 3, unit, NED) and the sun vector ``s`` (NED) to a
:class:`SkyRadiance`: the E-vector (a sign-free unit 3-vector perpendicular to ``d``), the
degree of linear polarization and the intensity. Stokes follow in any reference frame given by a
reference axis per direction (:meth:`SkyRadiance.stokes`), which is how cameras read it; a
renderer asks for them directly (:meth:`SkyModel.frame_stokes` on :class:`ViewFrames`, written
in its own frame and in float32 or float64), which a model may answer in closed form.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.geometry import unit
from polnav.sky.luminance import twilight_factor

__all__ = [
    "Ground",
    "SkyModel",
    "SkyRadiance",
    "ViewFrames",
    "check_directions",
    "check_sun",
    "cross_e_stokes",
    "e_vector_stokes",
    "perpendicular_e_vector",
    "rayleigh_dop",
    "rayleigh_e_vector",
    "sky_and_ground",
    "sky_and_ground_stokes",
]


@dataclass(frozen=True)
class SkyRadiance:
    """Polarized radiance along N view directions.

    ``e_vector`` (N, 3) unit and perpendicular to the view direction, sign-free; ``dop`` (N,) in
    [0, 1]; ``intensity`` (N,) in units of the sky model (zenith of a clear sky is about 1).
    """

    e_vector: NDArray[np.float64]
    dop: NDArray[np.float64]
    intensity: NDArray[np.float64]

    def aop_in_frame(self, dirs: ArrayLike, ref_x: ArrayLike) -> NDArray[np.float64]:
        """Angle of the E-vector from ``ref_x`` toward ``ref_y = d x ref_x``, in [0, pi).

        ``ref_x`` (N, 3) must be perpendicular to ``dirs``; both in the frame of ``e_vector``.
        """
        d = np.asarray(dirs, float)
        rx = np.asarray(ref_x, float)
        ry = np.cross(d, rx)
        e = self.e_vector
        return np.mod(np.arctan2(np.sum(e * ry, -1), np.sum(e * rx, -1)), np.pi)

    def stokes(self, dirs: ArrayLike, ref_x: ArrayLike) -> NDArray[np.float64]:
        """Linear Stokes ``(N, 3)`` = ``I [1, p cos 2psi, p sin 2psi]``, ``psi`` from
        :meth:`aop_in_frame` (docs/conventions.md: ``S1 = S0 p cos 2 AoP``, ``S2 = S0 p sin 2 AoP``)."""
        d = np.asarray(dirs, float)
        rx = np.asarray(ref_x, float)
        return e_vector_stokes(self, rx, np.cross(d, rx)).T


@dataclass(frozen=True)
class ViewFrames:
    """N view directions, each with a polarization reference frame, written in a frame F of the
    caller's (a camera's): unit ``d`` ``(N, 3)``, unit ``x`` perpendicular to it and
    ``y = d x x``, all float32 or all float64 (the sky computes in that type), and ``R_nf``
    ``(3, 3)`` taking F vectors to NED. Stokes in this frame have ``S1 = I p cos 2psi``,
    ``S2 = I p sin 2psi``, ``psi`` the E-vector's angle from ``x`` toward ``y``."""

    d: NDArray
    x: NDArray
    y: NDArray
    R_nf: NDArray

    def in_frame(self, v_ned: ArrayLike) -> NDArray:
        """A NED 3-vector written in F (``R_nf^T v``), in the views' dtype."""
        return (self.R_nf.T @ np.asarray(v_ned, dtype=np.float64)).astype(self.d.dtype)

    def to_ned(self, v: NDArray) -> NDArray:
        """``(N, 3)`` F vectors in NED (``v R_nf^T``), in the views' dtype."""
        return v @ self.R_nf.T.astype(v.dtype)

    def take(self, index: NDArray[np.intp]) -> ViewFrames:
        """The views at ``index``."""
        return ViewFrames(*(np.take(v, index, axis=0) for v in (self.d, self.x, self.y)), self.R_nf)


class SkyModel(ABC):
    """A sky: ``evaluate(dirs_ned, sun_ned) -> SkyRadiance``. Implementations are immutable."""

    @abstractmethod
    def evaluate(self, dirs_ned: ArrayLike, sun_ned: ArrayLike) -> SkyRadiance:
        """Radiance along unit view directions ``dirs_ned`` (N, 3) for the unit sun vector."""

    def frame_stokes(self, views: ViewFrames, sun_ned: ArrayLike) -> NDArray:
        """Stokes ``(3, N)`` (planar: ``S0, S1, S2``) along ``views.d`` in the frames
        ``(views.x, views.y)``, in the views' dtype: :meth:`evaluate` at the NED directions and
        :func:`e_vector_stokes`. A model with a closed form overrides it."""
        rad = self.evaluate(views.to_ned(views.d), sun_ned)
        return e_vector_stokes(rad, views.to_ned(views.x), views.to_ned(views.y)).astype(views.d.dtype, copy=False)


def e_vector_stokes(rad: SkyRadiance, ref_x: NDArray, ref_y: NDArray) -> NDArray:
    """Stokes ``(3, N)`` of ``rad`` in the frames ``(ref_x, ref_y)`` (orthonormal, perpendicular
    to the view directions): with ``ex = E.x``, ``ey = E.y``, ``cos 2psi = (ex^2 - ey^2) / n``,
    ``sin 2psi = 2 ex ey / n``, ``n = ex^2 + ey^2`` (unpolarized where ``n = 0``)."""
    e = rad.e_vector
    ex, ey = np.einsum("ij,ij->i", e, ref_x), np.einsum("ij,ij->i", e, ref_y)
    n = ex * ex + ey * ey
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(n > 0, rad.intensity * rad.dop / n, 0.0)
    return np.stack([np.broadcast_to(rad.intensity, k.shape), k * (ex * ex - ey * ey), 2 * k * ex * ey])


def cross_e_stokes(vx: NDArray, vy: NDArray, intensity: NDArray, k: NDArray) -> NDArray:
    """Stokes ``(3, N)`` = ``[I, k (vy^2 - vx^2), -2 k vx vy]`` of light whose E-vector is along
    ``v x d``, in frames ``(x, y = d x x)`` perpendicular to ``d``: ``vx = v.x``, ``vy = v.y``
    (the E-vector's components are ``(vy, -vx)``), ``k = I p / (vx^2 + vy^2)``."""
    out = np.empty((3,) + vx.shape, dtype=vx.dtype)
    out[0] = intensity
    np.multiply(vy - vx, vy + vx, out=out[1])
    out[1] *= k
    np.multiply(vx, vy, out=out[2])
    out[2] *= k
    out[2] *= -2.0
    return out


def check_sun(sun_ned: ArrayLike) -> NDArray[np.float64]:
    """The sun vector as a unit float64 ``(3,)``; PolnavError if it is not a finite non-zero 3-vector."""
    s = np.asarray(sun_ned, dtype=np.float64)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.linalg.norm(s) == 0:
        raise PolnavError(f"sun vector must be a finite non-zero 3-vector, got {s.tolist()}")
    return s / np.linalg.norm(s)


def check_directions(dirs_ned: ArrayLike, sun_ned: ArrayLike) -> tuple[NDArray, NDArray]:
    """Validate and normalize ``(N, 3)`` view directions and a ``(3,)`` sun vector."""
    d = np.asarray(dirs_ned, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3:
        raise PolnavError(f"view directions must have shape (N, 3), got {d.shape}")
    return unit(d), check_sun(sun_ned)


def perpendicular_e_vector(e: NDArray, d: NDArray) -> NDArray:
    """Normalize E-vectors, replacing degenerate ones (at neutral points) by any unit vector
    perpendicular to ``d``: the DoP is zero there, so the choice does not matter."""
    n = np.linalg.norm(e, axis=-1, keepdims=True)
    fallback = np.cross(d, np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    fallback /= np.linalg.norm(fallback, axis=-1, keepdims=True)
    ok = n > 1e-12
    return np.where(ok, e / np.where(ok, n, 1.0), fallback)


def rayleigh_e_vector(dirs: NDArray, sun: NDArray) -> NDArray:
    """Single-scattering E-vector ``s x d`` (docs/conventions.md), unit; arbitrary where ``d = +-s``."""
    return perpendicular_e_vector(np.cross(sun, dirs), dirs)


def rayleigh_dop(cos_gamma: ArrayLike, dop_max: float = 1.0) -> NDArray:
    """Rayleigh degree of polarization ``p_max sin^2 g / (1 + cos^2 g)`` (thesis eq. 4.20)."""
    c = np.clip(np.asarray(cos_gamma, float), -1.0, 1.0)
    return dop_max * (1.0 - c * c) / (1.0 + c * c)


@dataclass(frozen=True)
class Ground:
    """The ground below the horizon: dim and weakly polarized, E-vector horizontal.

    ``radiance`` is in daylight sky-zenith units (dimmed at twilight like the sky,
    :func:`~polnav.sky.luminance.twilight_factor`); ``dop`` is its (small) degree of polarization.
    """

    radiance: float = 0.25
    dop: float = 0.03

    def evaluate(self, dirs_ned: NDArray, sun_ned: NDArray) -> SkyRadiance:
        d = np.asarray(dirs_ned, float)
        e = perpendicular_e_vector(np.cross(d, [0.0, 0.0, 1.0]), d)
        n = len(d)
        return SkyRadiance(e, np.full(n, self.dop), np.full(n, self.level(sun_ned)))

    def level(self, sun_ned: ArrayLike) -> float:
        """Its radiance with the sun at ``sun_ned``: ``radiance`` times the twilight factor."""
        return self.radiance * twilight_factor(np.arcsin(np.clip(-np.asarray(sun_ned, float)[2], -1.0, 1.0)))

    def frame_stokes(self, views: ViewFrames, sun_ned: ArrayLike) -> NDArray:
        """:meth:`SkyModel.frame_stokes` in closed form: the E-vector along ``z x d`` (``z`` the
        NED down axis), so :func:`cross_e_stokes` with ``v = z``; unpolarized straight down."""
        z = views.in_frame([0.0, 0.0, 1.0])
        zx, zy = views.x @ z, views.y @ z
        n = zx * zx + zy * zy
        level = self.level(sun_ned)
        with np.errstate(invalid="ignore", divide="ignore"):
            k = np.where(n > 0, (level * self.dop) / n, 0.0).astype(n.dtype, copy=False)
        return cross_e_stokes(zx, zy, np.full(len(n), level, dtype=n.dtype), k)


def sky_and_ground(sky: SkyModel, ground: Ground | None, dirs_ned: ArrayLike, sun_ned: ArrayLike) -> SkyRadiance:
    """The sky above the local horizon (``d_z < 0`` in NED) and ``ground`` below it."""
    d, s = check_directions(dirs_ned, sun_ned)
    rad = sky.evaluate(d, s)
    if ground is None:
        return rad
    below = d[:, 2] > 0
    if not below.any():
        return rad
    g = ground.evaluate(d[below], s)
    e, p, i = rad.e_vector.copy(), rad.dop.copy(), rad.intensity.copy()
    e[below], p[below], i[below] = g.e_vector, g.dop, g.intensity
    return SkyRadiance(e, p, i)


def sky_and_ground_stokes(sky: SkyModel, ground: Ground | None, views: ViewFrames, sun_ned: ArrayLike) -> NDArray:
    """:meth:`SkyModel.frame_stokes` of the sky above the local horizon and of ``ground`` below
    it (``d_z > 0`` in NED), as :func:`sky_and_ground` does for the radiance."""
    s = check_sun(sun_ned)
    out = sky.frame_stokes(views, s)
    if ground is None:
        return out
    below = np.flatnonzero(views.d @ views.in_frame([0.0, 0.0, 1.0]) > 0)
    if len(below):
        out[:, below] = ground.frame_stokes(views.take(below), s)
    return out
