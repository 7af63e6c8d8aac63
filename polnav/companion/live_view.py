"""The live companion in Rerun (``--rerun spawn|FILE.rrd``): the compass' AoP/DoP images with the
sun, the sun arrows, the attitude sent with its sigma, and the link's health, through
:class:`polnav.recording.RecordingWriter` one row at a time on its ``boot_time`` timeline (the
autopilot's boot clock, through the time sync)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import rerun.blueprint as rrb
from numpy.typing import NDArray

from polnav.compass.exposure import CompassFix
from polnav.geometry import euler_zyx_from_quat
from polnav.recording import TIMELINE, RecordingWriter, attitude_and_patterns_view, euler_views
from polnav.replay.result import ReplayImage

__all__ = ["LiveView", "companion_blueprint"]

HEALTH = ("imu_hz", "frames_hz", "dropped", "sent_hz", "sync_rtt_ms", "link_up")


def companion_blueprint() -> rrb.Blueprint:
    """The layout: attitude and sun over the two pattern images; yaw, roll, pitch; the link's
    health; the status messages."""
    return rrb.Blueprint(
        rrb.Horizontal(
            attitude_and_patterns_view(),
            rrb.Vertical(
                *euler_views(),
                rrb.TimeSeriesView(origin="series/link", name="link health"),
            ),
            rrb.TextLogView(origin="events", name="status"),
            column_shares=[2, 3, 1.2],
        ),
        rrb.TimePanel(timeline=TIMELINE),
    )


class LiveView:
    """A live recording to ``target`` (``spawn`` or an ``.rrd`` path); its methods may be called
    from any thread (a Rerun recording stream is thread-safe)."""

    def __init__(self, target: str | Path) -> None:
        self._w = RecordingWriter(target, name="polnav companion", blueprint=companion_blueprint())

    def close(self) -> None:
        self._w.close()

    def exposure(self, t_boot: float, image: ReplayImage, fix: CompassFix) -> None:
        """One exposure's patterns, and the sun (the ephemeris', and as observed in the body)."""
        self._w.patterns([t_boot], [image.aop_rad], [image.dop], [image.sun_uv])
        sun_body = fix.sun_body
        self._w.sun([t_boot], None if fix.ephemeris is None else fix.ephemeris.sun_ned[None],
                    None if sun_body is None else sun_body[None])

    def attitude(self, t_boot: float, q_nb: NDArray[np.float64], sigma_deg: NDArray[np.float64]) -> None:
        """The attitude sent, with its ZYX sigma (deg)."""
        self._w.attitude("polnav", [t_boot], q_nb[None])
        euler = np.rad2deg(np.column_stack(euler_zyx_from_quat(q_nb)))
        self._w.euler("polnav", [t_boot], euler, np.asarray(sigma_deg).reshape(1, 3))

    def health(self, t_boot: float, values: dict[str, Any]) -> None:
        """The link's health (:data:`HEALTH`), one row."""
        self._w.scalars("series/link", [t_boot], [[float(values[k]) for k in HEALTH]], list(HEALTH))

    def event(self, t_boot: float, text: str, severity: int) -> None:
        self._w.events([t_boot], [text], [severity])
