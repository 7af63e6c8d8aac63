"""polnav: skylight polarization to attitude for drones and robots.

Data flows one way: sun -> sky -> camera (render | inverse) -> compass -> observations -> filter
-> pipeline -> edges (CLI, replay, MAVLink, Rerun). Frames and angles follow
docs/conventions.md: NED world, FRD body, OpenCV camera, ``R_nb`` maps body vectors to NED,
quaternions scalar-first.

The names a user needs are here (loaded on first use, so ``import polnav`` stays light); each
subpackage (:mod:`polnav.camera`, :mod:`polnav.compass`, :mod:`polnav.filter`, :mod:`polnav.sky`,
:mod:`polnav.sim`, ...) exports its own.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "polnav.sun": ("solar_position",),
    "polnav.geometry": ("euler_zyx_to_matrix", "matrix_to_euler_zyx", "quat_from_euler_zyx", "euler_zyx_from_quat",
                        "direction_ned"),
    "polnav.sky": ("RayleighSky", "BerrySky", "CloudySky"),
    "polnav.camera": ("Camera", "Scene", "NoiseSpec", "render_frames", "stokes_image", "default_fisheye_spec",
                      "default_pinhole_spec", "default_catadioptric_spec"),
    "polnav.io": ("read_camera", "write_camera", "read_frame", "write_frame"),
    "polnav.io.logs": ("read_log", "FlightLog"),
    "polnav.compass": ("Ephemeris", "observe_exposure", "estimate_sun_vector", "estimate_roll_pitch",
                       "heading_from_sun"),
    "polnav.observations": ("SunObservation", "HeadingObservation", "RollPitchObservation", "GravityObservation",
                            "MagObservation"),
    "polnav.filter": ("AttitudeFilter", "FilterConfig"),
    "polnav.pipeline": ("Pipeline", "run_filter", "imu_samples"),
    "polnav.sim": ("simulate_flight", "sun_observations", "roll_pitch_observations"),
    "polnav.errors": ("PolnavError",),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *sorted(_WHERE)]


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'polnav' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
