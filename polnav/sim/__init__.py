"""Simulated flights for the attitude filter: truth, IMU samples and camera observations.

* :func:`simulate_flight` -- a coordinated flight with its exact truth (:class:`Flight`) and the
  samples of a MEMS IMU (:class:`~polnav.imu.ImuDatasheet`) shaken by airframe vibration;
* :func:`sun_observations`, :func:`heading_observations`, :func:`roll_pitch_observations` --
  camera-rate observations drawn from the observation model (:func:`sun_observations_along`
  for any truth);
* :func:`rendered_observations` -- frames rendered at the true attitude and run through the
  compass;
* :mod:`polnav.sim.scenario` -- single scenes rendered to files with their truth.
"""

from polnav.imu import BMI088, ICM42688P, IMU_DATASHEETS, ImuDatasheet, imu_datasheet
from polnav.sim.flight import DEFAULT_ALT_M, DEFAULT_LAT_DEG, DEFAULT_LON_DEG, DEFAULT_START, Flight, Segment
from polnav.sim.observations import (
    DEFAULT_ROLL_PITCH_SIGMA_DEG,
    DEFAULT_SUN_SIGMA_DEG,
    heading_observations,
    roll_pitch_observations,
    sun_observations,
    sun_observations_along,
)
from polnav.sim.records import SimObservations
from polnav.sim.rendered import rendered_observations
from polnav.sim.trajectory import simulate_flight

__all__ = [
    "BMI088",
    "DEFAULT_ALT_M",
    "DEFAULT_LAT_DEG",
    "DEFAULT_LON_DEG",
    "DEFAULT_ROLL_PITCH_SIGMA_DEG",
    "DEFAULT_START",
    "DEFAULT_SUN_SIGMA_DEG",
    "Flight",
    "ICM42688P",
    "IMU_DATASHEETS",
    "ImuDatasheet",
    "Segment",
    "SimObservations",
    "heading_observations",
    "imu_datasheet",
    "rendered_observations",
    "roll_pitch_observations",
    "simulate_flight",
    "sun_observations",
    "sun_observations_along",
]
