"""Single scenes at a time, place and attitude, rendered to files with their truth: the sun from
the ephemeris, the sky, the frames through the camera (PNG/TIFF) and the truth (JSON)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.render import NoiseSpec, RenderedFrames, Scene, render_frames
from polnav.errors import PolnavError
from polnav.geometry import euler_zyx_to_matrix
from polnav.io.frames import stack_paths, write_frame
from polnav.sky.berry import BerrySky
from polnav.sky.clouds import CloudySky
from polnav.sky.model import SkyModel
from polnav.sky.rayleigh import RayleighSky
from polnav.sun import solar_position
from polnav.timeconv import to_iso_utc

__all__ = ["SKY_KINDS", "Shot", "make_sky", "render_shot", "shot_truth", "write_shot"]

SKY_KINDS = ("rayleigh", "berry")


def make_sky(kind: str = "rayleigh", dop_max: float = 0.75, clouds: float = 0.0, seed: int = 0) -> SkyModel:
    """A clear ``rayleigh`` or ``berry`` sky, under ``clouds`` (cover fraction) if > 0."""
    if kind == "rayleigh":
        sky: SkyModel = RayleighSky(dop_max=dop_max)
    elif kind == "berry":
        sky = BerrySky(dop_max=dop_max)
    else:
        raise PolnavError(f"sky must be one of {SKY_KINDS}, got {kind!r}")
    if not 0.0 <= clouds <= 1.0:
        raise PolnavError(f"cloud cover must be a fraction in [0, 1], got {clouds}")
    return CloudySky(sky, cover=clouds, seed=seed) if clouds > 0 else sky


@dataclass(frozen=True)
class Shot:
    """One exposure's truth: where and when, the sun, and the body attitude (ZYX Euler)."""

    time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float

    @property
    def R_nb(self) -> np.ndarray:
        """Body-to-NED rotation of the shot's attitude."""
        return euler_zyx_to_matrix(*np.deg2rad([self.roll_deg, self.pitch_deg, self.yaw_deg]))


def shot_truth(shot: Shot, camera: Camera) -> tuple[dict[str, Any], np.ndarray]:
    """The truth record of a shot (JSON-ready) and the unit sun vector in NED."""
    pos = solar_position(shot.time_s, shot.lat_deg, shot.lon_deg, alt_m=shot.alt_m)
    sun_ned = np.asarray(pos.sun_ned, dtype=np.float64).reshape(3)
    sun_body = shot.R_nb.T @ sun_ned
    sun_camera = camera.R_body_camera.T @ sun_body
    truth = {
        "time": to_iso_utc(shot.time_s),
        "lat_deg": shot.lat_deg, "lon_deg": shot.lon_deg, "alt_m": shot.alt_m,
        "sun_zenith_deg": float(pos.zenith_deg), "sun_azimuth_deg": float(pos.azimuth_deg),
        "sun_ned": sun_ned.tolist(), "sun_body": sun_body.tolist(), "sun_camera": sun_camera.tolist(),
        "roll_deg": shot.roll_deg, "pitch_deg": shot.pitch_deg, "yaw_deg": shot.yaw_deg,
    }
    return truth, sun_ned


def render_shot(camera: Camera, shot: Shot, sky: SkyModel, noise: NoiseSpec = NoiseSpec(),
                exposure_e_per_unit: float | None = None,
                rng: np.random.Generator | int | None = None) -> tuple[RenderedFrames, dict[str, Any]]:
    """Render one shot; returns the frames and the truth (with the exposure used)."""
    truth, sun_ned = shot_truth(shot, camera)
    rendered = render_frames(camera, Scene(sky, sun_ned, shot.R_nb), noise, exposure_e_per_unit, rng)
    truth["exposure_e_per_unit"] = rendered.exposure_e_per_unit
    return rendered, truth


def write_shot(camera: Camera, frames: list[np.ndarray], out: str | Path,
               truth: dict[str, Any] | None = None, truth_path: str | Path | None = None) -> list[Path]:
    """Write the raw frame (DoFP) or one file per angle (stack), and the truth JSON if given."""
    out = Path(out)
    paths = [out] if camera.is_dofp else stack_paths(out, camera.layout.angles_deg)
    for p, f in zip(paths, frames):
        write_frame(p, f)
    if truth is not None and truth_path is not None:
        Path(truth_path).parent.mkdir(parents=True, exist_ok=True)
        Path(truth_path).write_text(json.dumps(truth, indent=1) + "\n")
    return paths
