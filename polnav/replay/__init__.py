"""Flight-log replay: what polarization aiding would have done on a real flight
(:func:`replay_path`, :func:`replay_log`, :func:`replay_logs` for many), beside the autopilot."""

from polnav.replay.context import MIN_IMU_RATE_HZ, ReplayRefused
from polnav.replay.fleet import replay_logs
from polnav.replay.result import ReplayImage, ReplayResult, ReplaySeries
from polnav.replay.run import ReplayOptions, replay_log, replay_path

__all__ = ["MIN_IMU_RATE_HZ", "ReplayImage", "ReplayOptions", "ReplayRefused", "ReplayResult", "ReplaySeries",
           "replay_log", "replay_logs", "replay_path"]
