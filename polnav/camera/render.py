"""Forward model: a sky seen by a camera at an attitude, to the raw frames it records.

``ray (camera) --R_nb R_body_camera--> direction (NED) --sky--> E, p, I --lens axes--> image
Stokes --polarizer--> intensity --sensor--> DN``. Directions below the local horizon see the
ground (:class:`~polnav.sky.model.Ground`); pixels outside the lens' field of view see nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.camera import Camera
from polnav.camera.polarizer import analyzer_intensity
from polnav.camera.sensor import thesis_gaussian_noise, thesis_speckle_noise
from polnav.errors import PolnavError
from polnav.geometry import check_rotation
from polnav.sky.model import Ground, SkyModel, sky_and_ground

__all__ = [
    "AUTO_EXPOSURE_FILL",
    "AUTO_EXPOSURE_MAX_GAIN",
    "NoiseSpec",
    "RenderedFrames",
    "Scene",
    "auto_exposure",
    "camera_to_ned",
    "render_frames",
    "render_intensities",
    "scene_stokes",
]

#: Rows rendered at once: bounds the temporaries to a few hundred MB at 2448 columns.
_CHUNK_PIXELS = 1 << 19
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


def camera_to_ned(camera: Camera, scene: Scene) -> NDArray[np.float64]:
    """``R_nc = R_nb @ R_body_camera``: camera vectors to NED."""
    return scene.R_nb @ camera.R_body_camera


def scene_stokes(camera: Camera, scene: Scene, rays_camera: ArrayLike,
                 axes_camera: ArrayLike | None = None) -> NDArray[np.float64]:
    """Image-frame Stokes ``(..., 3)`` seen along camera rays ``(..., 3)``; 0 where a ray is NaN
    (outside the field of view). ``axes_camera``: the rays' polarization axes if already known.
    The lens' :meth:`~polnav.camera.lens.LensModel.stokes_transfer` (a mirror's reflection)
    is applied when it has one."""
    rays = np.asarray(rays_camera, dtype=np.float64)
    shape = rays.shape[:-1]
    flat = rays.reshape(-1, 3)
    flat_axes = None if axes_camera is None else np.asarray(axes_camera, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((len(flat), 3))
    R_nc = camera_to_ned(camera, scene)
    for start in range(0, len(flat), _CHUNK_PIXELS):
        r = flat[start:start + _CHUNK_PIXELS]
        ok = np.isfinite(r[:, 0])
        if not ok.any():
            continue
        d = r[ok] @ R_nc.T
        a = camera.lens.polarization_axes(r[ok]) if flat_axes is None else flat_axes[start:start + _CHUNK_PIXELS][ok]
        axes = a @ R_nc.T
        rad = sky_and_ground(scene.sky, scene.ground, d, scene.sun_ned)
        idx = np.flatnonzero(ok) + start
        stokes = rad.stokes(d, axes)
        transfer = camera.lens.stokes_transfer(r[ok])
        out[idx] = stokes if transfer is None else np.einsum("nij,nj->ni", transfer, stokes)
    return out.reshape(shape + (3,))


def render_intensities(camera: Camera, scene: Scene) -> list[NDArray[np.float64]]:
    """Noise-free intensities behind each pixel's polarizer, in sky radiance units: one
    ``(H, W)`` mosaic for DoFP (each pixel its own ray and angle), one image per angle for a stack."""
    er = camera.sensor.extinction_ratio
    s = scene_stokes(camera, scene, camera.pixel_rays, camera.pixel_axes)
    if camera.is_dofp:
        return [analyzer_intensity(s, camera.layout.angle_map(camera.height, camera.width), er)]
    return [analyzer_intensity(s, a, er) for a in camera.layout.angles_rad]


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
