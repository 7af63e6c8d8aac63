"""Clouds over any sky: patches with low DoP, perturbed AoP and raised intensity.

A cloud layer is an opacity ``tau(d)`` in [0, 1] over view directions, fixed in the world
(NED) frame. Under opacity ``tau`` the base sky's radiance becomes
``p = p_sky (1 - tau (1 - dop_factor))``, ``E`` turned about ``d`` by ``tau * g(d)`` and
``I = (1 - tau) I_sky + tau * brightness``, where ``g`` is a smooth random AoP perturbation
field with standard deviation ``aop_sigma_deg``.

Random layers are sums of Gaussian bumps on the sphere (angular widths 4 to 20 deg), cut at
the level that covers ``cover`` of the upper hemisphere (by area) with a soft edge. A given
mask is any function of NED directions returning the opacity.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.geometry import rotate_about_axis, unit
from polnav.sky.model import SkyModel, SkyRadiance, check_directions

__all__ = ["CloudySky", "fibonacci_hemisphere", "random_cloud_field"]

OpacityFn = Callable[[NDArray], NDArray]


def fibonacci_hemisphere(n: int) -> NDArray:
    """``n`` area-uniform directions on the upper hemisphere (NED, ``z <= 0``)."""
    k = np.arange(n) + 0.5
    cos_z = 1.0 - k / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    s = np.sqrt(1.0 - cos_z**2)
    return np.stack([s * np.cos(phi), s * np.sin(phi), -cos_z], -1)


@dataclass(frozen=True)
class _BumpField:
    centers: NDArray
    inv_two_w2: NDArray
    weights: NDArray

    def __call__(self, d: NDArray) -> NDArray:
        return np.exp((d @ self.centers.T - 1.0) * self.inv_two_w2) @ self.weights


def random_cloud_field(rng: np.random.Generator, n_bumps: int = 60) -> tuple[_BumpField, _BumpField]:
    """Two independent smooth random fields: cloud density and AoP perturbation."""
    def bumps(weights: NDArray) -> _BumpField:
        c = unit(rng.normal(size=(n_bumps, 3)))
        c[:, 2] = -np.abs(c[:, 2])
        w = np.deg2rad(rng.uniform(4.0, 20.0, n_bumps))
        return _BumpField(c, 1.0 / (w * w), weights)

    return bumps(rng.uniform(0.5, 1.0, n_bumps)), bumps(rng.normal(size=n_bumps))


@dataclass(frozen=True)
class CloudySky(SkyModel):
    """``base`` sky under clouds covering ``cover`` (0..1) of the upper hemisphere, drawn from
    ``seed``; or under a given ``opacity`` function of NED directions (then ``cover`` is unused)."""

    base: SkyModel
    cover: float = 0.3
    seed: int = 0
    opacity: OpacityFn | None = None
    dop_factor: float = 0.1
    aop_sigma_deg: float = 15.0
    brightness: float = 2.0
    edge: float = 0.15
    _fields: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.cover <= 1.0:
            raise PolnavError(f"cloud cover must be a fraction in [0, 1], got {self.cover}")
        if not 0.0 <= self.dop_factor <= 1.0:
            raise PolnavError(f"dop_factor must be in [0, 1], got {self.dop_factor}")
        rng = np.random.default_rng(self.seed)
        density, aop = random_cloud_field(rng)
        sample = fibonacci_hemisphere(20000)
        dv = density(sample)
        level = np.quantile(dv, 1.0 - self.cover) if self.cover > 0 else np.inf
        spread = (dv.max() - dv.min()) * self.edge
        aop_scale = 1.0 / max(aop(sample).std(), 1e-12)
        object.__setattr__(self, "_fields", (density, level, spread, aop, aop_scale))

    def cloud_opacity(self, dirs_ned: NDArray) -> NDArray:
        """Opacity in [0, 1] along unit NED directions."""
        if self.opacity is not None:
            return np.clip(np.asarray(self.opacity(dirs_ned), float), 0.0, 1.0)
        density, level, spread, _, _ = self._fields
        if not np.isfinite(level):
            return np.zeros(len(dirs_ned))
        x = np.clip((density(dirs_ned) - level) / spread + 0.5, 0.0, 1.0)
        return x * x * (3 - 2 * x)

    def evaluate(self, dirs_ned: ArrayLike, sun_ned: ArrayLike) -> SkyRadiance:
        d, s = check_directions(dirs_ned, sun_ned)
        clear = self.base.evaluate(d, s)
        tau = self.cloud_opacity(d)
        _, _, _, aop, aop_scale = self._fields
        turn = tau * np.deg2rad(self.aop_sigma_deg) * aop(d) * aop_scale
        return SkyRadiance(
            rotate_about_axis(clear.e_vector, d, turn),
            clear.dop * (1.0 - tau * (1.0 - self.dop_factor)),
            (1.0 - tau) * clear.intensity + tau * self.brightness,
        )
