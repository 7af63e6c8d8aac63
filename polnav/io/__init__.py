"""Files: camera description files (:mod:`polnav.io.camera_file`), raw frames
(:mod:`polnav.io.frames`) and flight logs (:mod:`polnav.io.logs`: ArduPilot DataFlash, MAVLink
telemetry, PX4 ULog; imported on its own, as its parsers are heavy)."""

from polnav.io.camera_file import camera_to_dict, parse_camera, read_camera, read_camera_spec, write_camera
from polnav.io.frames import read_frame, stack_paths, write_frame

__all__ = [
    "camera_to_dict",
    "parse_camera",
    "read_camera",
    "read_camera_spec",
    "read_frame",
    "stack_paths",
    "write_camera",
    "write_frame",
]
