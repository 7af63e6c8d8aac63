"""The sky-model interface: what a sky looks like along view directions.

A sky model maps view directions ``d`` (N x 3, unit, NED) and the sun vector ``s`` (NED) to a
:class:`SkyRadiance`: the E-vector (a sign-free unit 3-vector perpendicular to ``d``), the
degree of linear polarization and the intensity. Stokes follow in any reference frame given by a
reference axis per direction (:meth:`SkyRadiance.stokes`), which is how cameras read it.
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
    "check_directions",
    "perpendicular_e_vector",
    "rayleigh_dop",
    "rayleigh_e_vector",
    "sky_and_ground",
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
        psi = self.aop_in_frame(dirs, ref_x)
        ip = self.intensity * self.dop
        return np.stack([self.intensity, ip * np.cos(2 * psi), ip * np.sin(2 * psi)], axis=-1)


class SkyModel(ABC):
    """A sky: ``evaluate(dirs_ned, sun_ned) -> SkyRadiance``. Implementations are immutable."""

    @abstractmethod
    def evaluate(self, dirs_ned: ArrayLike, sun_ned: ArrayLike) -> SkyRadiance:
        """Radiance along unit view directions ``dirs_ned`` (N, 3) for the unit sun vector."""


def check_directions(dirs_ned: ArrayLike, sun_ned: ArrayLike) -> tuple[NDArray, NDArray]:
    """Validate and normalize ``(N, 3)`` view directions and a ``(3,)`` sun vector."""
    d = np.asarray(dirs_ned, dtype=np.float64)
    s = np.asarray(sun_ned, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3:
        raise PolnavError(f"view directions must have shape (N, 3), got {d.shape}")
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.linalg.norm(s) == 0:
        raise PolnavError(f"sun vector must be a finite non-zero 3-vector, got {s.tolist()}")
    return unit(d), s / np.linalg.norm(s)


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
        level = self.radiance * twilight_factor(np.arcsin(np.clip(-sun_ned[2], -1.0, 1.0)))
        return SkyRadiance(e, np.full(n, self.dop), np.full(n, level))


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
