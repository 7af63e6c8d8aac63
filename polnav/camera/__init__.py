"""Polarization cameras: typed descriptions (:mod:`~polnav.camera.spec`) and presets, lens and
mirror models (pixels <-> rays), polarizer layouts, the sensor, forward rendering of a sky
(:mod:`~polnav.camera.render`) and the inverse to Stokes, AoP and DoP
(:mod:`~polnav.camera.inverse`)."""

from polnav.camera.camera import Camera
from polnav.camera.catadioptric import CatadioptricLens
from polnav.camera.fisheye import FisheyeLens
from polnav.camera.inverse import StokesImage, stokes_image
from polnav.camera.lens import LensModel
from polnav.camera.pinhole import PinholeLens
from polnav.camera.polarizer import SONY_PATTERN_DEG, DofpLayout, PolarizerSpec, StackLayout
from polnav.camera.presets import default_catadioptric_spec, default_fisheye_spec, default_pinhole_spec
from polnav.camera.render import NoiseSpec, RenderedFrames, Scene, render_frames
from polnav.camera.sensor import SensorModel, SensorSpec
from polnav.camera.spec import CameraSpec, CatadioptricSpec, FisheyeSpec, PinholeSpec

__all__ = [
    "SONY_PATTERN_DEG",
    "Camera",
    "CameraSpec",
    "CatadioptricLens",
    "CatadioptricSpec",
    "DofpLayout",
    "FisheyeLens",
    "FisheyeSpec",
    "LensModel",
    "NoiseSpec",
    "PinholeLens",
    "PinholeSpec",
    "PolarizerSpec",
    "RenderedFrames",
    "Scene",
    "SensorModel",
    "SensorSpec",
    "StackLayout",
    "StokesImage",
    "default_catadioptric_spec",
    "default_fisheye_spec",
    "default_pinhole_spec",
    "render_frames",
    "stokes_image",
]
