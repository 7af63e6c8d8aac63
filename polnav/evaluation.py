"""Benchmarks of the attitude filter (issue 5, "Evaluation").

1. :func:`broad_errors`: the error metrics of BROAD (Laidig et al., Data 6(7), 2021), computed
   exactly as BROAD's ``example_code/broad_utils.py`` does: the error quaternion in the world
   frame ``q_diff = q_est (x) inv(q_true)``, total error ``2 acos|w|``, heading error
   ``2 atan|z/w|``, inclination error ``2 acos sqrt(w^2 + z^2)``, RMSE over the ``movement``
   samples with ``nanmean`` (samples with NaN truth drop out). The split is about the world z
   axis; polnav's NED world (:mod:`polnav.io.broad` maps BROAD's z-up world by ``diag(1,-1,-1)``)
   has its vertical on z as well, and the map changes the error quaternion to ``[w, x, -y, -z]``,
   so the three figures are the same number in either frame (tested).
2. :func:`evaluate_broad`: polnav's EKF and UKF on real BROAD IMU data with sun observations
   synthesized from the optical truth, against VQF 6D and 9D (the field's baseline, PyPI ``vqf``)
   on the same trials in the same run.
3. :func:`evaluate_flights`: Monte Carlo over simulated flights (:mod:`polnav.flightsim`):
   clear sky, 10 % corrupted sun observations, 200 ms latency; RMSE, NEES consistency,
   divergences, gating and the cost of latency.
4. :func:`bench_filter_speed`: microseconds per predict / update and the CPU share they imply.
5. :func:`bench_filter`: all of it as ``(label, value)`` rows for ``polnav bench``.

Quaternions are scalar-first Hamilton ``[w, x, y, z]`` (CONVENTIONS.md) throughout; their maths
is :mod:`polnav.filter.quaternion`'s.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.filter import AttitudeFilter, FilterHistory, run_filter
from polnav.observations import Observation, SunObservation
from polnav.filter.models import tangent_basis, wrap_angle
from polnav.filter.quaternion import (
    conjugate,
    from_rotvec,
    multiply,
    normalize,
    rotate_inverse,
    to_euler_zyx,
    to_rotvec,
)
from polnav.geometry import direction_ned
from polnav.io.broad import DEFAULT_BROAD_DIR, find_broad_trials, load_broad_trial

if TYPE_CHECKING:
    from polnav.flightsim import Flight

__all__ = [
    "BENCH_FLIGHT_DURATION_S", "BENCH_FLIGHT_IMU_RATE_HZ", "DEFAULT_BROAD_DIR", "FLIGHT_CASES", "VQF_6D_HEADING_NOTE",
    "bench_filter", "bench_filter_speed", "broad_error_angles", "broad_errors", "error_quat_earth", "evaluate_broad",
    "evaluate_flights", "remove_mean_heading_offset", "sun_observations_from_truth",
]

#: How the VQF 6D heading is scored, printed with its figures.
VQF_6D_HEADING_NOTE = ("6D heading is unobservable (arbitrary offset); BROAD's own evaluation code scores 9D "
                       "only, so 6D total/heading are after removing the mean heading offset over the "
                       "movement phase; 6D inclination is offset-free")


# -- 1. BROAD metrics -------------------------------------------------------------------------
def _check_quats(q: ArrayLike, name: str) -> NDArray[np.float64]:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 4:
        raise PolnavError(f"{name} must be quaternions of shape (n, 4), got {q.shape}")
    return q


def error_quat_earth(q_est: ArrayLike, q_true: ArrayLike) -> NDArray[np.float64]:
    """BROAD's error quaternion in the world frame: ``q_est (x) inv(q_true)``, both normalised
    first and the result normalised (BROAD ``calculateErrorQuatEarth``), shape ``(n, 4)``."""
    q_est, q_true = _check_quats(q_est, "q_est"), _check_quats(q_true, "q_true")
    if q_est.shape != q_true.shape:
        raise PolnavError(f"q_est {q_est.shape} and q_true {q_true.shape} differ in length")
    with np.errstate(invalid="ignore", divide="ignore"):
        return normalize(multiply(normalize(q_est), conjugate(normalize(q_true))))


def broad_error_angles(q_est: ArrayLike, q_true: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """Per-sample ``(total, heading, inclination)`` errors in radians, BROAD's definitions:
    ``2 acos|w|``, ``2 atan|z/w|``, ``2 acos sqrt(w^2 + z^2)`` of :func:`error_quat_earth`.
    The heading/inclination split is about the world z axis (vertical in BROAD's z-up world and
    in NED alike). NaN where either quaternion is NaN."""
    d = error_quat_earth(q_est, q_true)
    w, z = d[:, 0], d[:, 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        total = 2 * np.arccos(np.clip(np.abs(w), 0.0, 1.0))
        heading = 2 * np.arctan(np.abs(z / w))
        incl = 2 * np.arccos(np.clip(np.sqrt(w**2 + z**2), 0.0, 1.0))
    nan = ~np.isfinite(d).all(axis=1)
    for a in (total, heading, incl):
        a[nan] = np.nan
    return total, heading, incl


def _movement_mask(movement: ArrayLike | None, n: int) -> NDArray[np.bool_]:
    if movement is None:
        return np.ones(n, dtype=bool)
    m = np.asarray(movement)
    if m.shape != (n,):
        raise PolnavError(f"movement must be a mask of shape ({n},), got {m.shape}")
    return m.astype(bool)


def remove_mean_heading_offset(q_est: ArrayLike, q_true: ArrayLike,
                               movement: ArrayLike | None = None) -> tuple[NDArray[np.float64], float]:
    """For estimators whose heading is unobservable (6D): rotate ``q_est`` about the world z axis
    by minus the circular mean of the signed heading error ``2 atan2(z, w)`` of
    :func:`error_quat_earth` over the ``movement`` samples with finite truth. Returns the
    corrected quaternions and the offset removed (rad). Inclination errors are unchanged."""
    d = error_quat_earth(q_est, q_true)
    m = _movement_mask(movement, len(d)) & np.isfinite(d).all(axis=1)
    if not m.any():
        raise PolnavError("no movement sample with a finite truth to estimate the heading offset from")
    delta = 2 * np.arctan2(d[m, 3], d[m, 0])  # signed heading error (d has w >= 0)
    offset = float(np.arctan2(np.mean(np.sin(delta)), np.mean(np.cos(delta))))
    with np.errstate(invalid="ignore", divide="ignore"):
        return multiply(from_rotvec([0.0, 0.0, -offset]), normalize(q_est)), offset


def broad_errors(q_est: ArrayLike, q_true: ArrayLike, movement: ArrayLike | None = None) -> dict[str, float]:
    """BROAD's RMSE figures in degrees over the ``movement`` samples (all if None):
    ``{"total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg"}``. As in BROAD's
    ``calculateRMSE``, the mean is a ``nanmean``: samples with NaN truth (or a NaN estimate) drop
    out. Works the same in BROAD's z-up frame and in NED."""
    q_est, q_true = _check_quats(q_est, "q_est"), _check_quats(q_true, "q_true")
    m = _movement_mask(movement, len(q_true))
    total, heading, incl = broad_error_angles(q_est, q_true)
    if not np.isfinite(total[m]).any():
        raise PolnavError("no movement sample with finite estimate and truth: the RMSE is undefined")

    def rmse(e: NDArray) -> float:
        return float(np.rad2deg(np.sqrt(np.nanmean(e[m] ** 2))))

    return {"total_rmse_deg": rmse(total), "heading_rmse_deg": rmse(heading), "inclination_rmse_deg": rmse(incl)}


# -- sun observations from a ground truth ----------------------------------------------------
def _default_sun_ned() -> NDArray[np.float64]:
    return direction_ned(np.deg2rad(90.0 - 40.0), np.deg2rad(120.0))  # elevation 40, azimuth 120


def sun_observations_from_truth(t: ArrayLike, q_nb: ArrayLike, sun_ned: ArrayLike | None = None, *,
                                rate_hz: float = 10.0, sigma_deg: float = 0.2, seed: int | Sequence[int] = 0,
                                half_fov_deg: float | None = None, latency_s: float = 0.0) -> list[Observation]:
    """Sun-vector observations synthesized from a ground truth ``q_nb`` (FRD -> NED) sampled at
    times ``t``: one every ``1/rate_hz`` s (at the nearest truth sample), only where the truth is
    finite (and, with ``half_fov_deg``, only where the sun is within that angle of the body's up
    axis ``-z``, an up-looking camera). The true body sun vector ``R_nb^T sun_ned`` is perturbed
    by independent Gaussian angles of ``sigma_deg`` along two tangent axes; the covariance is
    ``sigma^2 (I - z z^T)`` (rank 2, in the tangent plane of the measured ``z``). ``sun_ned``
    defaults to elevation 40 deg, azimuth 120 deg. ``t_arrival = t + latency_s``."""
    t = np.asarray(t, dtype=np.float64)
    q = _check_quats(q_nb, "q_nb")
    if t.shape != (len(q),):
        raise PolnavError(f"t {t.shape} and q_nb {q.shape} differ in length")
    if rate_hz <= 0 or sigma_deg < 0 or latency_s < 0:
        raise PolnavError("rate_hz must be positive, sigma_deg and latency_s non-negative")
    sun = _default_sun_ned() if sun_ned is None else np.asarray(sun_ned, dtype=np.float64)
    if sun.shape != (3,) or not np.isfinite(sun).all() or np.linalg.norm(sun) == 0:
        raise PolnavError("sun_ned must be a non-zero finite 3-vector")
    sun = sun / np.linalg.norm(sun)
    times = np.arange(t[0], t[-1] + 1e-12, 1.0 / rate_hz)
    idx = np.unique(np.clip(np.searchsorted(t, times), 0, len(t) - 1))
    idx = idx[np.isfinite(q[idx]).all(axis=1)]
    s_body = rotate_inverse(normalize(q[idx]), sun)
    if half_fov_deg is not None:
        seen = -s_body[:, 2] >= np.cos(np.deg2rad(half_fov_deg))
        idx, s_body = idx[seen], s_body[seen]
    rng = np.random.default_rng(seed)
    sigma = np.deg2rad(sigma_deg)
    ab = rng.normal(0.0, sigma, (len(idx), 2))  # the error along two tangent axes of each vector
    out = []
    for k, sk, abk in zip(idx, s_body, ab):
        zk = sk + tangent_basis(sk) @ abk
        zk /= np.linalg.norm(zk)
        cov = sigma**2 * (np.eye(3) - np.outer(zk, zk))
        out.append(SunObservation(t=float(t[k]), sun_body=zk, cov_body=cov, sun_ned=sun, t_arrival=float(t[k]) + latency_s))
    return out


# -- the polnav filter on a grid of times ---------------------------------------------------
def _on_grid(t_src: NDArray, values: NDArray, t: NDArray) -> NDArray:
    """Values recorded at ``t_src`` (a :class:`~polnav.filter.FilterHistory` column: a row per IMU
    sample once the filter is initialized) taken at the samples ``t`` (the last record at or
    before each; NaN before the first record)."""
    if len(t_src) == 0:
        return np.full((len(t),) + np.shape(values)[1:], np.nan)
    if len(t_src) == len(t) and np.allclose(t_src, t):
        return values
    i = np.searchsorted(t_src, t + 1e-9, side="right") - 1
    out = values[np.clip(i, 0, None)].astype(np.float64, copy=True)
    out[i < 0] = np.nan
    return out


# -- 2. BROAD ---------------------------------------------------------------------------------
def _broad_paths(paths: Iterable[str | Path] | None) -> list[Path]:
    if paths is None:
        found = find_broad_trials()
        if not found:
            raise PolnavError(f"no BROAD trials in {DEFAULT_BROAD_DIR}; pass their paths")
        return found
    return [Path(p) for p in paths]


def _broad_polnav_job(args: tuple) -> dict[str, Any]:
    path, index, kind, sun_rate_hz, sun_sigma_deg, sun_ned, seed, half_fov_deg, filter_kwargs = args
    tr = load_broad_trial(path)
    obs = sun_observations_from_truth(tr.t, tr.q_nb_truth, sun_ned, rate_hz=sun_rate_hz, sigma_deg=sun_sigma_deg,
                                      seed=(seed, index), half_fov_deg=half_fov_deg)
    t0 = time.perf_counter()
    hist = run_filter(tr.t, tr.gyro_rad_s, tr.acc_m_s2, obs, kind=kind, **(filter_kwargs or {}))
    wall = time.perf_counter() - t0
    q = _on_grid(hist.t, hist.q_nb, tr.t)
    return {"trial": tr.name, "method": f"polnav {kind}", "wall_s": wall, "n_sun": len(obs),
            "sun_rejected": hist.health["sun_rejected"], "realignments": hist.health["realignments"],
            **broad_errors(q, tr.q_nb_truth, tr.movement)}


def _broad_vqf(path: Path) -> list[dict[str, Any]]:
    """VQF (online, causal: ``vqf.VQF.updateBatch``, default parameters) 6D and 9D on the raw
    BROAD-frame data, scored against ``opt_quat`` in BROAD's frame."""
    import vqf

    tr = load_broad_trial(path)
    t0 = time.perf_counter()
    out = vqf.VQF(1.0 / tr.rate_hz).updateBatch(tr.gyro_imu, tr.acc_imu, tr.mag_imu)
    wall = time.perf_counter() - t0
    q6, offset = remove_mean_heading_offset(out["quat6D"], tr.q_truth_broad, tr.movement)
    return [{"trial": tr.name, "method": "vqf 9D", "wall_s": wall,
             **broad_errors(out["quat9D"], tr.q_truth_broad, tr.movement)},
            {"trial": tr.name, "method": "vqf 6D (mean heading offset removed)", "wall_s": wall,
             "heading_offset_deg": float(np.rad2deg(offset)), **broad_errors(q6, tr.q_truth_broad, tr.movement)}]


def evaluate_broad(paths: Iterable[str | Path] | None = None, kinds: Sequence[str] = ("ekf", "ukf"), *,
                   sun_rate_hz: float = 10.0, sun_sigma_deg: float = 0.2, sun_ned: ArrayLike | None = None,
                   seed: int = 0, half_fov_deg: float | None = None, filter_kwargs: dict | None = None,
                   include_vqf: bool = True, workers: int = 2) -> list[dict[str, Any]]:
    """polnav's filters and the VQF baseline on BROAD trials, in BROAD's metrics.

    For each trial (default: the three in :data:`DEFAULT_BROAD_DIR`): the real gyro and
    accelerometer (mapped to FRD) drive each polnav filter ``kind`` (gravity updates from the
    accelerometer at ``run_filter``'s default rate, the filter's own gating), with sun
    observations synthesized from the optical truth at ``sun_rate_hz`` with ``sun_sigma_deg`` per tangent axis, where the truth is finite
    (:func:`sun_observations_from_truth`; the same observations for every kind). ``sun_ned``
    defaults to elevation 40 deg, azimuth 120 deg in the trial's NED (see :mod:`polnav.io.broad`:
    BROAD's world x axis is "north"). The filters start with ``q_nb0=None`` (their own TRIAD
    from the first sun vector and gravity). Baseline: VQF 6D and 9D, online, default parameters,
    on the raw BROAD-frame data against ``opt_quat`` (see :data:`VQF_6D_HEADING_NOTE`).

    Returns one dict per (trial, method): ``trial``, ``method``, ``total_rmse_deg``,
    ``heading_rmse_deg``, ``inclination_rmse_deg``, ``wall_s`` and extras (polnav: ``n_sun``, and
    ``sun_rejected``, ``realignments`` from the filter's ``health``; VQF 6D:
    ``heading_offset_deg``), followed by one
    ``trial="mean"`` dict per method (the mean over the trials, as BROAD averages trials).
    The polnav runs go to ``workers`` processes.
    """
    ps = _broad_paths(paths)
    sun = None if sun_ned is None else np.asarray(sun_ned, dtype=np.float64)
    rows: list[dict[str, Any]] = []
    if include_vqf:
        for p in ps:
            rows.extend(_broad_vqf(p))
    jobs = [(p, i, k, sun_rate_hz, sun_sigma_deg, sun, seed, half_fov_deg, filter_kwargs)
            for i, p in enumerate(ps) for k in kinds]
    if jobs:
        rows.extend(_map(_broad_polnav_job, jobs, workers, "BROAD"))
    order = {p.stem: i for i, p in enumerate(ps)}
    rows.sort(key=lambda r: (order.get(r["trial"], 0), r["method"]))
    metrics = ("total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg")
    for method in dict.fromkeys(r["method"] for r in rows):
        sel = [r for r in rows if r["method"] == method]
        rows.append({"trial": "mean", "method": method, "n_trials": len(sel),
                     **{m: float(np.mean([r[m] for r in sel])) for m in metrics}})
    return rows


def _map(fn, jobs: list, workers: int, what: str) -> list:
    """``fn`` over ``jobs`` in ``workers`` processes (in this process if 1), progress on stderr."""
    out = []
    t0 = time.perf_counter()
    step = max(1, len(jobs) // 10)
    if workers <= 1 or len(jobs) == 1:
        it = map(fn, jobs)
        pool = None
    else:
        pool = ProcessPoolExecutor(max_workers=workers)
        it = pool.map(fn, jobs)
    try:
        for i, r in enumerate(it, 1):
            out.append(r)
            if i % step == 0 or i == len(jobs):
                print(f"  [{what}] {i}/{len(jobs)} done, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    return out


# -- 3. simulated flights ---------------------------------------------------------------------
#: The residual accelerometer offset after an autopilot's accelerometer calibration (assumed;
#: the ICM-42688-P's datasheet zero-g offset, which the default flights draw, is +-20 mg).
CALIBRATED_ACCEL_MG = 3.0
#: Flights of the full-path case (rendered frames through the compass), their length (s; a
#: rendered frame costs 0.1 s) and camera rate.
RENDERED_FLIGHTS = 6
RENDERED_FLIGHT_DURATION_S = 15.0
RENDERED_CAMERA_HZ = 10.0
#: The horizon roll/pitch sigma of the compass (polnav.compass.horizon's reported sigma floor).
HORIZON_SIGMA_DEG = 0.25
#: Default flight length and IMU rate of the Monte Carlo. A minute, not the 15 s of before: the
#: first seconds are the filter's convergence (bias and gyro sensitivity learned from the
#: turns), where 200 ms of latency costs whatever filter 15 % of heading accuracy (a perfect
#: gyro in 15 s flights: 1.155 over 2-15 s in 40 flights, 1.04 after 10 s in 30), so 15 s
#: flights measured the start more than the flight. ~0.05 ms (EKF) and ~0.2 ms (UKF) per
#: 100 Hz IMU step with its updates on one core, twice that with 200 ms latency (the replays):
#: the whole ``bench_filter`` in about 12 minutes on 2 cores.
BENCH_FLIGHT_DURATION_S = 60.0
BENCH_FLIGHT_IMU_RATE_HZ = 100.0

#: The start of a flight (s) over which the Monte Carlo also reports the heading RMSE (from
#: ``settle_s``): the convergence, apart.
START_WINDOW_S = 15.0

#: The flight-Monte-Carlo cases: (name, outlier_fraction, latency_s).
FLIGHT_CASES = (("clear", 0.0, 0.0), ("10 % corrupted", 0.1, 0.0), ("200 ms latency", 0.0, 0.2))


def _attitude_error_vector(q_est: NDArray, q_true: NDArray, frame: str) -> NDArray:
    """Rotation vector of the attitude error: ``body``: ``q_est = q_true (x) Exp(e)``;
    ``world``: ``q_est = Exp(e) (x) q_true``. Shape ``(n, 3)``, radians."""
    d = multiply(conjugate(q_true), q_est) if frame == "body" else multiply(q_est, conjugate(q_true))
    return to_rotvec(normalize(d))


def _sun_obs_for_flight(flight: Flight, rate_hz: float, sigma_deg: float | None, seed: int, outlier_fraction: float,
                        latency_s: float) -> tuple[list[Observation], NDArray[np.bool_]]:
    """:func:`polnav.flightsim.sun_observations` (ephemeris sun, fast path) and its outlier mask."""
    from polnav.flightsim import sun_observations

    kw = {} if sigma_deg is None else {"sigma_deg": sigma_deg}
    res = sun_observations(flight, rate_hz, seed=seed, outlier_fraction=outlier_fraction, latency_s=latency_s, **kw)
    return list(res), np.asarray(res.outlier, dtype=bool)


def _obs_status(hist: FilterHistory, obs: Sequence[Observation], kind: str = "sun") -> NDArray[np.int8]:
    """Per observation (all of ``kind``): 1 accepted, 0 rejected by the gate, -1 no innovation
    recorded (used to initialize the filter, or rejected unfused as too old or from the future),
    matched to the history's innovations of that kind by measurement time (``innov_t`` is the
    observation's ``t``: a delayed observation is fused at its own time)."""
    inn = hist.innovations(kind)
    order = np.argsort(inn["innov_t"], kind="stable")
    it, acc = inn["innov_t"][order], inn["accepted"][order]
    ot = np.array([o.t for o in obs], dtype=np.float64)
    lo, hi = np.searchsorted(it, ot - 1e-9), np.searchsorted(it, ot + 1e-9)
    n_acc = np.concatenate([[0], np.cumsum(acc)])
    return np.where(hi > lo, (n_acc[hi] > n_acc[lo]).astype(np.int8), np.int8(-1)).astype(np.int8)


def _filter_kwargs_for(fl: Flight, filter_kwargs: dict | None) -> dict[str, Any]:
    """The filter's keyword arguments for a flight: ``imu`` defaults to the noise preset of the
    flight's IMU (the filter configured for its part, as a user would); ``imu=None`` gives
    :class:`AttitudeFilter`'s own defaults."""
    fkw = dict(filter_kwargs or {})
    if "imu" not in fkw and fl.imu.filter_preset:
        fkw["imu"] = fl.imu.filter_preset
    return fkw


def _flight_job(args: tuple) -> dict[str, Any]:
    (seed, kind, case, outlier_fraction, latency_s, duration_s, imu_rate_hz, sun_rate_hz, sun_sigma_deg,
     settle_s, nees_every, error_frame, flight_kwargs, filter_kwargs, airspeed, horizon_sigma_deg,
     horizon_terrain_deg) = args
    from polnav.flightsim import roll_pitch_observations, simulate_flight

    fl = simulate_flight(duration_s, imu_rate_hz, seed, **(flight_kwargs or {}))
    t = np.asarray(fl.t, dtype=np.float64)
    q_true = fl.q_at(t)
    obs, outliers = _sun_obs_for_flight(fl, sun_rate_hz, sun_sigma_deg, seed + 7919, outlier_fraction, latency_s)
    horizon, h_outliers = [], np.zeros(0, dtype=bool)
    if horizon_sigma_deg is not None:
        res = roll_pitch_observations(fl, sun_rate_hz, horizon_sigma_deg, seed=seed + 104729,
                                      outlier_fraction=outlier_fraction, latency_s=latency_s,
                                      terrain_sigma_deg=horizon_terrain_deg)
        horizon, h_outliers = list(res), np.asarray(res.outlier, dtype=bool)
    t0 = time.perf_counter()
    fkw = _filter_kwargs_for(fl, filter_kwargs)
    if airspeed:
        fkw["airspeed_m_s"] = fl.speed_m_s
    hist = run_filter(t, fl.gyro_meas, fl.acc_meas, obs + horizon, kind=kind, **fkw)
    wall = time.perf_counter() - t0
    q = _on_grid(hist.t, hist.q_nb, t)
    err_rpy = wrap_angle(np.stack(to_euler_zyx(q)) - np.stack(to_euler_zyx(q_true)))
    m = (t >= settle_s) & np.isfinite(q).all(axis=1)
    tot, _, _ = broad_error_angles(q, q_true)

    def mse(e: NDArray, sel: NDArray = m) -> float:
        return float(np.mean(e[sel] ** 2)) if sel.any() else np.nan

    sel = np.flatnonzero(t >= settle_s)[::nees_every]
    Pa = _on_grid(hist.t, hist.P[:, :3, :3].reshape(-1, 9), t[sel]).reshape(-1, 3, 3)
    e = _attitude_error_vector(q[sel], q_true[sel], error_frame)
    ok = np.isfinite(Pa).all(axis=(1, 2)) & np.isfinite(e).all(axis=1)
    nees = np.full(len(sel), np.nan)
    nees[ok] = np.einsum("ni,ni->n", e[ok], np.linalg.solve(Pa[ok], e[ok][..., None])[..., 0])
    status = _obs_status(hist, obs)
    if horizon:
        status = np.concatenate([status, _obs_status(hist, horizon, "roll_pitch")])
        outliers = np.concatenate([outliers, h_outliers])
    rejected = status == 0
    return {
        "seed": seed, "kind": kind, "case": case, "wall_s": wall, "n_steps": len(t),
        "mse_roll": mse(err_rpy[0]), "mse_pitch": mse(err_rpy[1]), "mse_heading": mse(err_rpy[2]),
        "mse_total": mse(tot),
        "mse_heading_start": mse(err_rpy[2], m & (t < START_WINDOW_S)),
        "final_error_deg": float(np.rad2deg(tot[-1])) if np.isfinite(tot[-1]) else np.inf,
        "nees": nees, "n_obs": len(obs) + len(horizon), "n_corrupted": int(outliers.sum()),
        "n_rejected": int(rejected.sum()),
        "n_rejected_corrupted": int((rejected & outliers).sum()),
        "n_rejected_clean": int((rejected & ~outliers).sum()),
        "n_accepted_corrupted": int(((status == 1) & outliers).sum()),
        "n_not_fused": int((status < 0).sum()),
        "realignments": hist.health["realignments"],
    }


def evaluate_flights(n_flights: int = 100, kinds: Sequence[str] = ("ekf", "ukf"), *,
                     duration_s: float = BENCH_FLIGHT_DURATION_S, imu_rate_hz: float = BENCH_FLIGHT_IMU_RATE_HZ,
                     sun_rate_hz: float = 10.0, sun_sigma_deg: float | None = None,
                     settle_s: float = 2.0, divergence_deg: float = 10.0, nees_every: int = 10,
                     error_frame: str = "body", seed: int = 0, workers: int = 2,
                     cases: Sequence[tuple[str, float, float]] = FLIGHT_CASES, flight_kwargs: dict | None = None,
                     filter_kwargs: dict | None = None, airspeed: bool = False,
                     horizon_sigma_deg: float | None = None,
                     horizon_terrain_deg: float = 0.0) -> list[dict[str, Any]]:
    """Monte Carlo over ``n_flights`` simulated flights (:func:`polnav.flightsim.simulate_flight`,
    ``duration_s`` at ``imu_rate_hz``, seeds ``seed .. seed + n_flights - 1``, the same flights in
    every case and for every kind), for each case of ``cases`` (name, fraction of corrupted
    camera observations, sun and horizon alike, latency in s of both). Sun observations: :func:`polnav.flightsim.sun_observations`
    (ephemeris sun, ``sun_sigma_deg`` per tangent axis, default flightsim's compass sigma) at
    ``sun_rate_hz``; the filter gets the accelerometer too, and with ``airspeed`` the flight's
    (true, constant) airspeed ``speed_m_s`` for the centripetal compensation of the gravity
    direction (``run_filter(airspeed_m_s=)``); with ``horizon_sigma_deg`` the compass' horizon
    roll/pitch too (:func:`polnav.flightsim.roll_pitch_observations`, at the camera rate, that
    sigma each; what the compass gives with a clear sky and the horizon in view), plus with
    ``horizon_terrain_deg`` an error they do not report, correlated over 10 s (a skyline's:
    ``roll_pitch_observations(terrain_sigma_deg=)``). The filter is configured with the noise preset of the flight's IMU
    (``ImuSpec.filter_preset``) unless ``filter_kwargs`` names an ``imu`` (``None``: the
    defaults).

    Metrics per (kind, case), over the samples after ``settle_s``: heading (yaw), roll and pitch
    RMSE pooled over all flights (deg); NEES of the 3-dof attitude error against the attitude
    block ``P[:3, :3]`` every ``nees_every``-th sample (``error_frame`` says how the filter
    defines its attitude error: ``body`` ``q = q_true (x) Exp(e)``, polnav's, or ``world``) as
    the fraction of samples inside the two-sided 95 % chi-square(3) band, the mean (3 when
    consistent) and the median (2.37; robust to a few diverged flights),
    plus the Monte Carlo ANEES (NEES averaged over the flights at each time) inside its 95 %
    band; divergences (final total error > ``divergence_deg``); rejected vs corrupted
    observations (matched to the history's sun and roll/pitch innovations), realignments (the filter's
    ``health``); and for the latency case the RMSE ratio to the clear case. The heading RMSE is
    also given over the start alone (``heading_start_rmse_deg``: ``settle_s <= t <
    START_WINDOW_S``), with its latency ratio. Returns one dict per (kind, case).
    """
    from scipy.stats import chi2

    if error_frame not in ("body", "world"):
        raise PolnavError(f"error_frame is 'body' or 'world', got {error_frame!r}")
    jobs = [(seed + i, kind, name, frac, lat, duration_s, imu_rate_hz, sun_rate_hz, sun_sigma_deg, settle_s,
             nees_every, error_frame, flight_kwargs, filter_kwargs, bool(airspeed), horizon_sigma_deg,
             float(horizon_terrain_deg))
            for kind in kinds for name, frac, lat in cases for i in range(n_flights)]
    results = _map(_flight_job, jobs, workers, "flights")
    lo, hi = chi2.ppf([0.025, 0.975], 3)
    rows = []
    for kind in kinds:
        clear, clear_rs = None, {}
        for name, frac, lat in cases:
            rs = [r for r in results if r["kind"] == kind and r["case"] == name]
            row: dict[str, Any] = {"kind": kind, "case": name, "n_flights": len(rs), "duration_s": duration_s,
                                   "outlier_fraction": frac, "latency_s": lat}
            for k in ("heading", "roll", "pitch", "total", "heading_start"):
                row[f"{k}_rmse_deg"] = float(np.rad2deg(np.sqrt(np.nanmean([r[f"mse_{k}"] for r in rs]))))
            row["diverged"] = int(sum(r["final_error_deg"] > divergence_deg for r in rs))
            row["wall_s_per_flight"] = float(np.mean([r["wall_s"] for r in rs]))
            row["us_per_imu_step"] = float(np.mean([r["wall_s"] / r["n_steps"] for r in rs]) * 1e6)
            N = np.array([r["nees"] for r in rs])
            fin = np.isfinite(N)
            row["nees_mean"] = float(np.mean(N[fin])) if fin.any() else np.nan
            row["nees_median"] = float(np.median(N[fin])) if fin.any() else np.nan  # 2.37 when consistent
            row["nees_in_95"] = float(np.mean((N[fin] >= lo) & (N[fin] <= hi))) if fin.any() else np.nan
            # Monte Carlo ANEES: the mean over the flights at each time, chi2(3 N) / N band
            cols = fin.all(axis=0)
            alo, ahi = chi2.ppf([0.025, 0.975], 3 * len(rs)) / len(rs)
            A = N[:, cols].mean(axis=0)
            row["anees_in_95"] = float(np.mean((A >= alo) & (A <= ahi))) if cols.any() else np.nan
            for key in ("n_obs", "n_corrupted", "n_rejected", "n_rejected_corrupted", "n_rejected_clean",
                        "n_accepted_corrupted", "n_not_fused", "realignments"):
                row[key] = int(sum(r[key] for r in rs))
            if frac == 0.0 and lat == 0.0 and clear is None:
                clear, clear_rs = row, {r["seed"]: r for r in rs}
            elif lat > 0 and clear is not None:
                row["heading_rmse_ratio_vs_no_latency"] = row["heading_rmse_deg"] / clear["heading_rmse_deg"]
                row["heading_start_rmse_ratio_vs_no_latency"] = (row["heading_start_rmse_deg"]
                                                                 / clear["heading_start_rmse_deg"])
                row["total_rmse_ratio_vs_no_latency"] = row["total_rmse_deg"] / clear["total_rmse_deg"]
                # paired (same flight) per-flight ratio, median: robust to a divergence in either case
                with np.errstate(invalid="ignore", divide="ignore"):
                    paired = [np.sqrt(r["mse_total"] / clear_rs[r["seed"]]["mse_total"]) for r in rs
                              if r["seed"] in clear_rs]
                row["total_rmse_ratio_vs_no_latency_median"] = float(np.nanmedian(paired)) if paired else np.nan
            rows.append(row)
    return rows


def _rendered_flight_job(args: tuple) -> list[dict[str, Any]]:
    seed, kinds, duration_s, imu_rate_hz, camera_rate_hz, size, settle_s = args
    from polnav.camera.camera import Camera
    from polnav.camera.presets import default_fisheye_spec
    from polnav.flightsim import rendered_observations, simulate_flight

    fl = simulate_flight(duration_s, imu_rate_hz, seed)
    obs = rendered_observations(fl, Camera(default_fisheye_spec(*size)), camera_rate_hz, seed=seed, blind=True)
    t = np.asarray(fl.t, dtype=np.float64)
    q_true = fl.q_at(t)
    out = []
    for kind in kinds:
        hist = run_filter(t, fl.gyro_meas, fl.acc_meas, list(obs) + obs.horizon, kind=kind,
                          **_filter_kwargs_for(fl, None))
        q = _on_grid(hist.t, hist.q_nb, t)
        err = wrap_angle(np.stack(to_euler_zyx(q)) - np.stack(to_euler_zyx(q_true)))
        m = (t >= settle_s) & np.isfinite(q).all(axis=1)
        out.append({"seed": seed, "kind": kind, "mse": np.mean(err[:, m] ** 2, axis=1), "frames": obs.frames,
                    "sun_fixes": len(obs), "horizon_fixes": len(obs.horizon), "sun_errors": obs.error_rad})
    return out


def evaluate_rendered_flights(n_flights: int = 6, kinds: Sequence[str] = ("ekf", "ukf"), *,
                              duration_s: float = RENDERED_FLIGHT_DURATION_S,
                              imu_rate_hz: float = BENCH_FLIGHT_IMU_RATE_HZ, camera_rate_hz: float = 2.0, size: tuple[int, int] = (612, 512), settle_s: float = 2.0,
                              seed: int = 0, workers: int = 2) -> list[dict[str, Any]]:
    """The full path: ``n_flights`` simulated flights whose camera frames (``size``, fisheye DoFP,
    8 bit, sensor noise, at ``camera_rate_hz``) are rendered and run through the whole compass
    blind to the truth (:func:`polnav.flightsim.rendered_observations` with ``blind``: its own
    horizon's roll/pitch for the sun/anti-sun choice), its sun vectors and horizon roll/pitch
    fused with the IMU by each filter ``kind``. Returns one dict per kind: heading / roll / pitch
    RMSE (deg) after ``settle_s``, frames, sun and horizon fixes, and the compass' median sun
    vector error (deg)."""
    jobs = [(seed + i, tuple(kinds), duration_s, imu_rate_hz, camera_rate_hz, tuple(size), settle_s)
            for i in range(n_flights)]
    results = [r for rs in _map(_rendered_flight_job, jobs, workers, "rendered flights") for r in rs]
    rows = []
    for kind in kinds:
        rs = [r for r in results if r["kind"] == kind]
        rmse = np.rad2deg(np.sqrt(np.mean([r["mse"] for r in rs], axis=0)))
        rows.append({"kind": kind, "n_flights": len(rs), "roll_rmse_deg": float(rmse[0]),
                     "pitch_rmse_deg": float(rmse[1]), "heading_rmse_deg": float(rmse[2]),
                     "frames": int(sum(r["frames"] for r in rs)), "sun_fixes": int(sum(r["sun_fixes"] for r in rs)),
                     "horizon_fixes": int(sum(r["horizon_fixes"] for r in rs)),
                     "sun_error_median_deg": float(np.rad2deg(np.median(np.concatenate([r["sun_errors"] for r in rs]))))})
    return rows


# -- 4. speed ---------------------------------------------------------------------------------
def bench_filter_speed(kinds: Sequence[str] = ("ekf", "ukf"), n: int = 2000, repeat: int = 3,
                       imu_rate_hz: float = 400.0, camera_rate_hz: float = 30.0, gravity_rate_hz: float = 50.0,
                       filter_kwargs: dict | None = None) -> list[dict[str, Any]]:
    """Microseconds per ``predict``, ``update_gravity`` and ``update_sun`` for each filter kind
    (best of ``repeat`` runs of ``n`` calls, one warm-up), per *step* (a predict followed by a
    sun update, alternating as in operation: slower than the sum of the two timed alone, whose
    code then stays in the CPU's caches), and the CPU share of one core for an ``imu_rate_hz``
    IMU (a predict per sample), gravity updates at ``gravity_rate_hz`` (what ``run_filter``
    does by default) and a ``camera_rate_hz`` camera (a sun update per frame). The gravity
    average of the default ``gravity_mode="inertial"`` is running. Timed on one core
    (:func:`polnav.bench.one_core`)."""
    from polnav.bench import one_core

    sun_ned = _default_sun_ned()
    rows = []
    for kind in kinds:
        f = AttitudeFilter(kind=kind, **(filter_kwargs or {}))
        f.initialize(q_nb=np.array([1.0, 0.0, 0.0, 0.0]), t=0.0)
        with one_core():
            per = _time_filter_calls(f, sun_ned, n, repeat, 1.0 / imu_rate_hz)
        share = (imu_rate_hz * per["predict"] + gravity_rate_hz * per["update_gravity"]
                 + camera_rate_hz * per["update_sun"]) * 1e-6
        rows.append({"kind": kind, "predict_us": per["predict"], "update_gravity_us": per["update_gravity"],
                     "update_sun_us": per["update_sun"], "step_us": per["step"], "cpu_share": share,
                     "imu_rate_hz": imu_rate_hz, "gravity_rate_hz": gravity_rate_hz, "camera_rate_hz": camera_rate_hz})
    return rows


def _time_filter_calls(f: AttitudeFilter, sun_ned: NDArray, n: int, repeat: int, dt: float) -> dict[str, float]:
    """Best-of-``repeat`` microseconds per call of ``f.predict``, ``f.update_gravity`` and
    ``f.update_sun`` (``n`` calls each, after one warm-up batch), and per ``step`` (``predict``
    then ``update_sun``). The sun measurements are the body sun vector of the estimate (a
    consistent measurement) with its tangent-plane covariance: for ``update_sun`` computing
    them is timed on its own and subtracted; for ``step`` they are computed before the timed
    loop, along the attitudes the constant rate will take the estimate through."""
    from polnav.bench import best_time

    gyro = np.array([0.01, -0.02, 0.03])
    acc = np.array([0.0, 0.0, -9.81])
    var = np.deg2rad(0.2) ** 2
    clock = [0.0]
    f.update_gravity(acc, clock[0])  # start the gravity average

    def sun_measurement(q: NDArray) -> tuple[NDArray, NDArray]:
        z = rotate_inverse(q, sun_ned)
        return z, var * (np.eye(3) - np.outer(z, z))

    def predicts() -> None:
        for _ in range(n):
            clock[0] += dt
            f.predict(gyro, clock[0])

    def gravities() -> None:
        for _ in range(n):
            f.update_gravity(acc, clock[0])

    def suns() -> None:
        for _ in range(n):
            z, cov = sun_measurement(f.q_nb)
            f.update_sun(z, sun_ned, cov, clock[0])

    def sun_measurements() -> None:
        for _ in range(n):
            sun_measurement(f.q_nb)

    per = {label: best_time(fn, repeat) / n * 1e6
           for label, fn in (("predict", predicts), ("update_gravity", gravities), ("update_sun", suns),
                             ("sun_measurement", sun_measurements))}
    per["update_sun"] = max(per["update_sun"] - per.pop("sun_measurement"), 0.0)
    best = np.inf
    for k in range(max(1, repeat) + 1):  # the first run warms up
        w = np.linalg.solve(np.eye(3) + f.gyro_sensitivity, gyro - f.gyro_bias)  # the filter's rate
        steps = np.arange(1, n + 1)[:, None] * dt
        q_ahead = multiply(f.q_nb, from_rotvec(w * steps))
        meas = [sun_measurement(q) for q in q_ahead]
        t0 = time.perf_counter()
        for z, cov in meas:
            clock[0] += dt
            f.predict(gyro, clock[0])
            f.update_sun(z, sun_ned, cov, clock[0])
        if k > 0:
            best = min(best, time.perf_counter() - t0)
    per["step"] = best / n * 1e6
    return per


# -- 5. rows for polnav bench ----------------------------------------------------------------
def _fmt_broad(r: dict) -> str:
    return f"{r['total_rmse_deg']:.2f} / {r['heading_rmse_deg']:.2f} / {r['inclination_rmse_deg']:.2f} deg"


def _rmse_row(head: str, r: dict[str, Any]) -> tuple[str, str]:
    return (f"{head}: heading / roll / pitch RMSE",
            f"{r['heading_rmse_deg']:.3f} / {r['roll_rmse_deg']:.3f} / {r['pitch_rmse_deg']:.3f} deg")


def _flights_head(r: dict[str, Any]) -> str:
    return (f"filter flights {r['kind']} {r['case']} ({r['n_flights']} x {r['duration_s']:g} s, "
            f"{BENCH_FLIGHT_IMU_RATE_HZ:g} Hz)")


def bench_filter(repeat: int, n_flights: int | None = None, broad_paths: Iterable[str | Path] | None = None,
                 workers: int = 2) -> list[tuple[str, str]]:
    """Issue 5's evaluation as ``polnav bench`` rows: BROAD (polnav EKF/UKF with synthesized sun
    vs VQF 6D/9D; total / heading / inclination RMSE per trial and the mean), the simulated-flight
    Monte Carlo (``n_flights``, default ``POLNAV_BENCH_FLIGHTS`` or 100;
    :data:`BENCH_FLIGHT_DURATION_S` at :data:`BENCH_FLIGHT_IMU_RATE_HZ` each; its extra cases
    for the EKF alone) and the filter speed (:func:`bench_filter_speed` in three rounds spread
    over the run, the best of them reported with the steps of each). BROAD rows are skipped,
    with a row saying so, when the data is absent."""
    rows: list[tuple[str, str]] = []
    # the speed in three rounds spread over the bench (now, after the main Monte Carlo, at the
    # end): this virtual machine's neighbours slow it for minutes at a time
    speed_rounds = [bench_filter_speed(repeat=max(7, repeat))]
    try:
        paths = _broad_paths(broad_paths)
    except PolnavError as e:
        rows.append(("filter BROAD", f"skipped: {e}"))
        paths = []
    if paths:
        import importlib.util

        has_vqf = importlib.util.find_spec("vqf") is not None
        if not has_vqf:
            rows.append(("filter BROAD vqf baseline", "skipped: vqf not installed (pip install vqf)"))
        for r in evaluate_broad(paths, workers=workers, include_vqf=has_vqf):
            rows.append((f"filter BROAD {r['trial']}, {r['method']}: total/heading/incl RMSE", _fmt_broad(r)))
        if has_vqf:
            rows.append(("filter BROAD vqf 6D heading", VQF_6D_HEADING_NOTE))
    nf = int(os.environ.get("POLNAV_BENCH_FLIGHTS", "100")) if n_flights is None else n_flights
    # the camera's observations with a clear sky: the sun vector and the horizon's roll/pitch,
    # each at the compass' reported sigma
    for r in evaluate_flights(nf, workers=workers, horizon_sigma_deg=HORIZON_SIGMA_DEG):
        head = _flights_head(r)
        rows.append(_rmse_row(head, r))
        rows.append((f"{head}: NEES mean (3 ideal) / median (2.37), in 95 % band, ANEES in band",
                     (f"{r['nees_mean']:.2f} / {r['nees_median']:.2f}, {100 * r['nees_in_95']:.0f} %, "
                      f"{100 * r['anees_in_95']:.0f} %")))
        rows.append((f"{head}: diverged (final error > 10 deg)", f"{r['diverged']}"))
        rows.append((f"{head}: rejected observations",
                     (f"{r['n_rejected']} rejected of {r['n_obs']}: {r['n_rejected_corrupted']} of the "
                      f"{r['n_corrupted']} corrupted ({r['n_accepted_corrupted']} accepted), "
                      f"{r['n_rejected_clean']} clean; {r['realignments']} realignments")))
        if "heading_rmse_ratio_vs_no_latency" in r:
            rows.append((f"{head}: RMSE ratio vs no latency: heading, total (pooled); total (median per flight)",
                         (f"{r['heading_rmse_ratio_vs_no_latency']:.3f}, {r['total_rmse_ratio_vs_no_latency']:.3f}; "
                         f"{r['total_rmse_ratio_vs_no_latency_median']:.3f}")))
            rows.append((f"{head}: heading RMSE and its ratio vs no latency over the start (t < {START_WINDOW_S:g} s)",
                         f"{r['heading_start_rmse_deg']:.3f} deg, {r['heading_start_rmse_ratio_vs_no_latency']:.3f}"))
    speed_rounds.append(bench_filter_speed(repeat=max(7, repeat)))
    # the same flights again: with the filter's defaults (AttitudeFilter(), not configured for
    # the IMU); with no horizon in view (the sun alone beside the accelerometer: the tilt
    # gravity leaves maps into heading through the sun, about tan(sun elevation) times it),
    # also after an accelerometer calibration and with the airspeed for the centripetal
    # compensation of gravity (a fixed-wing's pitot; block gravity, where it pays, see
    # polnav.filter.attitude)
    from polnav.flightsim import GRAVITY_M_S2, ICM42688P

    imu = replace(ICM42688P, accel_turn_on_bias=CALIBRATED_ACCEL_MG * 1e-3 * GRAVITY_M_S2)
    extra = (("clear, AttitudeFilter() defaults", {"filter_kwargs": {"imu": None},
                                                   "horizon_sigma_deg": HORIZON_SIGMA_DEG}),
             (f"clear, the horizon {HORIZON_SIGMA_DEG:g} deg off over 10 s (a skyline's error)",
              {"horizon_sigma_deg": HORIZON_SIGMA_DEG, "horizon_terrain_deg": HORIZON_SIGMA_DEG}),
             ("sun only (no horizon in view)", {}),
             (f"sun only, accelerometer offset {CALIBRATED_ACCEL_MG:g} mg", {"flight_kwargs": {"imu": imu}}),
             ("sun only, airspeed-compensated gravity (gravity_mode=block)",
              {"airspeed": True, "filter_kwargs": {"gravity_mode": "block"}}))
    for case, kw in extra:  # the EKF alone (the UKF agrees with it to 0.001 deg in every case)
        for r in evaluate_flights(nf, ("ekf",), workers=workers, cases=((case, 0.0, 0.0),), **kw):
            head = _flights_head(r)
            rows.append(_rmse_row(head, r))
            rows.append((f"{head}: NEES mean / in 95 % band", f"{r['nees_mean']:.2f}, {100 * r['nees_in_95']:.0f} %"))
    for r in evaluate_rendered_flights(RENDERED_FLIGHTS, workers=workers, camera_rate_hz=RENDERED_CAMERA_HZ):
        head = (f"filter full path {r['kind']} ({r['n_flights']} x {RENDERED_FLIGHT_DURATION_S:g} s, rendered 612x512 "
                f"frames at {RENDERED_CAMERA_HZ:g} Hz through the compass, sun + horizon)")
        rows.append(_rmse_row(head, r))
        rows.append((f"{head}: sun fixes, horizon fixes of frames; sun vector error median",
                     f"{r['sun_fixes']}, {r['horizon_fixes']} of {r['frames']}; {r['sun_error_median_deg']:.3f} deg"))
    speed_rounds.append(bench_filter_speed(repeat=max(7, repeat)))
    for rs in zip(*speed_rounds):  # per kind, its three rounds
        best = {k: min(r[k] for r in rs) for k in ("predict_us", "update_gravity_us", "update_sun_us", "step_us",
                                                   "cpu_share")}
        kind = rs[0]["kind"]
        rows.append((f"filter {kind}: predict / update_gravity / update_sun (best of 3 rounds)",
                     f"{best['predict_us']:.0f} / {best['update_gravity_us']:.0f} / {best['update_sun_us']:.0f} us"))
        rows.append((f"filter {kind}: predict + update_sun, alternating (a step): best; the rounds",
                     f"{best['step_us']:.0f} us; " + ", ".join(f"{r['step_us']:.0f}" for r in rs)))
        rows.append((f"filter {kind}: CPU share, 400 Hz IMU + 50 Hz gravity + 30 Hz camera",
                     f"{100 * best['cpu_share']:.1f} % of one core"))
    return rows
