"""Timed observations for the attitude filter: what the compass (or an accelerometer, or a
magnetometer) measured, when, and how well.

An :class:`Observation` carries its measurement time ``t`` (the camera exposure, seconds on the
IMU clock) and, for a replay or a simulation, the time ``t_arrival`` it reaches the filter (a
camera observation is late by its processing latency). Frames follow CONVENTIONS: vectors in
the body frame (FRD) end in ``_body``, references in NED; angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError

__all__ = ["OBSERVATION_KINDS", "Observation"]

#: kind -> (length of ``z``, shape of ``cov``, whether ``ref`` is needed)
OBSERVATION_KINDS: dict[str, tuple[int, tuple[int, int], bool]] = {
    "sun": (3, (3, 3), True),          # z: unit sun vector in body; ref: unit sun vector in NED
    "heading": (1, (1, 1), False),     # z: [yaw] (ZYX, from north toward east); cov: [[sigma^2]]
    "roll_pitch": (2, (2, 2), False),  # z: [roll, pitch] (ZYX)
    "gravity": (3, (3, 3), False),     # z: accelerometer specific force in body, m/s^2
    "mag": (3, (3, 3), True),          # z: magnetic field in body; ref: the field in NED
}


@dataclass(frozen=True)
class Observation:
    """One measurement: ``kind`` (a key of :data:`OBSERVATION_KINDS`), its time ``t`` (s),
    the measurement ``z``, its covariance ``cov`` (full or, for the sun vector, rank 2 in the
    tangent plane of ``z``), the NED reference ``ref`` where the kind needs one, and the arrival
    time ``t_arrival`` (defaults to ``t``: no latency)."""

    t: float
    kind: str
    z: NDArray[np.float64]
    cov: NDArray[np.float64]
    ref: NDArray[np.float64] | None = None
    t_arrival: float = field(default=float("nan"))

    def __post_init__(self) -> None:
        if self.kind not in OBSERVATION_KINDS:
            raise PolnavError(f"unknown observation kind {self.kind!r}; known: {', '.join(OBSERVATION_KINDS)}")
        n, cov_shape, needs_ref = OBSERVATION_KINDS[self.kind]
        z = np.atleast_1d(np.asarray(self.z, dtype=np.float64))
        cov = np.atleast_2d(np.asarray(self.cov, dtype=np.float64))
        if z.shape != (n,) or not np.all(np.isfinite(z)):
            raise PolnavError(f"{self.kind} observation: z must be {n} finite numbers, got {z.tolist()}")
        if cov.shape != cov_shape or not np.all(np.isfinite(cov)):
            raise PolnavError(f"{self.kind} observation: cov must be a finite {cov_shape} matrix, got shape {cov.shape}")
        ref = None
        if needs_ref:
            if self.ref is None:
                raise PolnavError(f"{self.kind} observation needs its NED reference vector (ref)")
            ref = np.asarray(self.ref, dtype=np.float64)
            if ref.shape != (3,) or not np.all(np.isfinite(ref)):
                raise PolnavError(f"{self.kind} observation: ref must be a finite 3-vector")
        if not np.isfinite(self.t):
            raise PolnavError(f"observation time must be finite, got {self.t}")
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "cov", cov)
        object.__setattr__(self, "ref", ref)
        object.__setattr__(self, "t", float(self.t))
        t_arr = float(self.t_arrival)
        object.__setattr__(self, "t_arrival", float(self.t) if np.isnan(t_arr) else t_arr)
        if self.t_arrival < self.t:
            raise PolnavError(f"observation arrives ({self.t_arrival}) before it was taken ({self.t})")
