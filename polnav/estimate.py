"""Frames to compass observations: the glue behind ``polnav estimate``.

For each exposure: read the raw frame(s), demosaic and calibrate to a Stokes image, estimate
the sun axis, choose sun or anti-sun, and, given time and place, the heading. The result is one
JSON-ready record per exposure; a frame that cannot be used gives ``valid: false`` with the
reason instead of stopping the others.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_image
from polnav.compass.ambiguity import resolve_sun, up_in_camera
from polnav.compass.heading import NIGHT_ELEVATION_DEG, heading_from_sun
from polnav.compass.horizon import estimate_roll_pitch
from polnav.compass.sun_vector import estimate_sun_vector
from polnav.errors import PolnavError
from polnav.observations import RollPitchObservation, SunObservation
from polnav.io.frames import read_frame, stack_paths
from polnav.sun import solar_position


@dataclass(frozen=True)
class Ephemeris:
    """Where the sun is for the exposure: unit NED vector and elevation (radians)."""

    sun_ned: np.ndarray
    elevation_rad: float

    @classmethod
    def at(cls, time, lat_deg: float, lon_deg: float, alt_m: float = 0.0) -> Ephemeris:
        pos = solar_position(time, lat_deg, lon_deg, alt_m=alt_m)
        return cls(np.asarray(pos.sun_ned, float).reshape(3), float(np.deg2rad(pos.elevation_deg)))


def read_exposure(camera: Camera, frame: str | Path) -> list[np.ndarray]:
    """The raw frame of a DoFP camera, or the per-angle files of a stack (``<stem>_<a>deg``)."""
    paths = [Path(frame)] if camera.is_dofp else stack_paths(frame, camera.layout.angles_deg)
    s = camera.spec
    return [read_frame(p, s.width, s.height, s.bit_depth) for p in paths]


def _vec(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(x).ravel()]


def no_observation(reason: str | None = None) -> dict[str, Any]:
    """The record with every field and nothing observed: the schema of every record."""
    return {"valid": False, "reason": reason, "sun_camera": None, "sun_body": None, "sun_cov_camera": None,
            "sun_zenith_camera_deg": None, "sun_azimuth_camera_deg": None, "ambiguous": True,
            "heading_deg": None, "heading_sigma_deg": None, "roll_deg": None, "pitch_deg": None,
            "roll_pitch_sigma_deg": None, "quality": None}


def observe(camera: Camera, frames: list[np.ndarray], *, ephemeris: Ephemeris | None = None,
            roll_rad: float | None = 0.0, pitch_rad: float | None = 0.0,
            prior_sun_camera: np.ndarray | None = None) -> dict[str, Any]:
    """One exposure's observation record (the ``polnav estimate`` fields, less ``frame``).
    ``roll_rad``, ``pitch_rad``: the body's, for the sun/anti-sun choice and the heading; ``None``
    takes the polarization horizon's when it is found (else 0)."""
    rec = no_observation()
    if ephemeris is not None and np.rad2deg(ephemeris.elevation_rad) < NIGHT_ELEVATION_DEG:
        rec["reason"] = (f"night: the sun is {np.rad2deg(ephemeris.elevation_rad):.1f} deg high "
                         f"(below {NIGHT_ELEVATION_DEG:g})")
        return rec
    # Interpolated DoFP channels: the superpixel's four analyzers look along four rays and the
    # sky's brightness gradient biases its AoP (0.07 deg median on the compass test frames,
    # against 0.014 deg interpolated on independent samples).
    img = stokes_image(camera, frames, method="interpolate")
    horizon = estimate_roll_pitch(img, camera.R_body_camera)
    if horizon.valid:
        rec.update(roll_deg=float(np.rad2deg(horizon.roll_rad)), pitch_deg=float(np.rad2deg(horizon.pitch_rad)),
                   roll_pitch_sigma_deg=[float(np.rad2deg(np.sqrt(horizon.cov[i, i]))) for i in (0, 1)])
    if roll_rad is None or pitch_rad is None:
        roll_rad, pitch_rad = (horizon.roll_rad, horizon.pitch_rad) if horizon.valid else (0.0, 0.0)
    fix = estimate_sun_vector(img)
    q = fix.quality
    rec["quality"] = {"pixels_used": int(q.n_used), "mean_dop": float(q.mean_dop),
                      "residual_rms": float(q.residual_rms), "outlier_fraction": float(q.outlier_fraction)}
    if not fix.valid:
        rec["reason"] = fix.reason
        return rec
    up = up_in_camera(roll_rad, pitch_rad, camera.R_body_camera)
    choice = resolve_sun(fix.sun_camera, img, prior_camera=prior_sun_camera, up_camera=up,
                         sun_elevation_rad=None if ephemeris is None else ephemeris.elevation_rad)
    s_cam = choice.sun_camera
    s_body = camera.R_body_camera @ s_cam
    cov_body = camera.R_body_camera @ fix.cov_camera @ camera.R_body_camera.T
    rec.update(valid=True, sun_camera=_vec(s_cam), sun_body=_vec(s_body),
               sun_cov_camera=np.asarray(fix.cov_camera).tolist(),
               sun_zenith_camera_deg=float(np.rad2deg(np.arccos(np.clip(s_cam[2], -1, 1)))),
               sun_azimuth_camera_deg=float(np.rad2deg(np.arctan2(s_cam[1], s_cam[0])) % 360.0),
               ambiguous=bool(choice.ambiguous))
    if ephemeris is not None and not choice.ambiguous:
        h = heading_from_sun(s_body, ephemeris.sun_ned, roll_rad, pitch_rad, cov_body=cov_body)
        if h.valid:
            rec["heading_deg"] = float(np.rad2deg(h.heading_rad))
            rec["heading_sigma_deg"] = float(np.rad2deg(h.sigma_rad))
        else:
            rec["reason"] = h.reason
    return rec


def estimate_frames(camera: Camera, frames: list[str], **kwargs: Any) -> list[dict[str, Any]]:
    """:func:`observe` for each exposure file; unreadable or mismatched frames give
    ``valid: false`` with the reason and the others go on."""
    out = []
    for f in frames:
        try:
            raw = read_exposure(camera, f)
        except PolnavError as exc:
            rec = no_observation(str(exc))  # same fields as any record, so consumers need no case
        else:
            rec = observe(camera, raw, **kwargs)
        out.append({"frame": str(f), **rec})
    return out


def sun_observation(record: dict[str, Any], camera: Camera, t: float, sun_ned: np.ndarray,
                    t_arrival: float | None = None) -> SunObservation | None:
    """An :func:`observe` record as the filter's sun :class:`~polnav.observations.SunObservation`
    at exposure time ``t`` (s, IMU clock): ``z`` the unit sun vector in body, ``cov`` the compass
    covariance turned to body, ``R_body_camera C_camera R_body_camera^T`` (rank 2), ``ref`` the
    ephemeris sun in NED. ``None`` when the record has no fix or the sun/anti-sun choice stayed
    ambiguous (an axis is not a direction the filter can use)."""
    if not record["valid"] or record["sun_body"] is None or record["ambiguous"]:
        return None
    z = np.asarray(record["sun_body"], dtype=np.float64)
    R = camera.R_body_camera
    cov = R @ np.asarray(record["sun_cov_camera"], dtype=np.float64) @ R.T
    return SunObservation(t=float(t), sun_body=z, cov_body=cov, sun_ned=sun_ned,
                          t_arrival=float(t if t_arrival is None else t_arrival))


def roll_pitch_observation(record: dict[str, Any], t: float, t_arrival: float | None = None) -> RollPitchObservation | None:
    """The record's polarization-horizon roll/pitch as the filter's ``roll_pitch``
    :class:`~polnav.observations.SunObservation` (its reported sigmas, uncorrelated), or
    ``None`` when the horizon was not found."""
    if record["roll_deg"] is None:
        return None
    sig = np.deg2rad(np.asarray(record["roll_pitch_sigma_deg"], dtype=np.float64))
    return RollPitchObservation(t=float(t), roll_pitch_rad=np.deg2rad([record["roll_deg"], record["pitch_deg"]]),
                                cov_rad2=np.diag(sig**2), t_arrival=float(t if t_arrival is None else t_arrival))
