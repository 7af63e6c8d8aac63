"""Forward model: a sky seen by a camera at an attitude, to the raw frames it records.

``ray (camera) --R_nb R_body_camera--> direction (NED) --sky--> E, p, I --lens axes--> image
Stokes --polarizer--> intensity --sensor--> DN``. Directions below the local horizon see the
ground (:class:`~polnav.sky.model.Ground`); pixels outside the lens' field of view see nothing.

A frame is rendered from per-camera maps computed once (:func:`render_maps`: the pixels inside
the field of view, their rays and polarization frames in float32, the lens' Stokes transfer),
block by block in the camera frame (:meth:`~polnav.sky.model.SkyModel.frame_stokes`). A DoFP
pixel behind a lens needs only its own analyzer, so its Stokes are taken in the frame of its
polarizer (``x`` along the polarizer's axis): ``I = ((k1 + k2) S0 + (k1 - k2) S1) / 2``.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera._arrays import readonly
from polnav.camera.camera import Camera
from polnav.camera.polarizer import principal_transmittances
from polnav.camera.sensor import thesis_gaussian_noise, thesis_speckle_noise
from polnav.errors import PolnavError
from polnav.geometry import check_rotation
from polnav.sky.model import Ground, SkyModel, ViewFrames, sky_and_ground_stokes

__all__ = [
    "AUTO_EXPOSURE_FILL",
    "AUTO_EXPOSURE_MAX_GAIN",
    "NoiseSpec",
    "RenderMaps",
    "RenderedFrames",
    "Scene",
    "auto_exposure",
    "camera_to_ned",
    "render_frames",
    "render_intensities",
    "render_maps",
    "scene_stokes",
]

#: Pixels rendered at once: a block's float32 temporaries stay in the CPU's caches, and
#: numpy's per-call overhead is spread over enough pixels (2^14 to 2^17 measured within 10 %).
_CHUNK_PIXELS = 1 << 16
#: Auto exposure puts the brightest analyzer intensity at this fraction of full well...
AUTO_EXPOSURE_FILL = 0.8
#: ...unless that needs more than this many times the exposure that fills it with a daylight
#: zenith (radiance 1): a camera's longest exposure and highest gain (night stays dark).
AUTO_EXPOSURE_MAX_GAIN = 1000.0


@dataclass(frozen=True)
class Scene:
    """What the camera looks at: a sky, the sun (unit, NED), the body attitude ``R_nb``
    (body FRD to NED) and the ground below the horizon (None: sky everywhere)."""

    sky: SkyModel
    sun_ned: NDArray[np.float64]
    R_nb: NDArray[np.float64]
    ground: Ground | None = field(default_factory=Ground)

    def __post_init__(self) -> None:
        s = np.asarray(self.sun_ned, dtype=np.float64)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.linalg.norm(s) == 0:
            raise PolnavError(f"sun_ned must be a finite non-zero 3-vector, got {s.tolist()}")
        object.__setattr__(self, "sun_ned", s / np.linalg.norm(s))
        object.__setattr__(self, "R_nb", check_rotation(self.R_nb, "R_nb"))


@dataclass(frozen=True)
class NoiseSpec:
    """``kind``: ``none`` (quantization only), ``sensor`` (shot + read noise), or the thesis'
    ``gaussian`` (``mean``, ``var``) and ``speckle`` (``var``) of its section 5.2.3, applied to
    each polarizer image scaled to [0, 1] after a noise-free exposure."""

    kind: str = "sensor"
    mean: float = 0.0
    var: float = 0.0

    @classmethod
    def parse(cls, text: str) -> NoiseSpec:
        """``none`` | ``sensor`` | ``gaussian:MEAN,VAR`` | ``speckle:VAR``."""
        kind, _, params = text.partition(":")
        try:
            values = [float(x) for x in params.split(",")] if params else []
        except ValueError:
            raise PolnavError(f"noise parameters must be numbers, got {text!r}") from None
        if kind in ("none", "sensor") and not values:
            return cls(kind)
        if kind == "gaussian" and len(values) == 2 and values[1] >= 0:
            return cls(kind, values[0], values[1])
        if kind == "speckle" and len(values) == 1 and values[0] >= 0:
            return cls(kind, 0.0, values[0])
        raise PolnavError(f"noise must be none, sensor, gaussian:MEAN,VAR or speckle:VAR (VAR >= 0), got {text!r}")


@dataclass(frozen=True)
class RenderedFrames:
    """The raw frames (one for DoFP, one per angle for a stack) and the exposure used."""

    frames: list[NDArray]
    exposure_e_per_unit: float


@dataclass(frozen=True, eq=False)
class RenderMaps:
    """A camera's scene-independent render work (:func:`render_maps`), for its ``n`` pixels
    inside the field of view (the finite :attr:`~polnav.camera.camera.Camera.pixel_rays`):
    ``inside`` ``(H, W)``, True there (the pixels in row-major order); ``d`` ``(n, 3)`` their
    rays and ``x``, ``y = d x x`` the frames their Stokes are taken in, float32 (camera frame);
    ``transfer`` the lens' :meth:`~polnav.camera.lens.LensModel.stokes_transfer` as planar
    float32 ``(3, 3, n)`` (None: identity); ``analyzers`` one ``(cos 2a, sin 2a)`` per image,
    ``a`` each pixel's polarizer angle in that frame (numbers, or ``(n,)`` float32 for a DoFP
    mosaic behind a mirror). The arrays are read-only."""

    inside: NDArray[np.bool_]
    d: NDArray[np.float32]
    x: NDArray[np.float32]
    y: NDArray[np.float32]
    transfer: NDArray[np.float32] | None
    analyzers: list[tuple[float | NDArray[np.float32], float | NDArray[np.float32]]]


_MAPS: weakref.WeakKeyDictionary[Camera, RenderMaps] = weakref.WeakKeyDictionary()


def render_maps(camera: Camera) -> RenderMaps:
    """The camera's :class:`RenderMaps`, computed on first use and cached with the camera.

    A lens without a Stokes transfer and a DoFP mosaic: each pixel's frame is its polarizer's,
    ``x = cos a a_x + sin a a_y``, ``y = cos a a_y - sin a a_x`` (``a_x``, ``a_y = d x a_x`` the
    lens' :attr:`~polnav.camera.camera.Camera.pixel_axes`), analyzed at angle 0. Otherwise the
    frame is ``(a_x, a_y)`` and each image's polarizer angles are the layout's."""
    maps = _MAPS.get(camera)
    if maps is None:
        maps = _MAPS.setdefault(camera, _build_maps(camera))
    return maps


def _build_maps(camera: Camera) -> RenderMaps:
    inside = np.isfinite(camera.pixel_rays[..., 0])
    index = np.flatnonzero(inside)
    rays = np.take(camera.pixel_rays.reshape(-1, 3), index, axis=0)
    transfer = camera.lens.stokes_transfer(rays) if len(index) else None
    fused = camera.is_dofp and transfer is None
    if camera.is_dofp:
        a = camera.layout.angles_rad
        row, col = np.divmod(index, camera.width)
        channel = camera.layout.channel_map[row % 2, col % 2]
        analyzers = [(1.0, 0.0)] if fused else [tuple(readonly(np.take(f(2 * a).astype(np.float32), channel))
                                                      for f in (np.cos, np.sin))]
    else:
        analyzers = [(float(np.cos(2 * a)), float(np.sin(2 * a))) for a in camera.layout.angles_rad]
    d, x, y = (np.empty(rays.shape, dtype=np.float32) for _ in range(3))
    axes = camera.pixel_axes.reshape(-1, 3)
    for i in range(0, len(index), _CHUNK_PIXELS):  # float64 in cache-sized blocks, rounded once
        sl = slice(i, i + _CHUNK_PIXELS)
        ax = np.take(axes, index[sl], axis=0)
        ay = np.cross(rays[sl], ax)
        if fused:
            c, s = (np.take(f(a), channel[sl])[:, None] for f in (np.cos, np.sin))
            ax, ay = c * ax + s * ay, c * ay - s * ax
        d[sl], x[sl], y[sl] = rays[sl], ax, ay
    planar = None if transfer is None else readonly(np.ascontiguousarray(np.moveaxis(transfer, 0, -1), np.float32))
    return RenderMaps(readonly(inside), readonly(d), readonly(x), readonly(y), planar, analyzers)


def camera_to_ned(camera: Camera, scene: Scene) -> NDArray[np.float64]:
    """``R_nc = R_nb @ R_body_camera``: camera vectors to NED."""
    return scene.R_nb @ camera.R_body_camera


def _frame_stokes(scene: Scene, R_nc: NDArray, d: NDArray, x: NDArray, y: NDArray,
                  transfer: NDArray | None) -> NDArray:
    """Stokes ``(3, n)`` behind the lens along camera rays ``d`` in the frames ``(x, y)`` (camera
    frame, their dtype): the scene's sky and ground, then the planar ``(3, 3, n)`` transfer."""
    s = sky_and_ground_stokes(scene.sky, scene.ground, ViewFrames(d, x, y, R_nc), scene.sun_ned)
    return s if transfer is None else np.einsum("ijn,jn->in", transfer, s)


def scene_stokes(camera: Camera, scene: Scene, rays_camera: ArrayLike,
                 axes_camera: ArrayLike | None = None) -> NDArray[np.float64]:
    """Image-frame Stokes ``(..., 3)`` seen along camera rays ``(..., 3)``; 0 where a ray is NaN
    (outside the field of view). ``axes_camera``: the rays' polarization axes if already known.
    The lens' :meth:`~polnav.camera.lens.LensModel.stokes_transfer` (a mirror's reflection)
    is applied when it has one. Computed in float64 (the reference the render is checked against)."""
    rays = np.asarray(rays_camera, dtype=np.float64)
    shape = rays.shape[:-1]
    flat = rays.reshape(-1, 3)
    ok = np.isfinite(flat[:, 0])
    out = np.zeros((len(flat), 3))
    if not ok.any():
        return out.reshape(shape + (3,))
    d = flat[ok]
    ax = camera.lens.polarization_axes(d) if axes_camera is None else np.asarray(axes_camera, np.float64).reshape(-1, 3)[ok]
    ay = np.cross(d, ax)
    transfer = camera.lens.stokes_transfer(d)
    planar = None if transfer is None else np.moveaxis(transfer, 0, -1)
    R_nc = camera_to_ned(camera, scene)
    idx = np.flatnonzero(ok)
    for i in range(0, len(d), _CHUNK_PIXELS):
        sl = slice(i, i + _CHUNK_PIXELS)
        t = None if planar is None else planar[..., sl]
        out[idx[sl]] = _frame_stokes(scene, R_nc, d[sl], ax[sl], ay[sl], t).T
    return out.reshape(shape + (3,))


def render_intensities(camera: Camera, scene: Scene) -> list[NDArray[np.float64]]:
    """Noise-free intensities behind each pixel's polarizer, in sky radiance units: one
    ``(H, W)`` mosaic for DoFP (each pixel its own ray and angle), one image per angle for a
    stack. :func:`analyzer_intensity <polnav.camera.polarizer.analyzer_intensity>`'s
    ``I = ((k1 + k2) S0 + (k1 - k2)(S1 cos 2a + S2 sin 2a)) / 2`` on the Stokes of
    :func:`render_maps`' frames, computed in float32 (relative error ~1e-6)."""
    maps = render_maps(camera)
    k1, k2 = principal_transmittances(camera.sensor.extinction_ratio)
    even, odd = 0.5 * (k1 + k2), 0.5 * (k1 - k2)
    R_nc = camera_to_ned(camera, scene)
    n = len(maps.d)
    values = np.empty((len(maps.analyzers), n), dtype=np.float32)
    for i in range(0, n, _CHUNK_PIXELS):
        sl = slice(i, i + _CHUNK_PIXELS)
        t = None if maps.transfer is None else maps.transfer[..., sl]
        s = _frame_stokes(scene, R_nc, maps.d[sl], maps.x[sl], maps.y[sl], t)
        for out, analyzer in zip(values[:, sl], maps.analyzers):
            c2, s2 = (v if np.ndim(v) == 0 else v[sl] for v in analyzer)
            np.multiply(s[1], c2, out=out)
            out += s[2] * s2
            out *= odd
            out += even * s[0]
    images = []
    for v in values:
        img = np.zeros((camera.height, camera.width))
        img[maps.inside] = v
        images.append(img)
    return images


def auto_exposure(camera: Camera, intensities: list[NDArray]) -> float:
    """Electrons per radiance unit that put the brightest pixel at 80 % of full well, capped at
    :data:`AUTO_EXPOSURE_MAX_GAIN` times the exposure for a radiance of 1."""
    top = max(float(i.max()) for i in intensities)
    fill = AUTO_EXPOSURE_FILL * camera.sensor.full_well_e
    return fill / max(top, 1.0 / AUTO_EXPOSURE_MAX_GAIN)


def render_frames(camera: Camera, scene: Scene, noise: NoiseSpec = NoiseSpec(),
                  exposure_e_per_unit: float | None = None,
                  rng: np.random.Generator | int | None = None) -> RenderedFrames:
    """Raw frames the camera records of the scene, at its bit depth and black level."""
    gen = np.random.default_rng(rng)
    intensities = render_intensities(camera, scene)
    k = auto_exposure(camera, intensities) if exposure_e_per_unit is None else float(exposure_e_per_unit)
    sensor = camera.sensor
    frames = []
    for img in intensities:
        if noise.kind in ("none", "sensor"):
            frames.append(sensor.expose(img, k, noise=noise.kind, rng=gen))
            continue
        clean = sensor.normalize(sensor.expose(img, k, noise="none"))
        noisy = (thesis_gaussian_noise(clean, noise.mean, noise.var, gen) if noise.kind == "gaussian"
                 else thesis_speckle_noise(clean, noise.var, gen))
        frames.append(sensor.from_normalized(noisy))
    return RenderedFrames(frames, k)
