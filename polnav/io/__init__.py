"""Files: camera description files (:mod:`polnav.io.camera_file`) and raw frames
(:mod:`polnav.io.frames`)."""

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
