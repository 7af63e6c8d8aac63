"""Typed observations: the seam between what measures attitude (the compass, an accelerometer, a
magnetometer, a simulator) and the filter that fuses it.

Each type names its value, its covariance and its frame (docs/conventions.md): vectors in the
body frame (FRD) end in ``_body``, references in ``_ned``, angles in radians, covariances in the
value's units squared. ``t`` is the measurement time (a camera's exposure), ``t_arrival`` the
time it reaches the filter (later by the processing latency; defaults to ``t``), both seconds
on the IMU's clock. Every observation also exposes the generic ``kind``, ``z``, ``cov`` and
``ref`` that the filter's models take.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.checks import array, covariance, number, vector
from polnav.errors import PolnavError

__all__ = [
    "OBSERVATION_TYPES",
    "GravityObservation",
    "HeadingObservation",
    "MagObservation",
    "Observation",
    "RollPitchObservation",
    "SunObservation",
    "make_observation",
    "make_observations",
]


@dataclass(frozen=True, kw_only=True)
class Observation:
    """What every observation has: ``t`` and ``t_arrival`` (s, IMU clock); subclasses add the
    value, its covariance and, where the model needs one, the NED reference."""

    t: float
    t_arrival: float = field(default=math.nan)

    kind: ClassVar[str] = ""

    def __post_init__(self) -> None:
        t = number(self.t, "observation time t")
        ta = self.t_arrival
        ta = t if isinstance(ta, float) and math.isnan(ta) else number(ta, "observation t_arrival")
        if ta < t:
            raise PolnavError(f"observation arrives ({ta}) before it was taken ({t})")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "t_arrival", ta)

    @property
    def z(self) -> NDArray[np.float64]:
        """The measured value as the filter's models take it."""
        raise NotImplementedError

    @property
    def cov(self) -> NDArray[np.float64]:
        """The covariance of :attr:`z`."""
        raise NotImplementedError

    @property
    def ref(self) -> NDArray[np.float64] | None:
        """The NED reference the value is compared with, where the model needs one."""
        return None


@dataclass(frozen=True, kw_only=True)
class SunObservation(Observation):
    """The sun's direction in body, ``sun_body`` (unit), with ``cov_body`` (3x3, rad^2; rank 2
    in the tangent plane of ``sun_body`` as the compass gives it) and the ephemeris sun in NED,
    ``sun_ned`` (unit)."""

    sun_body: NDArray[np.float64]
    cov_body: NDArray[np.float64]
    sun_ned: NDArray[np.float64]

    kind: ClassVar[str] = "sun"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "sun_body", vector(self.sun_body, 3, "sun_body", unit=True))
        object.__setattr__(self, "cov_body", covariance(self.cov_body, 3, "sun cov_body"))
        object.__setattr__(self, "sun_ned", vector(self.sun_ned, 3, "sun_ned", unit=True))

    @property
    def z(self) -> NDArray[np.float64]:
        return self.sun_body

    @property
    def cov(self) -> NDArray[np.float64]:
        return self.cov_body

    @property
    def ref(self) -> NDArray[np.float64]:
        return self.sun_ned


@dataclass(frozen=True, kw_only=True)
class HeadingObservation(Observation):
    """The heading ``heading_rad`` (ZYX yaw, from north toward east) with variance ``var_rad2``."""

    heading_rad: float
    var_rad2: float

    kind: ClassVar[str] = "heading"

    def __post_init__(self) -> None:
        super().__post_init__()
        h = number(self.heading_rad, "heading_rad")
        v = number(self.var_rad2, "heading var_rad2", 0.0, lo_open=True)
        object.__setattr__(self, "heading_rad", h)
        object.__setattr__(self, "var_rad2", v)

    @property
    def z(self) -> NDArray[np.float64]:
        return np.array([self.heading_rad])

    @property
    def cov(self) -> NDArray[np.float64]:
        return np.array([[self.var_rad2]])


@dataclass(frozen=True, kw_only=True)
class RollPitchObservation(Observation):
    """Roll and pitch (ZYX, radians) as ``roll_pitch_rad`` (2,) with their full 2x2 ``cov_rad2``
    (order roll, pitch), as the polarization horizon gives them."""

    roll_pitch_rad: NDArray[np.float64]
    cov_rad2: NDArray[np.float64]

    kind: ClassVar[str] = "roll_pitch"

    def __post_init__(self) -> None:
        super().__post_init__()
        rp = vector(self.roll_pitch_rad, 2, "roll_pitch_rad")
        if abs(rp[0]) > math.pi or abs(rp[1]) > 0.5 * math.pi:
            raise PolnavError(f"roll must be in [-pi, pi] and pitch in [-pi/2, pi/2], got {rp.tolist()}")
        object.__setattr__(self, "roll_pitch_rad", rp)
        object.__setattr__(self, "cov_rad2", covariance(self.cov_rad2, 2, "roll/pitch cov_rad2"))

    @property
    def z(self) -> NDArray[np.float64]:
        return self.roll_pitch_rad

    @property
    def cov(self) -> NDArray[np.float64]:
        return self.cov_rad2


@dataclass(frozen=True, kw_only=True)
class GravityObservation(Observation):
    """An accelerometer's specific force in body, ``acc_body_m_s2``, with ``cov_m2_s4`` (3x3)."""

    acc_body_m_s2: NDArray[np.float64]
    cov_m2_s4: NDArray[np.float64]

    kind: ClassVar[str] = "gravity"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "acc_body_m_s2", vector(self.acc_body_m_s2, 3, "acc_body_m_s2"))
        object.__setattr__(self, "cov_m2_s4", covariance(self.cov_m2_s4, 3, "gravity cov_m2_s4"))

    @property
    def z(self) -> NDArray[np.float64]:
        return self.acc_body_m_s2

    @property
    def cov(self) -> NDArray[np.float64]:
        return self.cov_m2_s4


@dataclass(frozen=True, kw_only=True)
class MagObservation(Observation):
    """A magnetometer's field in body, ``mag_body``, with ``cov_body`` (3x3, its units squared)
    and the reference field in NED, ``mag_ned`` (same units)."""

    mag_body: NDArray[np.float64]
    cov_body: NDArray[np.float64]
    mag_ned: NDArray[np.float64]

    kind: ClassVar[str] = "mag"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "mag_body", vector(self.mag_body, 3, "mag_body"))
        object.__setattr__(self, "cov_body", covariance(self.cov_body, 3, "mag cov_body"))
        object.__setattr__(self, "mag_ned", vector(self.mag_ned, 3, "mag_ned"))

    @property
    def z(self) -> NDArray[np.float64]:
        return self.mag_body

    @property
    def cov(self) -> NDArray[np.float64]:
        return self.cov_body

    @property
    def ref(self) -> NDArray[np.float64]:
        return self.mag_ned


#: kind -> observation type
OBSERVATION_TYPES: dict[str, type[Observation]] = {
    c.kind: c for c in (SunObservation, HeadingObservation, RollPitchObservation, GravityObservation, MagObservation)
}


def make_observation(kind: str, t: float, z: ArrayLike, cov: ArrayLike, ref: ArrayLike | None = None,
                     t_arrival: float = math.nan) -> Observation:
    """The observation of ``kind`` from the generic ``z``, ``cov`` and ``ref`` (the inverse of the
    ``z`` / ``cov`` / ``ref`` properties), for code that handles every kind alike."""
    if kind not in OBSERVATION_TYPES:
        raise PolnavError(f"unknown observation kind {kind!r}; known: {', '.join(OBSERVATION_TYPES)}")
    if kind in ("sun", "mag") and ref is None:
        raise PolnavError(f"a {kind} observation needs its NED reference (ref)")
    zz = np.atleast_1d(array(z, f"{kind} z"))
    cc = np.atleast_2d(array(cov, f"{kind} cov"))
    if kind == "sun":
        return SunObservation(t=t, t_arrival=t_arrival, sun_body=zz, cov_body=cc, sun_ned=ref)
    if kind == "heading":
        if zz.shape != (1,) or cc.shape != (1, 1):
            raise PolnavError(f"a heading observation has one value and a 1x1 cov, got {zz.shape}, {cc.shape}")
        return HeadingObservation(t=t, t_arrival=t_arrival, heading_rad=float(zz[0]), var_rad2=float(cc[0, 0]))
    if kind == "roll_pitch":
        return RollPitchObservation(t=t, t_arrival=t_arrival, roll_pitch_rad=zz, cov_rad2=cc)
    if kind == "gravity":
        return GravityObservation(t=t, t_arrival=t_arrival, acc_body_m_s2=zz, cov_m2_s4=cc)
    return MagObservation(t=t, t_arrival=t_arrival, mag_body=zz, cov_body=cc, mag_ned=ref)


#: each kind's value length, and the names of its value, covariance and reference fields
_FIELDS = {"sun": (3, "sun_body", "cov_body", "sun_ned"), "roll_pitch": (2, "roll_pitch_rad", "cov_rad2", None),
           "gravity": (3, "acc_body_m_s2", "cov_m2_s4", None), "mag": (3, "mag_body", "cov_body", "mag_ned")}


def make_observations(kind: str, t: ArrayLike, z: ArrayLike, cov: ArrayLike, ref: ArrayLike | None = None,
                      t_arrival: ArrayLike | None = None) -> list[Observation]:
    """Many observations of one vector ``kind`` (``sun``, ``roll_pitch``, ``gravity``, ``mag``)
    at once: ``t`` (m,), ``z`` (m, k), ``cov`` (m, k, k) or (k, k), ``ref`` (m, 3) or (3,) where
    the kind has one, ``t_arrival`` (m,) or None (at ``t``). Checked as a whole by the rules each
    type's constructor applies one by one (finite, unit directions normalized, angles in range,
    covariances symmetrized and positive semi-definite, arrival not before the time), then built
    without checking each again: for simulations and replays that make thousands."""
    if kind not in _FIELDS:
        raise PolnavError(f"make_observations takes one of {', '.join(_FIELDS)}, got {kind!r}")
    k, zname, cname, rname = _FIELDS[kind]
    tt = np.atleast_1d(array(t, f"{kind} t"))
    m = tt.size
    zz = np.array(array(z, f"{kind} z"))  # a copy: the observations must not share the caller's array
    cc = np.broadcast_to(array(cov, f"{kind} cov"), (m, k, k)) if m else np.zeros((0, k, k))
    ta = tt if t_arrival is None else np.atleast_1d(array(t_arrival, f"{kind} t_arrival"))
    if tt.ndim != 1 or zz.shape != (m, k) or ta.shape != (m,):
        raise PolnavError(f"{kind}: t (m,), z (m, {k}) and t_arrival (m,) expected, got {tt.shape}, {zz.shape}, {ta.shape}")
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(ta)) and np.all(np.isfinite(zz)) and np.all(np.isfinite(cc))):
        raise PolnavError(f"{kind}: times, values and covariances must be finite")
    if np.any(ta < tt):
        raise PolnavError(f"{kind}: an observation arrives before it was taken")
    cc = 0.5 * (cc + np.swapaxes(cc, 1, 2))
    if m and np.any(np.linalg.eigvalsh(cc)[:, 0] < -1e-12 * np.maximum(1.0, np.abs(cc).max(axis=(1, 2)))):
        raise PolnavError(f"{kind}: covariances must be positive semi-definite")
    if kind == "sun":  # a unit direction (a magnetometer keeps its field's magnitude)
        if np.any(np.abs(zz).max(axis=1, initial=0.0) == 0):
            raise PolnavError(f"{kind}: a direction must be a non-zero vector")
        zz = zz / np.abs(zz).max(axis=1, keepdims=True)  # first into [-1, 1], as checks.vector
        zz = zz / np.linalg.norm(zz, axis=1, keepdims=True)
    if kind == "roll_pitch" and (np.any(np.abs(zz[:, 0]) > math.pi) or np.any(np.abs(zz[:, 1]) > 0.5 * math.pi)):
        raise PolnavError("roll must be in [-pi, pi] and pitch in [-pi/2, pi/2]")
    refs = None
    if rname is not None:
        if ref is None:
            raise PolnavError(f"a {kind} observation needs its NED reference (ref)")
        refs = np.array(np.broadcast_to(array(ref, f"{kind} ref"), (m, 3)))
        if not np.all(np.isfinite(refs)):
            raise PolnavError(f"{kind}: the reference must be finite")
        if kind == "sun":
            if np.any(np.abs(refs).max(axis=1, initial=0.0) == 0):
                raise PolnavError(f"{kind}: the reference must be a non-zero vector")
            refs = refs / np.abs(refs).max(axis=1, keepdims=True)
            refs = refs / np.linalg.norm(refs, axis=1, keepdims=True)
    cls = OBSERVATION_TYPES[kind]
    out: list[Observation] = []
    for i in range(m):
        o = object.__new__(cls)
        fields = {"t": float(tt[i]), "t_arrival": float(ta[i]), zname: zz[i], cname: cc[i]}
        if refs is not None:
            fields[rname] = refs[i]
        for name, value in fields.items():
            object.__setattr__(o, name, value)
        out.append(o)
    return out
