"""Timed sources into the attitude filter: IMU samples, camera frames and observations, merged by
time, the same way for a simulated flight, a recorded log and a live link.

A *source* is any iterable of events in arrival order (:func:`imu_samples` or :func:`imu_blocks`
over arrays, a list of observations, a generator of rendered or recorded frames, a link that
yields as messages come): the filter cannot tell them apart. The IMU clock drives: every IMU
sample is propagated (and its accelerometer sample averaged into the gravity update), and a frame
or an observation is handled once the IMU time reaches its arrival time ``t_arrival``; the filter
then fuses it at its own exposure time ``t`` (a late observation replays the filter from there).
Frames go through the compass (:func:`polnav.compass.exposure.observe_exposure`) first.

An :class:`ImuBlock` (a run of samples as arrays, arriving with its last one) is the same to the
filter as its samples one by one: the runs between the samples after which something happens (a
gravity update, an arrival) are propagated by :meth:`~polnav.filter.AttitudeFilter.predict_block`,
which agrees with the per-sample path to rounding (docs/filter.md). :func:`run_filter` is one block.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.camera import Camera
from polnav.compass.exposure import CompassFix, Ephemeris, observe_exposure
from polnav.checks import array, number
from polnav.errors import PolnavError
from polnav.filter import AttitudeFilter, FilterHistory
from polnav.filter.attitude import MAX_RATE_RAD_S
from polnav.filter.compiled import kernels
from polnav.observations import Observation

__all__ = [
    "CompassStage",
    "Event",
    "FrameEvent",
    "ImuBlock",
    "ImuSample",
    "Pipeline",
    "gravity_block",
    "imu_blocks",
    "imu_samples",
    "merge_sources",
    "run_filter",
]


@dataclass(frozen=True)
class ImuSample:
    """One IMU sample at ``t`` (s): body rate ``gyro_rad_s`` (3,), specific force ``acc_m_s2``
    (3,) or None, and optionally the airspeed along body x (m/s) for the centripetal term."""

    t: float
    gyro_rad_s: NDArray[np.float64]
    acc_m_s2: NDArray[np.float64] | None = None
    airspeed_m_s: float | None = None

    @property
    def t_arrival(self) -> float:
        return self.t


@dataclass(frozen=True)
class FrameEvent:
    """One exposure's raw frames (a DoFP mosaic, or one image per polarizer angle), exposed at
    ``t`` and available to the compass at ``t_arrival`` (s, IMU clock)."""

    t: float
    frames: list[np.ndarray]
    t_arrival: float


@dataclass(frozen=True)
class ImuBlock:
    """A run of IMU samples as arrays (checked as :func:`imu_samples` checks them): ``t`` (k,)
    increasing, ``gyro_rad_s`` (k, 3), ``acc_m_s2`` (k, 3) or None, ``airspeed_m_s`` (k,) or None
    (a scalar is repeated). It arrives with its last sample."""

    t: NDArray[np.float64]
    gyro_rad_s: NDArray[np.float64]
    acc_m_s2: NDArray[np.float64] | None = None
    airspeed_m_s: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        for name, v in zip(("t", "gyro_rad_s", "acc_m_s2", "airspeed_m_s"),
                           _check_imu_arrays(self.t, self.gyro_rad_s, self.acc_m_s2, self.airspeed_m_s)):
            object.__setattr__(self, name, v)

    @property
    def t_arrival(self) -> float:
        return float(self.t[-1])


Event = ImuSample | ImuBlock | FrameEvent | Observation


def imu_blocks(t: ArrayLike, gyro_rad_s: ArrayLike, acc_m_s2: ArrayLike | None = None,
               airspeed_m_s: ArrayLike | None = None, *, block_size: int = 64) -> Iterator[ImuBlock]:
    """:func:`imu_samples`' arrays as a source of :class:`ImuBlock` of ``block_size`` samples (the
    last one shorter); a frame source merged with them is read about a block ahead."""
    if isinstance(block_size, (bool, np.bool_)) or not isinstance(block_size, (int, np.integer)) or block_size < 1:
        raise PolnavError(f"block_size must be a whole number >= 1, got {block_size!r}")
    t, gyro, acc, speed = _check_imu_arrays(t, gyro_rad_s, acc_m_s2, airspeed_m_s)
    for i in range(0, t.size, int(block_size)):
        j = i + int(block_size)
        yield ImuBlock(t[i:j], gyro[i:j], None if acc is None else acc[i:j], None if speed is None else speed[i:j])


def imu_samples(t: ArrayLike, gyro_rad_s: ArrayLike, acc_m_s2: ArrayLike | None = None,
                airspeed_m_s: ArrayLike | None = None) -> Iterator[ImuSample]:
    """IMU arrays (``t`` (N,) increasing, ``gyro_rad_s`` (N, 3), ``acc_m_s2`` (N, 3) or None,
    ``airspeed_m_s`` None, a scalar or (N,)) as a source of :class:`ImuSample`, validated."""
    return _samples(*_check_imu_arrays(t, gyro_rad_s, acc_m_s2, airspeed_m_s))


def _samples(t: NDArray, gyro: NDArray, acc: NDArray | None, speed: NDArray | None) -> Iterator[ImuSample]:
    for i in range(t.size):
        yield ImuSample(float(t[i]), gyro[i], None if acc is None else acc[i],
                        None if speed is None else float(speed[i]))


def _check_imu_arrays(t, gyro_rad_s, acc_m_s2, airspeed_m_s):
    t = array(t, "t_imu")
    gyro = array(gyro_rad_s, "gyro_rad_s")
    if t.ndim != 1 or t.size == 0:
        raise PolnavError(f"t_imu must be a non-empty 1-D array, got shape {t.shape}")
    n = t.size
    if gyro.shape != (n, 3):
        raise PolnavError(f"gyro_rad_s must have shape ({n}, 3), got {gyro.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(gyro))):
        raise PolnavError("t_imu and gyro_rad_s must be finite")
    if np.abs(gyro).max() >= MAX_RATE_RAD_S:
        raise PolnavError(f"gyro_rad_s reaches {np.abs(gyro).max():.3g} rad/s, beyond {MAX_RATE_RAD_S:g}: not body rates")
    if n > 1 and not np.all(np.diff(t) > 0):
        raise PolnavError("t_imu must be strictly increasing")
    acc = None
    if acc_m_s2 is not None:
        acc = array(acc_m_s2, "acc_m_s2")
        if acc.shape != (n, 3) or not np.all(np.isfinite(acc)):
            raise PolnavError(f"acc_m_s2 must be a finite ({n}, 3) array, got shape {acc.shape}")
    speed = None
    if airspeed_m_s is not None:
        speed = array(airspeed_m_s, "airspeed_m_s")
        if speed.ndim == 0:
            speed = np.full(n, float(speed))
        if speed.shape != (n,):
            raise PolnavError(f"airspeed_m_s must be a scalar or have shape ({n},), got {speed.shape}")
        if not (np.all(np.isfinite(speed)) and np.all(speed >= 0)):
            raise PolnavError("airspeed_m_s must be finite and >= 0")
    return t, gyro, acc, speed


def merge_sources(*sources: Iterable[Event]) -> Iterator[Event]:
    """The events of all sources in one stream, by arrival time (each source in arrival order);
    at equal times an IMU sample comes after the frames and observations, which it releases."""
    def keyed(src: Iterable[Event]) -> Iterator[tuple[float, int, Event]]:
        for ev in src:
            yield (ev.t_arrival, 1 if isinstance(ev, (ImuSample, ImuBlock)) else 0, ev)

    for _, _, ev in heapq.merge(*(keyed(s) for s in sources), key=lambda x: (x[0], x[1])):
        yield ev


_NO_ACC = np.zeros((0, 3))
_NO_SPEED = np.zeros(0)


class _GravityBlock:
    """The mean of every block of ``k`` accelerometer samples, each turned into the body frame of
    the block's last sample by the gyro's rotation since it (a boxcar anti-alias against
    vibration without a plain average's lag, like EKF2's delta velocities rotated into one
    frame): to first order, ``a_i -> a_i - (Theta_e - Theta_i) x a_i``, ``Theta`` the gyro's
    integral, so the mean is ``(S_a - Theta_e x S_a + sum Theta_i x a_i) / k``. The airspeed is
    averaged over the same block. Scalar float arithmetic, compiled
    (:func:`polnav.filter.propagation.gravity_blocks`): a few 3-vectors per sample."""

    def __init__(self, k: int) -> None:
        self.k = k
        self._state = np.zeros(17)
        kernels()  # numba's import now, not at a live stream's first block

    def add(self, s: ImuSample) -> tuple[NDArray, float | None] | None:
        """Add a sample; at a block's end, its mean specific force and mean airspeed."""
        ends, means, speeds = self.add_block(np.array([float(s.t)]), np.asarray(s.gyro_rad_s, dtype=np.float64)[None],
                                             None if s.acc_m_s2 is None else np.asarray(s.acc_m_s2, dtype=np.float64)[None],
                                             None if s.airspeed_m_s is None else np.array([float(s.airspeed_m_s)]))
        return (means[0], speeds[0]) if ends.size else None

    def add_block(self, t: NDArray, gyro: NDArray, acc: NDArray | None,
                  speed: NDArray | None) -> tuple[NDArray[np.int64], NDArray, list[float | None]]:
        """:meth:`add` for each sample of a run (arrays, ``acc`` and ``speed`` one row per sample
        or None). Returns the indices of the samples that end a block, the blocks' means (m, 3)
        and mean airspeeds (None without one)."""
        n = t.size if acc is not None else 0
        ends, means, speeds = np.empty(n // self.k + 1, dtype=np.int64), np.empty((n // self.k + 1, 3)), np.empty(n // self.k + 1)
        m = kernels().gravity_blocks(self._state, float(self.k), t, gyro, _NO_ACC if acc is None else acc,
                                     _NO_SPEED if speed is None else speed, ends, means, speeds)
        return ends[:m], means[:m], [None if v != v else v for v in speeds[:m].tolist()]


@dataclass
class CompassStage:
    """Frames to observations: the compass on each exposure, blind to the filter (its own
    polarization horizon gives roll and pitch), with the sun's ephemeris from ``ephemeris_at``
    (a function of the exposure time). ``fixes`` keeps each exposure's time and fix;
    ``on_fix(event, fix)``, if given, sees each one as it is made."""

    camera: Camera
    ephemeris_at: Callable[[float], Ephemeris | None]
    on_fix: Callable[[FrameEvent, CompassFix], None] | None = None
    fixes: list[tuple[float, CompassFix]] = field(default_factory=list)

    def __call__(self, ev: FrameEvent) -> list[Observation]:
        fix = observe_exposure(self.camera, ev.frames, ephemeris=self.ephemeris_at(ev.t))
        self.fixes.append((ev.t, fix))
        if self.on_fix is not None:
            self.on_fix(ev, fix)
        return fix.observations(ev.t, ev.t_arrival)


class Pipeline:
    """Events into one :class:`~polnav.filter.AttitudeFilter`, the IMU clock driving (module
    docstring). ``gravity_every``: accelerometer samples averaged per gravity update (about the
    IMU rate over 50 Hz); ``compass``: what turns a :class:`FrameEvent` into observations."""

    def __init__(self, filt: AttitudeFilter, *, compass: Callable[[FrameEvent], list[Observation]] | None = None,
                 gravity_every: int = 1) -> None:
        if not isinstance(filt, AttitudeFilter):
            raise PolnavError(f"Pipeline needs an AttitudeFilter, got {type(filt).__name__}")
        if isinstance(gravity_every, bool) or not isinstance(gravity_every, int) or gravity_every < 1:
            raise PolnavError(f"gravity_every must be a whole number >= 1, got {gravity_every!r}")
        self.filter = filt
        self.compass = compass
        self._gravity = _GravityBlock(gravity_every)
        self._pending: list[tuple[float, int, FrameEvent | Observation]] = []
        self._seq = itertools.count()
        self.counts = {"imu": 0, "frames": 0, "observations": 0, "fused": 0}

    def push(self, ev: Event) -> None:
        """Take one event: an IMU sample is propagated at once (and releases what has arrived by
        its time); a frame or an observation waits for the IMU time to reach its arrival."""
        if isinstance(ev, ImuSample):
            self._imu(ev)
        elif isinstance(ev, ImuBlock):
            self._imu_block(ev)
        elif isinstance(ev, (FrameEvent, Observation)):
            if isinstance(ev, FrameEvent) and self.compass is None:
                raise PolnavError("a frame reached a pipeline without a compass stage")
            heapq.heappush(self._pending, (ev.t_arrival, next(self._seq), ev))
        else:
            raise PolnavError(f"not a pipeline event: {type(ev).__name__}")

    def _imu(self, s: ImuSample) -> None:
        f = self.filter
        f.predict(s.gyro_rad_s, s.t)
        self.counts["imu"] += 1
        g = self._gravity.add(s)
        if g is not None:
            f.update_gravity(g[0], s.t, airspeed_m_s=g[1])
        self._release(s.t)

    def _imu_block(self, blk: ImuBlock) -> None:
        """The samples of ``blk`` as :meth:`_imu` one by one would take them: propagated in runs
        that end where a pending event arrives, the gravity blocks' means given to
        :meth:`~polnav.filter.AttitudeFilter.predict_block` (with an airspeed, the runs end at
        them too, for :meth:`~polnav.filter.AttitudeFilter.update_gravity`)."""
        f = self.filter
        t, gyro = blk.t, blk.gyro_rad_s
        n = t.size
        ends, means, speeds = self._gravity.add_block(t, gyro, blk.acc_m_s2, blk.airspeed_m_s)
        arrivals = np.searchsorted(t, [p[0] for p in self._pending], side="left")
        stops = np.union1d(arrivals[arrivals < n], [n - 1])
        if blk.airspeed_m_s is not None:
            stops = np.union1d(stops, ends)
        g = i = 0
        for j in stops.tolist():
            if blk.airspeed_m_s is None:
                h = int(np.searchsorted(ends, j, side="right"))
                f.predict_block(t[i:j + 1], gyro[i:j + 1], ends[g:h] - i, means[g:h])
                g = h
            else:
                f.predict_block(t[i:j + 1], gyro[i:j + 1])
                if g < len(ends) and ends[g] == j:
                    f.update_gravity(means[g], float(t[j]), airspeed_m_s=speeds[g])
                    g += 1
            self._release(float(t[j]))
            i = j + 1
        self.counts["imu"] += n
    def _release(self, t: float) -> None:
        """Fuse the frames and observations that have arrived by the IMU time ``t``."""
        f = self.filter
        while self._pending and self._pending[0][0] <= t:
            ev = heapq.heappop(self._pending)[2]
            if isinstance(ev, FrameEvent):
                self.counts["frames"] += 1
                obs = self.compass(ev)
            else:
                obs = [ev]
            for o in obs:
                self.counts["observations"] += 1
                self.counts["fused"] += bool(f.update(o))

    def run(self, *sources: Iterable[Event]) -> FilterHistory:
        """Every event of ``sources`` (merged by arrival), then the filter's history with its
        final ``health``."""
        for ev in merge_sources(*sources):
            self.push(ev)
        hist = self.filter.history
        hist.health = self.filter.health
        return hist


def gravity_block(t: NDArray[np.float64], gravity_rate_hz: float) -> int:
    """Accelerometer samples per gravity update for IMU times ``t``: about the median rate over
    ``gravity_rate_hz``."""
    if t.size < 2:
        return 1
    return max(1, round(1.0 / float(np.median(np.diff(t))) / float(gravity_rate_hz)))


def run_filter(t_imu: ArrayLike, gyro_rad_s: ArrayLike, acc_m_s2: ArrayLike | None = None,
               observations: Iterable[Observation] = (), *, kind: str = "ekf", q_nb0: ArrayLike | None = None,
               record_every: int = 1, gravity_rate_hz: float = 50.0, airspeed_m_s: ArrayLike | None = None,
               **filter_kwargs) -> FilterHistory:
    """An :class:`~polnav.filter.AttitudeFilter` (``kind``, ``filter_kwargs``) over logged or
    simulated arrays through a :class:`Pipeline`: ``t_imu`` (N,) s, ``gyro_rad_s`` (N, 3),
    ``acc_m_s2`` (N, 3) or None (averaged in blocks of about ``gravity_rate_hz``),
    ``observations`` fused when the IMU time reaches their ``t_arrival`` (at their own ``t``),
    ``q_nb0`` the initial attitude (None: from the first gravity and sun observations),
    ``airspeed_m_s`` None, a scalar or (N,). A state row every ``record_every`` IMU samples."""
    t, gyro, acc, speed = _check_imu_arrays(t_imu, gyro_rad_s, acc_m_s2, airspeed_m_s)
    try:
        obs = list(observations)
    except TypeError:
        raise PolnavError(f"observations must be a sequence of observations, got {type(observations).__name__}") from None
    for o in obs:
        if not isinstance(o, Observation):
            raise PolnavError(f"observations must be Observation objects, got {type(o).__name__}")
    obs.sort(key=lambda o: o.t_arrival)
    if isinstance(record_every, (bool, np.bool_)) or not isinstance(record_every, (int, np.integer)) or record_every < 1:
        raise PolnavError(f"record_every must be a whole number >= 1, got {record_every!r}")
    gravity_rate_hz = number(gravity_rate_hz, "gravity_rate_hz", 0.0, lo_open=True)
    f = AttitudeFilter(kind, history_every=int(record_every), **filter_kwargs)
    if q_nb0 is not None:
        f.initialize(q_nb0, t=float(t[0]))
    pipe = Pipeline(f, gravity_every=gravity_block(t, gravity_rate_hz) if acc is not None else 1)
    return pipe.run([ImuBlock(t, gyro, acc, speed)], obs)
