"""What the observation synthesizers share: the result type, exposure times and argument checks."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError
from polnav.observations import Observation
from polnav.checks import number, seed as check_seed
from polnav.sim.flight import Flight

__all__ = ["SimObservations", "common_args", "frame_times", "outlier_mask", "outlier_range"]

_DEG = np.pi / 180.0


class SimObservations(list):
    """A ``list[Observation]`` with parallel arrays about it (a slice is a plain list):

    * ``outlier`` (m,) bool: the observation was replaced by a wrong value (fast path), or its
      error exceeds ``outlier_sigmas`` of its own sigma (full path);
    * ``truth`` (m, k): the noise-free measurement (sun in body, yaw, roll/pitch);
    * ``error_rad`` (m,): angle between measurement and truth (rad);
    * ``frames``, ``skipped``, ``reasons``: frames attempted, frames with no observation, and
      why (full path; ``frames == len(self) + skipped``);
    * ``horizon``: the compass' horizon roll/pitch observations of the same frames (full path).
    """

    def __init__(self, obs: list[Observation], *, outlier: NDArray, truth: NDArray, error_rad: NDArray,
                 frames: int | None = None, skipped: int = 0, reasons: dict[str, int] | None = None,
                 horizon: list[Observation] | None = None) -> None:
        super().__init__(obs)
        self.horizon = list(horizon or [])
        self.outlier = np.asarray(outlier, dtype=bool)
        self.truth = np.asarray(truth, dtype=np.float64)
        self.error_rad = np.asarray(error_rad, dtype=np.float64)
        self.frames = len(obs) if frames is None else int(frames)
        self.skipped = int(skipped)
        self.reasons = dict(reasons or {})


def frame_times(flight: Flight, rate_hz: float, t0_s: float = 0.0) -> NDArray[np.float64]:
    """Exposure times ``t0_s + k / rate_hz`` within the flight (s)."""
    r = number(rate_hz, "rate_hz", 0.0, flight.imu_rate_hz, lo_open=True)
    start = number(t0_s, "t0_s", 0.0, float(flight.t[-1]))
    k = np.arange(int(np.floor((flight.t[-1] - start) * r + 1e-9)) + 1)
    return flight.t[0] + start + k / r


def common_args(sigma_deg: float, outlier_fraction: float, latency_s: float, seed: int) -> tuple[float, float, float]:
    """The synthesizers' shared arguments checked: ``(sigma (rad), outlier fraction, latency (s))``."""
    sigma = number(sigma_deg, "sigma_deg", 0.0, 90.0, lo_open=True) * _DEG
    frac = number(outlier_fraction, "outlier_fraction", 0.0, 1.0)
    lat = number(latency_s, "latency_s", 0.0, 3600.0)
    check_seed(seed)
    return sigma, frac, lat


def outlier_mask(m: int, frac: float, rng: np.random.Generator) -> NDArray[np.bool_]:
    """Exactly ``round(frac m)`` outliers at random positions."""
    mask = np.zeros(m, dtype=bool)
    mask[rng.choice(m, size=round(frac * m), replace=False)] = True
    return mask


def outlier_range(outlier_range_deg: tuple[float, float]) -> tuple[float, float]:
    """``(low, high)`` in degrees, ``0 <= low <= high <= 180``."""
    lo, hi = (number(x, "outlier_range_deg", 0.0, 180.0) for x in outlier_range_deg)
    if lo > hi:
        raise PolnavError(f"outlier_range_deg must be (low, high) with low <= high, got {outlier_range_deg}")
    return lo, hi
