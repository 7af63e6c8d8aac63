"""Monte Carlo of the attitude filter over simulated flights: clear sky, corrupted camera
observations, latency; RMSE, NEES consistency, divergences, gating and the cost of latency.

The flights are :func:`polnav.sim.simulate_flight`'s; the camera's observations its fast
path (the sun vector and the horizon's roll/pitch at the compass' sigma). ``sims/bench_filter.py``
prints the tables of docs/benchmarks.md from these.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError
from polnav.filter import FilterHistory
from polnav.pipeline import run_filter
from sims.quaternion import to_euler_zyx
from polnav.geometry import wrap_angle
from polnav.observations import Observation
from sims.metrics import attitude_error_vector, broad_error_angles, on_grid
from sims.pool import map_jobs

if TYPE_CHECKING:
    from polnav.sim import Flight

__all__ = ["BENCH_FLIGHT_DURATION_S", "BENCH_FLIGHT_IMU_RATE_HZ", "CALIBRATED_ACCEL_MG", "FLIGHT_CASES",
           "HORIZON_SIGMA_DEG", "START_WINDOW_S", "evaluate_flights", "filter_kwargs_for", "observation_status"]


#: The residual accelerometer offset after an autopilot's accelerometer calibration (assumed;
#: the ICM-42688-P's datasheet zero-g offset, which the default flights draw, is +-20 mg).
CALIBRATED_ACCEL_MG = 3.0
#: The horizon roll/pitch sigma of the compass (polnav.compass.horizon's reported sigma floor).
HORIZON_SIGMA_DEG = 0.25
#: Default flight length (s) and IMU rate (Hz) of the Monte Carlo: a minute, so that the
#: filter's convergence (bias and gyro sensitivity learned from the turns) is a small part.
BENCH_FLIGHT_DURATION_S = 60.0
BENCH_FLIGHT_IMU_RATE_HZ = 100.0

#: The start of a flight (s) over which the Monte Carlo also reports the heading RMSE (from
#: ``settle_s``): the convergence, apart.
START_WINDOW_S = 15.0

#: The flight-Monte-Carlo cases: (name, outlier_fraction, latency_s).
FLIGHT_CASES = (("clear", 0.0, 0.0), ("10 % corrupted", 0.1, 0.0), ("200 ms latency", 0.0, 0.2))


def _sun_obs_for_flight(flight: Flight, rate_hz: float, sigma_deg: float | None, seed: int, outlier_fraction: float,
                        latency_s: float) -> tuple[list[Observation], NDArray[np.bool_]]:
    """:func:`polnav.sim.sun_observations` (ephemeris sun, fast path) and its outlier mask."""
    from polnav.sim import sun_observations

    kw = {} if sigma_deg is None else {"sigma_deg": sigma_deg}
    res = sun_observations(flight, rate_hz, seed=seed, outlier_fraction=outlier_fraction, latency_s=latency_s, **kw)
    return list(res), np.asarray(res.outlier, dtype=bool)


def observation_status(hist: FilterHistory, obs: Sequence[Observation], kind: str = "sun") -> NDArray[np.int8]:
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


def filter_kwargs_for(fl: Flight, filter_kwargs: dict | None) -> dict[str, Any]:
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
    from polnav.sim import roll_pitch_observations, simulate_flight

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
    fkw = filter_kwargs_for(fl, filter_kwargs)
    if airspeed:
        fkw["airspeed_m_s"] = fl.speed_m_s
    hist = run_filter(t, fl.gyro_meas, fl.acc_meas, obs + horizon, kind=kind, **fkw)
    wall = time.perf_counter() - t0
    q = on_grid(hist.t, hist.q_nb, t)
    err_rpy = wrap_angle(np.stack(to_euler_zyx(q)) - np.stack(to_euler_zyx(q_true)))
    m = (t >= settle_s) & np.isfinite(q).all(axis=1)
    tot, _, _ = broad_error_angles(q, q_true)

    def mse(e: NDArray, sel: NDArray = m) -> float:
        return float(np.mean(e[sel] ** 2)) if sel.any() else np.nan

    sel = np.flatnonzero(t >= settle_s)[::nees_every]
    Pa = on_grid(hist.t, hist.P[:, :3, :3].reshape(-1, 9), t[sel]).reshape(-1, 3, 3)
    e = attitude_error_vector(q[sel], q_true[sel], error_frame)
    ok = np.isfinite(Pa).all(axis=(1, 2)) & np.isfinite(e).all(axis=1)
    nees = np.full(len(sel), np.nan)
    nees[ok] = np.einsum("ni,ni->n", e[ok], np.linalg.solve(Pa[ok], e[ok][..., None])[..., 0])
    status = observation_status(hist, obs)
    if horizon:
        status = np.concatenate([status, observation_status(hist, horizon, "roll_pitch")])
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
    """Monte Carlo over ``n_flights`` simulated flights (:func:`polnav.sim.simulate_flight`,
    ``duration_s`` at ``imu_rate_hz``, seeds ``seed .. seed + n_flights - 1``, the same flights in
    every case and for every kind), for each case of ``cases`` (name, fraction of corrupted
    camera observations, sun and horizon alike, latency in s of both). Sun observations: :func:`polnav.sim.sun_observations`
    (ephemeris sun, ``sun_sigma_deg`` per tangent axis, default the simulator's compass sigma) at
    ``sun_rate_hz``; the filter gets the accelerometer too, and with ``airspeed`` the flight's
    (true, constant) airspeed ``speed_m_s`` for the centripetal compensation of the gravity
    direction (``run_filter(airspeed_m_s=)``); with ``horizon_sigma_deg`` the compass' horizon
    roll/pitch too (:func:`polnav.sim.roll_pitch_observations`, at the camera rate, that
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
    results = map_jobs(_flight_job, jobs, workers, "flights")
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


