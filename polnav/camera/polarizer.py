"""Polarizer layouts: which polarizer angle each raw pixel sits behind (docs/conventions.md,
"Polarization in images").

Angles are in radians, measured in the image plane from image +x toward image +y (clockwise as
displayed), modulo pi; the layouts store them reduced to ``[0, pi)``. Stokes vectors are in the
image frame and stacked on the last axis ``(..., 3) = (S0, S1, S2)`` with
``S1 = S0 p cos 2AoP``, ``S2 = S0 p sin 2AoP``.

* :func:`analyzer_intensity` / :func:`analyzer_matrix` -- the forward model of a linear
  polarizer with a finite extinction ratio.
* :class:`DofpLayout` -- a division-of-focal-plane 2x2 mosaic (default Sony IMX250MZR
  ``[[90, 45], [135, 0]]`` degrees, rows top to bottom).
* :class:`StackLayout` -- one image per polarizer angle (e.g. the thesis' 3-CCD camera).
* :class:`PolarizerSpec` -- the camera file's ``polarizer`` block; :func:`layout_from_spec`
  builds its layout.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError

__all__ = [
    "SONY_PATTERN_DEG",
    "DofpLayout",
    "PolarizerSpec",
    "StackLayout",
    "analyzer_intensity",
    "analyzer_matrix",
    "layout_from_spec",
    "n_distinct_mod180",
    "principal_transmittances",
]

#: Sony IMX250MZR / IMX253MZR pattern, rows top to bottom, degrees.
SONY_PATTERN_DEG: tuple[tuple[float, float], tuple[float, float]] = ((90.0, 45.0), (135.0, 0.0))
#: Two polarizer angles closer than this modulo 180 deg are one angle.
_ANGLE_TOL_DEG = 1e-6

#: Bilinear kernel for one channel of a 2x2 mosaic, zero-filled between its samples.
_BILINEAR_KERNEL = np.array([[1.0, 2.0, 1.0], [2.0, 4.0, 2.0], [1.0, 2.0, 1.0]]) / 4.0


def principal_transmittances(extinction_ratio: float = np.inf) -> tuple[float, float]:
    """``(k1, k2) = (1, 1/ER)``: the intensity transmittances of a linear polarizer along and
    across its axis. ``extinction_ratio`` must be > 1 (``inf`` for an ideal polarizer)."""
    er = float(extinction_ratio)
    if not er > 1.0:  # also rejects NaN
        raise PolnavError(f"extinction_ratio must be > 1 (inf for an ideal polarizer), got {extinction_ratio!r}")
    return 1.0, (0.0 if np.isinf(er) else 1.0 / er)


def analyzer_intensity(stokes: ArrayLike, angle_rad: ArrayLike, extinction_ratio: float = np.inf) -> NDArray:
    """Intensity behind a linear polarizer at ``angle_rad`` (image frame, from +x toward +y).

    ``I = ((k1 + k2) S0 + (k1 - k2)(S1 cos 2phi + S2 sin 2phi)) / 2`` with ``k1 = 1``,
    ``k2 = 1 / extinction_ratio``; the ideal polarizer (``extinction_ratio=inf``) passes
    ``(S0 + S1 cos 2phi + S2 sin 2phi) / 2``.

    ``stokes`` is ``(..., 3)`` in the image frame; ``angle_rad`` broadcasts against
    ``stokes[..., 0]`` (e.g. a per-pixel angle map, or a trailing axis of ``n`` angles against
    ``stokes[..., None, :]``). Returns float64 of the broadcast shape.
    """
    s = np.asarray(stokes, dtype=np.float64)
    if s.ndim < 1 or s.shape[-1] != 3:
        raise PolnavError(f"stokes must have shape (..., 3), got {s.shape}")
    phi = np.asarray(angle_rad, dtype=np.float64)
    k1, k2 = principal_transmittances(extinction_ratio)
    try:
        return 0.5 * ((k1 + k2) * s[..., 0] + (k1 - k2) * (s[..., 1] * np.cos(2 * phi) + s[..., 2] * np.sin(2 * phi)))
    except ValueError as exc:
        raise PolnavError(f"angle_rad of shape {phi.shape} does not broadcast against stokes {s.shape}") from exc


def analyzer_matrix(angles_rad: ArrayLike, extinction_ratio: float = np.inf) -> NDArray[np.float64]:
    """``(n, 3)`` matrix ``A`` with ``I = A @ S`` for polarizers at ``angles_rad`` (``(n,)``):
    rows ``0.5 [k1 + k2, (k1 - k2) cos 2phi, (k1 - k2) sin 2phi]`` (see
    :func:`analyzer_intensity`)."""
    phi = np.asarray(angles_rad, dtype=np.float64)
    if phi.ndim != 1 or phi.size == 0 or not np.all(np.isfinite(phi)):
        raise PolnavError(f"angles_rad must be a non-empty 1-D array of finite angles, got {angles_rad!r}")
    k1, k2 = principal_transmittances(extinction_ratio)
    cols = [np.full_like(phi, k1 + k2), (k1 - k2) * np.cos(2 * phi), (k1 - k2) * np.sin(2 * phi)]
    return 0.5 * np.stack(cols, axis=-1)


def _reduce(angles_rad: NDArray) -> NDArray:
    """Angles modulo pi in ``[0, pi)`` (values within 1e-12 of pi fold to 0)."""
    a = np.mod(angles_rad, np.pi)
    return np.where(np.isclose(a, np.pi, rtol=0.0, atol=1e-12), 0.0, a)


class DofpLayout:
    """A division-of-focal-plane mosaic: a raw frame whose 2x2 cells carry four polarizers.

    ``pattern_deg`` is the 2x2 cell in degrees, rows top to bottom (the camera-file
    ``polarizer.pattern_deg``); the default is the Sony IMX250MZR / IMX253MZR
    ``[[90, 45], [135, 0]]``: raw pixel ``(v, u)`` (row, column) sits behind
    ``pattern_deg[v % 2][u % 2]``.

    **Channel order** (the last axis of :meth:`split_superpixels`, :meth:`interpolate` and the
    input of :meth:`mosaic`): the four cell angles reduced to ``[0, 180)`` degrees, ascending;
    ties (a repeated angle) keep raster order (row 0 col 0, row 0 col 1, row 1 col 0, row 1
    col 1). For the Sony pattern that is 0, 45, 90, 135 degrees. :attr:`angles_rad` lists them,
    :attr:`cell_of_channel` gives each channel's ``(row, col)`` in the cell and
    :attr:`channel_map` each cell's channel.

    Instances are immutable; the arrays they expose are read-only.
    """

    __slots__ = ("_angles_rad", "_cell_of_channel", "_channel_map", "_pattern_deg")

    def __init__(self, pattern_deg: ArrayLike = SONY_PATTERN_DEG):
        p = np.asarray(pattern_deg, dtype=np.float64)
        if p.shape != (2, 2):
            raise PolnavError(f"pattern_deg must be 2x2 (rows top to bottom), got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise PolnavError(f"pattern_deg must be finite, got {p.tolist()}")
        reduced = _reduce(np.deg2rad(p)).ravel()
        order = np.argsort(reduced, kind="stable")  # raster order breaks ties
        channel_map = np.empty(4, dtype=np.intp)
        channel_map[order] = np.arange(4)
        self._pattern_deg = _readonly(p)
        self._angles_rad = _readonly(reduced[order])
        self._cell_of_channel = _readonly(np.stack(np.divmod(order, 2), axis=-1).astype(np.intp))
        self._channel_map = _readonly(channel_map.reshape(2, 2))

    # -- description --------------------------------------------------------------------
    @property
    def pattern_deg(self) -> NDArray[np.float64]:
        """The 2x2 cell as given, degrees, rows top to bottom."""
        return self._pattern_deg

    @property
    def angles_rad(self) -> NDArray[np.float64]:
        """``(4,)`` polarizer angle of each channel, radians in ``[0, pi)``, channel order."""
        return self._angles_rad

    @property
    def n_channels(self) -> int:
        return 4

    @property
    def cell_of_channel(self) -> NDArray[np.intp]:
        """``(4, 2)``: ``(row, col)`` within the 2x2 cell of each channel."""
        return self._cell_of_channel

    @property
    def channel_map(self) -> NDArray[np.intp]:
        """``(2, 2)``: the channel index of each cell position."""
        return self._channel_map

    def __repr__(self) -> str:
        return f"DofpLayout(pattern_deg={self._pattern_deg.tolist()})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, DofpLayout) and np.array_equal(self._pattern_deg, other._pattern_deg)

    def __hash__(self) -> int:
        return hash(("dofp", self._pattern_deg.tobytes()))

    # -- geometry -----------------------------------------------------------------------
    def angle_map(self, height: int, width: int) -> NDArray[np.float64]:
        """``(height, width)`` polarizer angle of each raw pixel, radians in ``[0, pi)``
        (image frame, from +x toward +y). Odd sizes are allowed (the cell is tiled and
        cropped)."""
        h, w = _positive_size(height, width)
        cell = self._angles_rad[self._channel_map]
        return np.tile(cell, ((h + 1) // 2, (w + 1) // 2))[:h, :w]

    def channel_index_map(self, height: int, width: int) -> NDArray[np.intp]:
        """``(height, width)`` channel index of each raw pixel."""
        h, w = _positive_size(height, width)
        return np.tile(self._channel_map, ((h + 1) // 2, (w + 1) // 2))[:h, :w]

    @staticmethod
    def superpixel_centers(height: int, width: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(u, v)`` pixel coordinates (column, row; origin at the centre of the top-left raw
        pixel) of the superpixel centres of a ``height x width`` raw frame, each
        ``(height // 2, width // 2)``: superpixel ``(i, j)`` covers rows ``2i..2i+1``, columns
        ``2j..2j+1`` and is centred at ``u = 2j + 0.5``, ``v = 2i + 0.5``."""
        h, w = _positive_size(height, width)
        _check_even(h, w, "raw frame")
        v, u = np.meshgrid(2.0 * np.arange(h // 2) + 0.5, 2.0 * np.arange(w // 2) + 0.5, indexing="ij")
        return u, v

    # -- frames -------------------------------------------------------------------------
    def split_superpixels(self, raw: ArrayLike) -> NDArray:
        """``(H, W)`` raw mosaic -> ``(H/2, W/2, 4)`` superpixels in channel order, dtype kept.

        Superpixel ``(i, j)`` holds the four samples of rows ``2i..2i+1``, columns
        ``2j..2j+1``; its centre is at ``u = 2j + 0.5``, ``v = 2i + 0.5``
        (:meth:`superpixel_centers`). The four samples are half a pixel off that centre (no
        resampling is done here; see :meth:`interpolate`).
        """
        r = self._check_raw(raw)
        return np.stack([r[rr::2, cc::2] for rr, cc in self._cell_of_channel], axis=-1)

    def interpolate(self, raw: ArrayLike) -> NDArray[np.float64]:
        """``(H, W)`` raw mosaic -> ``(H, W, 4)`` float64 full-resolution channels.

        Each channel is bilinearly interpolated from its own samples (the zero-filled sparse
        channel convolved with ``[[1, 2, 1], [2, 4, 2], [1, 2, 1]] / 4`` by ``cv2.filter2D``).
        Every pixel keeps its measured value in its own channel exactly. The border uses
        ``BORDER_REFLECT_101``, which maps each channel's sample lattice onto itself, so at the
        first/last row or column a missing value is the mean of the nearest same-channel samples
        (nearest-neighbour extrapolation across the edge) -- never a blend with zeros. Linear
        ramps are reproduced exactly away from the outermost row and column.
        """
        r = self._check_raw(raw)
        h, w = r.shape
        idx = self.channel_index_map(h, w)
        values = r.astype(np.float64)[..., None]
        sparse = np.zeros((h, w, 4), dtype=np.float64)
        np.put_along_axis(sparse, idx[..., None], values, axis=-1)
        dense = cv2.filter2D(sparse, cv2.CV_64F, _BILINEAR_KERNEL, borderType=cv2.BORDER_REFLECT_101)
        dense = np.asarray(dense, dtype=np.float64).reshape(h, w, 4)
        np.put_along_axis(dense, idx[..., None], values, axis=-1)  # own values bit-exact
        return dense

    def mosaic(self, channels: ArrayLike) -> NDArray:
        """``(H, W, 4)`` channels (channel order) -> ``(H, W)`` raw mosaic: each pixel takes its
        own channel. dtype kept. Inverse of :meth:`interpolate` on its own-channel values."""
        c = np.asarray(channels)
        if c.ndim != 3 or c.shape[-1] != 4:
            raise PolnavError(f"channels must have shape (H, W, 4), got {c.shape}")
        h, w = c.shape[:2]
        _check_even(h, w, "channels")
        idx = self.channel_index_map(h, w)
        return np.take_along_axis(c, idx[..., None], axis=-1)[..., 0]

    def _check_raw(self, raw: ArrayLike) -> NDArray:
        r = np.asarray(raw)
        if r.ndim != 2:
            raise PolnavError(f"a DoFP raw frame must be 2-D (H, W), got shape {r.shape}")
        if not (np.issubdtype(r.dtype, np.number) and not np.issubdtype(r.dtype, np.complexfloating)):
            raise PolnavError(f"a DoFP raw frame must be real numbers, got dtype {r.dtype}")
        _check_even(*r.shape, "raw frame")
        return r


class StackLayout:
    """One image per polarizer angle (``polarizer.layout = "stack"``), e.g. ``[0, 45, 90]`` or
    ``[0, 60, 120]`` degrees. The channel order is the order of ``angles_deg``; the angles must
    hold at least three distinct values modulo 180 degrees.

    Instances are immutable; the arrays they expose are read-only.
    """

    __slots__ = ("_angles_deg", "_angles_rad")

    def __init__(self, angles_deg: ArrayLike):
        a = np.asarray(angles_deg, dtype=np.float64)
        if a.ndim != 1 or not np.all(np.isfinite(a)):
            raise PolnavError(f"angles_deg must be a 1-D list of finite angles, got {angles_deg!r}")
        reduced = _reduce(np.deg2rad(a))
        if n_distinct_mod180(a) < 3:
            raise PolnavError(f"angles_deg must hold at least 3 distinct angles modulo 180 deg (a polarizer "
                              f"stack), got {a.tolist()}")
        self._angles_deg = _readonly(a)
        self._angles_rad = _readonly(reduced)

    @property
    def angles_deg(self) -> NDArray[np.float64]:
        """The angles as given, degrees, channel order."""
        return self._angles_deg

    @property
    def angles_rad(self) -> NDArray[np.float64]:
        """``(n,)`` polarizer angles, radians in ``[0, pi)``, channel order."""
        return self._angles_rad

    @property
    def n_channels(self) -> int:
        return int(self._angles_rad.size)

    def __repr__(self) -> str:
        return f"StackLayout(angles_deg={self._angles_deg.tolist()})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, StackLayout) and np.array_equal(self._angles_deg, other._angles_deg)

    def __hash__(self) -> int:
        return hash(("stack", self._angles_deg.tobytes()))

    def stack(self, images: Sequence[ArrayLike] | ArrayLike) -> NDArray:
        """``n`` images (a sequence of ``(H, W)`` arrays or one ``(n, H, W)`` array, in channel
        order) -> ``(H, W, n)``. dtype kept (numpy promotion if the images differ)."""
        if isinstance(images, np.ndarray):
            if images.ndim != 3:
                raise PolnavError(f"a stack array must have shape (n, H, W), got {images.shape}")
            imgs = list(images)
        else:
            imgs = [np.asarray(im) for im in images]
        n = self.n_channels
        if len(imgs) != n:
            raise PolnavError(f"expected {n} images (one per angle {self._angles_deg.tolist()} deg), got {len(imgs)}")
        shapes = {im.shape for im in imgs}
        if len(shapes) != 1:
            raise PolnavError(f"the stack images must all have one shape, got {sorted(shapes)}")
        (shape,) = shapes
        if len(shape) != 2 or 0 in shape:
            raise PolnavError(f"each stack image must be a non-empty 2-D (H, W) array, got shape {shape}")
        return np.stack(imgs, axis=-1)


@dataclass(frozen=True)
class PolarizerSpec:
    """The camera file's ``polarizer`` block: ``layout`` ``"dofp"`` (one raw mosaic frame, 2x2
    ``pattern_deg``, rows top to bottom, default :data:`SONY_PATTERN_DEG`; four distinct angles
    modulo 180 deg) or ``"stack"`` (one image per angle of ``angles_deg``, at least three
    distinct modulo 180 deg). Angles are degrees from image +x toward image +y; the field the
    layout does not take is None. Raises PolnavError naming the bad field."""

    layout: str = "dofp"
    pattern_deg: tuple[tuple[float, float], tuple[float, float]] | None = None
    angles_deg: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.layout == "dofp":
            if self.angles_deg is not None:
                raise PolnavError('polarizer.angles_deg applies to layout "stack" only (a dofp camera has pattern_deg)')
            p = np.asarray(SONY_PATTERN_DEG if self.pattern_deg is None else self.pattern_deg, dtype=np.float64)
            _in_block(DofpLayout, p)  # shape and finiteness
            if n_distinct_mod180(p.ravel()) != 4:
                raise PolnavError(f"polarizer.pattern_deg must hold 4 distinct angles modulo 180 deg, got {p.tolist()}")
            object.__setattr__(self, "pattern_deg", (tuple(p[0].tolist()), tuple(p[1].tolist())))
        elif self.layout == "stack":
            if self.pattern_deg is not None:
                raise PolnavError('polarizer.pattern_deg applies to layout "dofp" only (a stack has angles_deg)')
            if self.angles_deg is None:
                raise PolnavError('polarizer layout "stack" needs angles_deg')
            a = _in_block(StackLayout, self.angles_deg).angles_deg
            object.__setattr__(self, "angles_deg", tuple(a.tolist()))
        else:
            raise PolnavError(f'polarizer layout must be "dofp" or "stack", got {self.layout!r}')


def _in_block(layout: type, angles: ArrayLike) -> DofpLayout | StackLayout:
    """``layout(angles)``, its error named as the camera file's ``polarizer`` block field."""
    try:
        return layout(angles)
    except PolnavError as e:
        raise PolnavError(f"polarizer.{e}") from None


def layout_from_spec(spec: PolarizerSpec) -> DofpLayout | StackLayout:
    """The layout a :class:`PolarizerSpec` describes."""
    if spec.layout == "dofp":
        return DofpLayout(spec.pattern_deg)
    return StackLayout(spec.angles_deg)


def n_distinct_mod180(angles_deg: ArrayLike) -> int:
    """Number of distinct angles modulo 180 deg (within 1e-6 deg, with wrap-around)."""
    a = np.sort(np.mod(np.asarray(angles_deg, dtype=np.float64).ravel(), 180.0))
    if a.size == 0:
        return 0
    n = 1 + int(np.sum(np.diff(a) > _ANGLE_TOL_DEG))
    if n > 1 and a[0] + 180.0 - a[-1] <= _ANGLE_TOL_DEG:
        n -= 1
    return n


# -- helpers -------------------------------------------------------------------------------
def _readonly(a: NDArray) -> NDArray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _positive_size(height: int, width: int) -> tuple[int, int]:
    try:
        h, w = int(height), int(width)
    except (TypeError, ValueError) as exc:
        raise PolnavError(f"height and width must be integers, got {height!r}, {width!r}") from exc
    if h != height or w != width or h <= 0 or w <= 0:
        raise PolnavError(f"height and width must be positive integers, got {height!r}, {width!r}")
    return h, w


def _check_even(h: int, w: int, what: str) -> None:
    if h == 0 or w == 0 or h % 2 or w % 2:
        raise PolnavError(f"a DoFP {what} needs even, non-zero height and width, got {h} x {w}")
