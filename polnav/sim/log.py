"""A simulated flight as the flight log a reader would give (:class:`~polnav.io.logs.FlightLog`):
the IMU samples as measured, the true attitude as the autopilot's, GPS fixes and UTC, to replay
a flight with known truth without writing a file."""

from __future__ import annotations

import numpy as np

from polnav.io.logs._build import finish, make_attitude, make_gps, make_imu
from polnav.io.logs.model import FlightLog, Identity, TimeMapping
from polnav.sim.flight import Flight

__all__ = ["flight_log"]


def flight_log(flight: Flight, *, attitude_hz: float = 50.0, gps_hz: float = 5.0) -> FlightLog:
    """``flight`` as a log of format ``"simulated"``: boot time = the flight's time, the IMU
    (``gyro_meas``, ``acc_meas``) at its rate, the true attitude at ``attitude_hz``, GPS at
    ``gps_hz`` at the flight's place, UTC = ``start_time_s`` + boot time."""
    notes: list[str] = []
    imu = make_imu("IMU[0]", 0, "simulated", flight.t, flight.gyro_meas, flight.acc_meas, notes)
    t_att = np.arange(0.0, flight.t[-1] + 1e-9, 1.0 / attitude_hz)
    att = make_attitude("simulated truth", t_att, notes, q=flight.q_at(t_att))
    t_gps = np.arange(0.0, flight.t[-1] + 1e-9, 1.0 / gps_hz)
    n = t_gps.size
    gps = make_gps("simulated GPS", t_gps, flight.start_time_s + t_gps, np.full(n, flight.lat_deg),
                   np.full(n, flight.lon_deg), np.full(n, flight.alt_m), np.full(n, 3), None, "simulated", notes)
    mapping = TimeMapping("simulated", flight.start_time_s, 0.0, 0.0, n, 0.0, 0.0)
    return finish("simulated flight", "simulated", Identity(autopilot="polnav.sim", vehicle="fixed wing"), [imu], 0,
                  "the only IMU", [att], [], gps, mapping, [], [], {}, notes)
