"""The "sun instead of the compass" comparison: the log's magnetometer as a heading source,
tilt-compensated with the autopilot's roll and pitch, with the World Magnetic Model's
declination at the flight (:mod:`polnav.geomag`), set beside the autopilot and polnav.

The field is taken as logged: a log's magnetometer carries whatever hard- and soft-iron
calibration the autopilot applied before logging (ArduPilot logs ``MAG`` with offsets applied;
PX4 ``vehicle_magnetometer`` is calibrated), and motor currents are not removed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError
from polnav.geomag import declination_rad, mag_heading_along
from polnav.geometry import wrap_angle_deg
from polnav.io.logs.model import FlightLog
from polnav.replay.context import AutopilotAttitude, TimePlace
from polnav.replay.result import ReplaySeries

__all__ = ["magnetometer_heading"]


def _rms(x: NDArray) -> float | None:
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def magnetometer_heading(log: FlightLog, where: TimePlace, attitude: AutopilotAttitude,
                         series: ReplaySeries) -> tuple[dict[str, Any], dict[str, NDArray]] | None:
    """The first magnetometer's true heading along the flight and its summary (``source``,
    ``declination_deg``, ``samples``, ``vs_autopilot_rms_deg``, ``vs_autopilot_median_deg``,
    ``vs_polnav_rms_deg`` over polnav's scored span); None without a magnetometer. A time or
    place outside the magnetic model gives a summary with ``unavailable`` and no heading."""
    mags = [m for m in log.mag if m.t.size >= 2]
    if not mags:
        return None
    mag = mags[0]
    t_mid = float(np.median(mag.t))
    lat, lon, alt = where.position(t_mid)
    summary: dict[str, Any] = {"source": mag.name}
    try:
        decl = float(declination_rad(lat, lon, alt, where.utc(t_mid)))
    except PolnavError as e:
        summary["unavailable"] = str(e)
        return summary, {}
    e_att = attitude.euler_rad(attitude.t)
    t, hdg = mag_heading_along(mag.t, mag.field_ut, attitude.t, e_att[:, 0], e_att[:, 1], decl)
    hdg_deg = np.rad2deg(hdg)
    d_ap = wrap_angle_deg(hdg_deg - np.rad2deg(attitude.euler_rad(t)[:, 2]))
    d_ap = d_ap[np.isfinite(d_ap)]
    summary.update({"declination_deg": float(np.rad2deg(decl)), "samples": int(t.size),
                    "vs_autopilot_rms_deg": _rms(d_ap),
                    "vs_autopilot_median_deg": float(np.median(d_ap)) if d_ap.size else None})
    s = series
    ts = s.t[s.scored]
    if ts.size >= 2:
        inside = (t >= ts[0]) & (t <= ts[-1])
        yaw = np.rad2deg(np.unwrap(np.deg2rad(s.euler_deg[s.scored, 2])))
        d_pn = wrap_angle_deg(hdg_deg[inside] - np.interp(t[inside], ts, yaw))
        summary["vs_polnav_rms_deg"] = _rms(d_pn)
    else:
        summary["vs_polnav_rms_deg"] = None
    return summary, {"t": t, "heading_deg": hdg_deg}
