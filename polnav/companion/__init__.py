"""The live companion (``polnav companion``): the autopilot's IMU and a camera through the
pipeline, a heading back to the autopilot over MAVLink (:mod:`polnav.companion.runtime`), with its
frame sources (:mod:`~polnav.companion.sources`), the autopilot's reports on the companion clock
(:mod:`~polnav.companion.telemetry`), the compass worker (:mod:`~polnav.companion.worker`), the
health and status (:mod:`~polnav.companion.health`), the live recording
(:mod:`~polnav.companion.live_view`, imported on its own: it loads Rerun) and its latency
benchmark (:mod:`~polnav.companion.latency`, on its own: it loads the stand-in)."""

from polnav.companion.runtime import Companion, CompanionOptions
from polnav.companion.sources import SOURCE_KINDS, FrameSource, RecordedSource, SimSource, VideoSource, open_source

__all__ = ["SOURCE_KINDS", "Companion", "CompanionOptions", "FrameSource", "RecordedSource",
           "SimSource", "VideoSource", "open_source"]
