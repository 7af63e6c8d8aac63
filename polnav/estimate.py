"""Frame files to compass records: the edge behind ``polnav estimate``.

Reads each exposure's raw frame(s), runs :func:`polnav.compass.exposure.observe_exposure` and
writes its :class:`~polnav.compass.exposure.CompassFix` as one JSON-ready record, in degrees;
a frame that cannot be used gives ``valid: false`` with the reason instead of stopping the
others. The record is a serialization for people and scripts: the library's seam is the typed
fix and its observations.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from polnav.camera.camera import Camera
from polnav.compass.exposure import CompassFix, observe_exposure
from polnav.errors import PolnavError
from polnav.io.frames import read_frame, stack_paths

__all__ = ["estimate_frames", "fix_record", "json_line", "no_record", "read_exposure"]


def read_exposure(camera: Camera, frame: str | Path) -> list[np.ndarray]:
    """The raw frame of a DoFP camera, or the per-angle files of a stack (``<stem>_<a>deg``)."""
    paths = [Path(frame)] if camera.is_dofp else stack_paths(frame, camera.layout.angles_deg)
    s = camera.spec
    return [read_frame(p, s.width, s.height, s.bit_depth) for p in paths]


def _vec(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(x).ravel()]


def no_record(reason: str | None = None) -> dict[str, Any]:
    """The record with every field and nothing observed: the schema of every record."""
    return {"valid": False, "reason": reason, "sun_camera": None, "sun_body": None, "sun_cov_camera": None,
            "sun_zenith_camera_deg": None, "sun_azimuth_camera_deg": None, "ambiguous": True,
            "heading_deg": None, "heading_sigma_deg": None, "roll_deg": None, "pitch_deg": None,
            "roll_pitch_sigma_deg": None, "quality": None}


def fix_record(fix: CompassFix) -> dict[str, Any]:
    """One exposure's record (the ``polnav estimate`` fields, less ``frame``), in degrees."""
    rec = no_record(fix.reason)
    h = fix.horizon
    if h is not None and h.valid:
        rec.update(roll_deg=float(np.rad2deg(h.roll_rad)), pitch_deg=float(np.rad2deg(h.pitch_rad)),
                   roll_pitch_sigma_deg=[float(np.rad2deg(np.sqrt(h.cov[i, i]))) for i in (0, 1)])
    if fix.sun is not None:
        q = fix.sun.quality
        rec["quality"] = {"pixels_used": int(q.n_used), "mean_dop": float(q.mean_dop),
                          "residual_rms": float(q.residual_rms), "outlier_fraction": float(q.outlier_fraction)}
    if not fix.valid:
        return rec
    s_cam = fix.sun_camera
    rec.update(valid=True, sun_camera=_vec(s_cam), sun_body=_vec(fix.sun_body),
               sun_cov_camera=np.asarray(fix.sun.cov_camera).tolist(),
               sun_zenith_camera_deg=float(np.rad2deg(np.arccos(np.clip(s_cam[2], -1, 1)))),
               sun_azimuth_camera_deg=float(np.rad2deg(np.arctan2(s_cam[1], s_cam[0])) % 360.0),
               ambiguous=bool(fix.ambiguous))
    if fix.heading is not None and fix.heading.valid:
        rec["heading_deg"] = float(np.rad2deg(fix.heading.heading_rad))
        rec["heading_sigma_deg"] = float(np.rad2deg(fix.heading.sigma_rad))
    return rec


def estimate_frames(camera: Camera, frames: Iterable[str | Path], **kwargs: Any) -> Iterator[dict[str, Any]]:
    """:func:`~polnav.compass.exposure.observe_exposure` for each exposure file, as records, one
    at a time; unreadable or mismatched frames give ``valid: false`` with the reason and the
    others go on."""
    for f in frames:
        try:
            raw = read_exposure(camera, f)
        except PolnavError as exc:
            rec = no_record(str(exc))  # same fields as any record, so consumers need no case
        else:
            rec = fix_record(observe_exposure(camera, raw, **kwargs))
        yield {"frame": str(f), **rec}


def _nulled(x: Any, path: str, nulled: list[str]) -> Any:
    if isinstance(x, dict):
        return {k: _nulled(v, f"{path}.{k}" if path else k, nulled) for k, v in x.items()}
    if isinstance(x, list):
        return [_nulled(v, f"{path}[{i}]", nulled) for i, v in enumerate(x)]
    if isinstance(x, float) and not math.isfinite(x):
        nulled.append(path)
        return None
    return x


def json_line(record: dict[str, Any], indent: int | None = None) -> str:
    """The record as strict JSON: a NaN or infinite value becomes null, and the record's
    ``reason`` says which fields were not finite when it has no reason of its own."""
    nulled: list[str] = []
    rec = _nulled(record, "", nulled)
    if nulled and not rec.get("reason"):
        rec["reason"] = "not finite, reported as null: " + ", ".join(nulled)
    return json.dumps(rec, indent=indent, allow_nan=False)
