"""Camera-rate observations drawn from the observation model (the fast path): sun vectors,
headings and horizon roll/pitch, with optional outliers, latency and a skyline error.

Each returns a :class:`~polnav.sim.records.SimObservations` of
:mod:`polnav.observations` records; ``t`` is the exposure on the IMU clock,
``t_arrival = t + latency_s``. Outliers are exactly ``round(f m)`` of the ``m`` observations,
with the nominal covariance (a gate must reject them); ``.outlier`` marks them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.geometry import tangent_basis, wrap_angle
from polnav.observations import make_observation, make_observations
from polnav.checks import number, seed as check_seed
from polnav.sim.flight import Flight
from polnav.sim.records import SimObservations, common_args, frame_times, outlier_mask, outlier_range

__all__ = [
    "DEFAULT_ROLL_PITCH_SIGMA_DEG",
    "DEFAULT_SUN_SIGMA_DEG",
    "heading_observations",
    "roll_pitch_observations",
    "sun_observations",
    "sun_observations_along",
]

_DEG = np.pi / 180.0

#: Default compass sun-direction sigma (deg per tangent axis), a conservative middle between the
#: compass' clear-sky and cloudy figures (docs/simulation.md).
DEFAULT_SUN_SIGMA_DEG = 0.1
#: Default roll/pitch sigma of a horizon fix (deg): conservative, for the fast path only.
DEFAULT_ROLL_PITCH_SIGMA_DEG = 1.0


def _perturb(s: NDArray, angle: NDArray, rng: np.random.Generator) -> NDArray:
    """Unit rows ``s`` rotated by ``angle`` (rad) along the great circle toward a uniformly random
    tangent direction ``u``: ``cos(angle) s + sin(angle) u``."""
    B = tangent_basis(s)
    e1, e2 = B[..., 0], B[..., 1]
    phi = rng.uniform(0.0, 2 * np.pi, len(s))
    u = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    return np.cos(angle)[:, None] * s + np.sin(angle)[:, None] * u


def _unit_rows(name: str, v: ArrayLike, m: int) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64)
    if a.shape not in ((3,), (m, 3)) or not np.all(np.isfinite(a)) or \
            np.abs(np.linalg.norm(a, axis=-1) - 1.0).max(initial=0.0) > 1e-9:
        raise PolnavError(f"{name} must be finite unit vectors of shape (3,) or ({m}, 3), got shape {a.shape}")
    return a


def sun_observations_along(t: ArrayLike, sun_body: ArrayLike, sun_ned: ArrayLike,
                           sigma_deg: float = DEFAULT_SUN_SIGMA_DEG, *, seed: int | Sequence[int] = 0,
                           outlier_fraction: float = 0.0, outlier_range_deg: tuple[float, float] = (5.0, 90.0),
                           latency_s: float = 0.0, half_fov_deg: float | None = None) -> SimObservations:
    """``sun`` observations of the true body sun directions ``sun_body`` (m, 3, unit) at the
    exposures ``t`` (m,), ``ref`` the NED sun ``sun_ned`` ((3,) or (m, 3), unit).

    ``half_fov_deg``: keep only the exposures whose sun lies within that angle of the body's up
    axis ``-z`` (an up-looking camera). ``z`` is the truth ``s`` moved by an isotropic
    tangent-plane error of ``sigma_deg`` per axis, drawn from ``seed``: ``(a, b)`` independent
    ``N(0, sigma^2)`` along :func:`polnav.geometry.tangent_basis` ``(t1, t2)`` of ``s``,
    ``z = (s + a t1 + b t2) / |s + a t1 + b t2|``.

    ``cov = sigma^2 (I - z z^T)`` (rank 2, the compass' form). Outliers: ``outlier_fraction`` of
    them a direction ``outlier_range_deg`` away from the truth. ``.error_rad``: the angle between
    ``z`` and the truth."""
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    m = len(t)
    s = np.asarray(sun_body, dtype=np.float64)
    if s.shape != (m, 3):
        raise PolnavError(f"sun_body must have shape ({m}, 3) for {m} times, got {s.shape}")
    s = _unit_rows("sun_body", s, m)
    ref = _unit_rows("sun_ned", sun_ned, m)
    sigma = number(sigma_deg, "sigma_deg", 0.0, 90.0) * _DEG
    frac = number(outlier_fraction, "outlier_fraction", 0.0, 1.0)
    lat = number(latency_s, "latency_s", 0.0, 3600.0)
    lo, hi = outlier_range(outlier_range_deg)
    if not isinstance(seed, (int, np.integer)):
        if isinstance(seed, str) or not isinstance(seed, Sequence) or not seed:
            raise PolnavError(f"seed must be an integer >= 0 or a sequence of them, got {seed!r}")
        for x in seed:
            check_seed(x)
    else:
        check_seed(seed)
    if half_fov_deg is not None:
        seen = -s[:, 2] >= np.cos(np.deg2rad(number(half_fov_deg, "half_fov_deg", 0.0, 180.0)))
        t, s = t[seen], s[seen]
        ref = ref[seen] if ref.ndim == 2 else ref
        m = len(t)
    rng = np.random.default_rng(seed)
    ab = rng.normal(0.0, sigma, (m, 2))
    z = s + np.einsum("nij,nj->ni", tangent_basis(s), ab)
    mask = outlier_mask(m, frac, rng)
    if mask.any():
        z[mask] = _perturb(s[mask], rng.uniform(lo * _DEG, hi * _DEG, mask.sum()), rng)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    cov = sigma**2 * (np.eye(3) - z[:, :, None] * z[:, None, :])
    err = np.arccos(np.clip(np.sum(z * s, axis=1), -1.0, 1.0))
    obs = make_observations("sun", t, z, cov, ref, t + lat)
    return SimObservations(obs, outlier=mask, truth=s, error_rad=err)


def sun_observations(flight: Flight, rate_hz: float = 10.0, sigma_deg: float = DEFAULT_SUN_SIGMA_DEG, *,
                     seed: int = 0, outlier_fraction: float = 0.0, outlier_range_deg: tuple[float, float] = (5.0, 90.0),
                     latency_s: float = 0.0, t0_s: float = 0.0, sun_ned: ArrayLike | None = None) -> SimObservations:
    """``sun`` observations along a flight at ``rate_hz`` (exposures at ``t0_s + k / rate_hz``):
    :func:`sun_observations_along` of the true body sun ``R_nb^T ref``, ``ref``
    the ephemeris sun at each exposure (``sun_ned`` fixes it instead). Raises
    :class:`PolnavError` when the sun is below the night limit (-6 deg)."""
    common_args(sigma_deg, outlier_fraction, latency_s, seed)
    outlier_range(outlier_range_deg)
    t = frame_times(flight, rate_hz, t0_s)
    if sun_ned is None:
        s_ned, elev = flight.sun_ned_at(t)
        if np.rad2deg(elev.min()) < -6.0:
            raise PolnavError(f"the sun is below -6 deg elevation ({np.rad2deg(elev.min()):.1f} deg) during the "
                              "flight: the compass sees no sun; pick another start_time or pass sun_ned")
    else:
        s = np.asarray(sun_ned, dtype=np.float64)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.linalg.norm(s) == 0:
            raise PolnavError(f"sun_ned must be a finite non-zero 3-vector, got {np.asarray(sun_ned).tolist()}")
        s_ned = np.tile(s / np.linalg.norm(s), (len(t), 1))
    truth = np.einsum("nji,nj->ni", flight.R_nb_at(t), s_ned)  # R^T s
    return sun_observations_along(t, truth, s_ned, sigma_deg, seed=seed, outlier_fraction=outlier_fraction,
                                  outlier_range_deg=outlier_range_deg, latency_s=latency_s)


def heading_observations(flight: Flight, rate_hz: float = 10.0, sigma_deg: float | None = None, *,
                         sun_sigma_deg: float = DEFAULT_SUN_SIGMA_DEG, seed: int = 0,
                         outlier_fraction: float = 0.0, outlier_range_deg: tuple[float, float] = (5.0, 90.0),
                         latency_s: float = 0.0, t0_s: float = 0.0) -> SimObservations:
    """Fast-path ``heading`` observations: ``z = [yaw]`` (ZYX, from north toward east, in
    [0, 2 pi)) plus Gaussian noise. ``sigma_deg`` None: the compass' heading sigma from the sun
    sigma and the geometry, ``sun_sigma_deg / cos(sun elevation)`` (the first-order propagation
    of :func:`polnav.compass.heading.heading_from_sun` for an isotropic sun error and known
    roll/pitch), per exposure. Outliers: off by ``outlier_range_deg`` with a random sign."""
    if sigma_deg is None:
        sun_sigma = number(sun_sigma_deg, "sun_sigma_deg", 0.0, 90.0, lo_open=True)
        _, frac, lat = common_args(sun_sigma, outlier_fraction, latency_s, seed)
        t = frame_times(flight, rate_hz, t0_s)
        _, elev = flight.sun_ned_at(t)
        if np.rad2deg(elev.min()) < -6.0:
            raise PolnavError("the sun is below -6 deg elevation during the flight: no compass heading")
        sig = sun_sigma * _DEG / np.cos(elev)
    else:
        s, frac, lat = common_args(sigma_deg, outlier_fraction, latency_s, seed)
        t = frame_times(flight, rate_hz, t0_s)
        sig = np.full(len(t), s)
    truth = np.mod(flight.euler_at(t)[:, 2], 2 * np.pi)
    return _scalar_like(t, truth[:, None], sig[:, None], "heading", frac, outlier_range_deg, lat, seed)


def roll_pitch_observations(flight: Flight, rate_hz: float = 10.0,
                            sigma_deg: float = DEFAULT_ROLL_PITCH_SIGMA_DEG, *, seed: int = 0,
                            outlier_fraction: float = 0.0, outlier_range_deg: tuple[float, float] = (5.0, 90.0),
                            latency_s: float = 0.0, t0_s: float = 0.0, terrain_sigma_deg: float = 0.0,
                            terrain_corr_s: float = 10.0) -> SimObservations:
    """Fast-path ``roll_pitch`` observations (a horizon fix): ``z = [roll, pitch]`` (ZYX, rad)
    plus independent Gaussian noise of ``sigma_deg`` each (default 1 deg, conservative), the
    covariance they state; outliers: both angles off by ``outlier_range_deg`` with random signs.

    ``terrain_sigma_deg``: an error the horizon does not report, a first-order Gauss-Markov
    process per angle of that standard deviation and correlation time ``terrain_corr_s`` (a
    skyline of trees, buildings and hills, slowly changing as the vehicle flies and turns),
    added to the white noise."""
    s, frac, lat = common_args(sigma_deg, outlier_fraction, latency_s, seed)
    ts = number(terrain_sigma_deg, "terrain_sigma_deg", 0.0, 90.0) * _DEG
    tc = number(terrain_corr_s, "terrain_corr_s", 0.0, 1e6, lo_open=True)
    t = frame_times(flight, rate_hz, t0_s)
    truth = flight.euler_at(t)[:, :2]
    obs = _scalar_like(t, truth, np.full(truth.shape, s), "roll_pitch", frac, outlier_range_deg, lat, seed)
    if ts == 0.0:
        return obs
    # x[k] = a x[k-1] + sqrt(1 - a^2) ts n[k], a = exp(-dt / tc) (frames evenly spaced),
    # stationary from the start: x[0] ~ N(0, ts^2)
    from scipy.signal import lfilter

    rng = np.random.default_rng([seed, 1])
    a = float(np.exp(-1.0 / (rate_hz * tc)))
    n = rng.standard_normal(truth.shape)
    x0 = ts * n[0]
    x = lfilter([np.sqrt(1.0 - a * a) * ts], [1.0, -a], n[1:], axis=0, zi=(a * x0)[None, :])[0]
    x = np.concatenate([x0[None, :], x])
    out = [make_observation(o.kind, o.t, o.z + x[i], o.cov, o.ref, o.t_arrival) for i, o in enumerate(obs)]
    return SimObservations(out, outlier=obs.outlier, truth=obs.truth, error_rad=np.linalg.norm(wrap_angle(
        np.array([o.z for o in out]) - obs.truth), axis=1))


def _scalar_like(t: NDArray, truth: NDArray, sig: NDArray, kind: str, frac: float,
                 outlier_range_deg: tuple[float, float], lat: float, seed: int) -> SimObservations:
    """``z = truth + sig n`` (n standard normal), then the outliers: ``round(frac m)`` rows off by
    a uniform ``outlier_range_deg`` with random signs; headings wrapped to [0, 2 pi), roll to
    [-pi, pi) and pitch reflected into [-pi/2, pi/2]."""
    lo, hi = outlier_range(outlier_range_deg)
    rng = np.random.default_rng(seed)
    z = truth + sig * rng.standard_normal(truth.shape)
    mask = outlier_mask(len(t), frac, rng)
    if mask.any():
        off = rng.uniform(lo * _DEG, hi * _DEG, (mask.sum(), truth.shape[1])) * rng.choice([-1.0, 1.0], (mask.sum(), truth.shape[1]))
        z[mask] = truth[mask] + off
    if kind == "heading":
        z = np.mod(z, 2 * np.pi)
    elif kind == "roll_pitch":  # a reading is still an attitude: roll wrapped, pitch reflected into +-90 deg
        z[:, 0] = wrap_angle(z[:, 0])
        z[:, 1] = np.where(z[:, 1] > np.pi / 2, np.pi - z[:, 1], np.where(z[:, 1] < -np.pi / 2, -np.pi - z[:, 1], z[:, 1]))
    err = np.linalg.norm(wrap_angle(z - truth), axis=1)
    obs = [make_observation(kind, float(t[i]), z[i], np.diag(sig[i] ** 2), t_arrival=float(t[i]) + lat)
           for i in range(len(t))]
    return SimObservations(obs, outlier=mask, truth=truth, error_rad=err)


