"""polnav's EKF and UKF on BROAD's real IMU trials in BROAD's metrics, beside VQF 6D and 9D
(the field's baseline, PyPI ``vqf``) on the same trials in the same run; the sun vectors are
synthesized from the optical truth (:func:`sun_observations_from_truth`).

Run: ``python sims/broad.py [--broad-dir DIR] [--workers 2]`` prints the table of
docs/benchmarks.md (the directory defaults to ``$POLNAV_BROAD_DIR``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

if __package__ in (None, ""):  # run as ``python sims/broad.py``: the repository root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from polnav.errors import PolnavError
from polnav.pipeline import run_filter
from sims.quaternion import normalize, rotate_inverse
from polnav.geometry import direction_ned
from polnav.observations import SunObservation
from polnav.sim import sun_observations_along
from sims.broad_io import broad_dir, find_broad_trials, load_broad_trial
from sims.metrics import broad_errors, check_quats, on_grid, remove_mean_heading_offset
from sims.pool import map_jobs

__all__ = ["DEFAULT_SUN_NED", "VQF_6D_HEADING_NOTE", "broad_rows", "evaluate_broad", "sun_observations_from_truth"]

#: How the VQF 6D heading is scored, printed with its figures.
VQF_6D_HEADING_NOTE = ("6D heading is unobservable (arbitrary offset); BROAD's own evaluation code scores 9D "
                       "only, so 6D total/heading are after removing the mean heading offset over the "
                       "movement phase; 6D inclination is offset-free")


#: The sun of the BROAD runs: elevation 40 deg, azimuth 120 deg in the trial's NED.
DEFAULT_SUN_NED = direction_ned(np.deg2rad(90.0 - 40.0), np.deg2rad(120.0))


def sun_observations_from_truth(t: ArrayLike, q_nb: ArrayLike, sun_ned: ArrayLike | None = None, *,
                                rate_hz: float = 10.0, sigma_deg: float = 0.2, seed: int | Sequence[int] = 0,
                                half_fov_deg: float | None = None, latency_s: float = 0.0) -> list[SunObservation]:
    """Sun-vector observations synthesized from a ground truth ``q_nb`` (FRD -> NED) sampled at
    times ``t``: one every ``1/rate_hz`` s (at the nearest truth sample), only where the truth is
    finite (and, with ``half_fov_deg``, only where the sun is within that angle of the body's up
    axis ``-z``, an up-looking camera). The true body sun vector ``R_nb^T sun_ned`` is perturbed
    by independent Gaussian angles of ``sigma_deg`` along two tangent axes, the covariance
    ``sigma^2 (I - z z^T)`` (:func:`polnav.sim.sun_observations_along`).
    ``sun_ned`` defaults to elevation 40 deg, azimuth 120 deg. ``t_arrival = t + latency_s``."""
    t = np.asarray(t, dtype=np.float64)
    q = check_quats(q_nb, "q_nb")
    if t.shape != (len(q),):
        raise PolnavError(f"t {t.shape} and q_nb {q.shape} differ in length")
    if rate_hz <= 0 or sigma_deg < 0 or latency_s < 0:
        raise PolnavError("rate_hz must be positive, sigma_deg and latency_s non-negative")
    sun = DEFAULT_SUN_NED if sun_ned is None else np.asarray(sun_ned, dtype=np.float64)
    if sun.shape != (3,) or not np.isfinite(sun).all() or np.linalg.norm(sun) == 0:
        raise PolnavError("sun_ned must be a non-zero finite 3-vector")
    sun = sun / np.linalg.norm(sun)
    times = np.arange(t[0], t[-1] + 1e-12, 1.0 / rate_hz)
    idx = np.unique(np.clip(np.searchsorted(t, times), 0, len(t) - 1))
    idx = idx[np.isfinite(q[idx]).all(axis=1)]
    s_body = rotate_inverse(normalize(q[idx]), sun)
    return list(sun_observations_along(t[idx], s_body, sun, sigma_deg, seed=seed, latency_s=latency_s,
                                       half_fov_deg=half_fov_deg))


def _broad_polnav_job(args: tuple) -> dict[str, Any]:
    path, index, kind, sun_rate_hz, sun_sigma_deg, sun_ned, seed, half_fov_deg, filter_kwargs = args
    tr = load_broad_trial(path)
    obs = sun_observations_from_truth(tr.t, tr.q_nb_truth, sun_ned, rate_hz=sun_rate_hz, sigma_deg=sun_sigma_deg,
                                      seed=(seed, index), half_fov_deg=half_fov_deg)
    t0 = time.perf_counter()
    hist = run_filter(tr.t, tr.gyro_rad_s, tr.acc_m_s2, obs, kind=kind, **(filter_kwargs or {}))
    wall = time.perf_counter() - t0
    q = on_grid(hist.t, hist.q_nb, tr.t)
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


def evaluate_broad(paths: Iterable[str | Path], kinds: Sequence[str] = ("ekf", "ukf"), *,
                   sun_rate_hz: float = 10.0, sun_sigma_deg: float = 0.2, sun_ned: ArrayLike | None = None,
                   seed: int = 0, half_fov_deg: float | None = None, filter_kwargs: dict | None = None,
                   include_vqf: bool = True, workers: int = 2) -> list[dict[str, Any]]:
    """polnav's filters and the VQF baseline on BROAD trials, in BROAD's metrics.

    For each trial file of ``paths``: the real gyro and
    accelerometer (mapped to FRD) drive each polnav filter ``kind`` (gravity updates from the
    accelerometer at ``run_filter``'s default rate, the filter's own gating), with sun
    observations synthesized from the optical truth at ``sun_rate_hz`` with ``sun_sigma_deg`` per
    tangent axis, where the truth is finite
    (:func:`sun_observations_from_truth`; the same observations for every kind). ``sun_ned``
    defaults to elevation 40 deg, azimuth 120 deg in the trial's NED (see :mod:`sims.broad_io`:
    BROAD's world x axis is "north"). The filters start with ``q_nb0=None`` (their own TRIAD
    from the first sun vector and gravity). Baseline: VQF 6D and 9D, online, default parameters,
    on the raw BROAD-frame data against ``opt_quat`` (see :data:`VQF_6D_HEADING_NOTE`).

    Returns one dict per (trial, method): ``trial``, ``method``, ``total_rmse_deg``,
    ``heading_rmse_deg``, ``inclination_rmse_deg``, ``wall_s`` and extras (polnav: ``n_sun``, and
    ``sun_rejected``, ``realignments`` from the filter's ``health``; VQF 6D:
    ``heading_offset_deg``), followed by one ``trial="mean"`` dict per method (the mean over the trials, as BROAD averages trials).
    The polnav runs go to ``workers`` processes.
    """
    ps = [Path(p) for p in paths]
    if not ps:
        raise PolnavError("no BROAD trial files given")
    sun = None if sun_ned is None else np.asarray(sun_ned, dtype=np.float64)
    rows: list[dict[str, Any]] = []
    if include_vqf:
        for p in ps:
            rows.extend(_broad_vqf(p))
    jobs = [(p, i, k, sun_rate_hz, sun_sigma_deg, sun, seed, half_fov_deg, filter_kwargs)
            for i, p in enumerate(ps) for k in kinds]
    if jobs:
        rows.extend(map_jobs(_broad_polnav_job, jobs, workers, "BROAD"))
    order = {p.stem: i for i, p in enumerate(ps)}
    rows.sort(key=lambda r: (order.get(r["trial"], 0), r["method"]))
    metrics = ("total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg")
    for method in dict.fromkeys(r["method"] for r in rows):
        sel = [r for r in rows if r["method"] == method]
        rows.append({"trial": "mean", "method": method, "n_trials": len(sel),
                     **{m: float(np.mean([r[m] for r in sel])) for m in metrics}})
    return rows



def _fmt(r: dict[str, Any]) -> str:
    return f"{r['total_rmse_deg']:.2f} / {r['heading_rmse_deg']:.2f} / {r['inclination_rmse_deg']:.2f} deg"


def broad_rows(directory: str | Path | None = None, workers: int = 2) -> Iterable[tuple[str, str]]:
    """:func:`evaluate_broad` on the trials of ``directory`` (:func:`~sims.broad_io.broad_dir`)
    as ``(label, value)`` rows: total / heading / inclination RMSE per trial and method, and
    the means. VQF's rows are skipped, with a row saying so, when ``vqf`` is not installed."""
    import importlib.util

    paths = find_broad_trials(directory)
    if not paths:
        raise PolnavError(f"no BROAD trials (*.mat) in {broad_dir(directory)}")
    has_vqf = importlib.util.find_spec("vqf") is not None
    if not has_vqf:
        yield ("filter BROAD vqf baseline", "skipped: vqf not installed (pip install vqf)")
    for r in evaluate_broad(paths, workers=workers, include_vqf=has_vqf):
        yield (f"filter BROAD {r['trial']}, {r['method']}: total/heading/incl RMSE", _fmt(r))
    if has_vqf:
        yield ("filter BROAD vqf 6D heading", VQF_6D_HEADING_NOTE)


def main(argv: list[str] | None = None) -> int:
    from polnav.bench import report

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--broad-dir", help="directory of the BROAD trials (default: $POLNAV_BROAD_DIR)")
    ap.add_argument("--workers", type=int, default=2, help="processes for the polnav runs (default 2)")
    args = ap.parse_args(argv)
    try:
        report("sims/broad.py", broad_rows(args.broad_dir, args.workers))
    except PolnavError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
