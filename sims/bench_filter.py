"""The attitude filter's long benchmark: BROAD (polnav EKF/UKF with synthesized sun beside
VQF 6D/9D), the simulated-flight Monte Carlo with its extra cases for the EKF, the full path on
rendered frames, and the filter's speed in three rounds spread over the run (this virtual
machine's neighbours slow it for minutes at a time). Prints the rows of docs/benchmarks.md as
they come.

Run: ``python sims/bench_filter.py [--broad-dir DIR] [--flights 100] [--workers 2]``
(``--broad-dir`` defaults to ``$POLNAV_BROAD_DIR``; without either the BROAD rows say skipped).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as ``python sims/bench_filter.py``: the repository root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from polnav.bench import bench_filter_speed, report
from polnav.errors import PolnavError
from polnav.geometry import STANDARD_GRAVITY_M_S2
from polnav.imu import ICM42688P
from sims.broad import broad_rows
from sims.flights import (
    BENCH_FLIGHT_IMU_RATE_HZ,
    CALIBRATED_ACCEL_MG,
    HORIZON_SIGMA_DEG,
    START_WINDOW_S,
    evaluate_flights,
)
from sims.rendered import RENDERED_CAMERA_HZ, RENDERED_FLIGHT_DURATION_S, RENDERED_FLIGHTS, evaluate_rendered_flights

__all__ = ["bench_filter", "main"]


def _rmse_row(head: str, r: dict[str, Any]) -> tuple[str, str]:
    return (f"{head}: heading / roll / pitch RMSE",
            f"{r['heading_rmse_deg']:.3f} / {r['roll_rmse_deg']:.3f} / {r['pitch_rmse_deg']:.3f} deg")


def _flights_head(r: dict[str, Any]) -> str:
    return (f"filter flights {r['kind']} {r['case']} ({r['n_flights']} x {r['duration_s']:g} s, "
            f"{BENCH_FLIGHT_IMU_RATE_HZ:g} Hz)")


def bench_filter(repeat: int = 5, n_flights: int = 100, broad_dir: str | Path | None = None,
                 workers: int = 2) -> Iterator[tuple[str, str]]:
    """The filter's evaluation as ``(label, value)`` rows: BROAD (polnav EKF/UKF with synthesized sun
    vs VQF 6D/9D; total / heading / inclination RMSE per trial and the mean), the simulated-flight
    Monte Carlo (``n_flights`` flights,
    :data:`~sims.flights.BENCH_FLIGHT_DURATION_S` at :data:`~sims.flights.BENCH_FLIGHT_IMU_RATE_HZ` each; its extra cases
    for the EKF alone) and the filter speed (:func:`polnav.bench.bench_filter_speed` in three rounds spread
    over the run, the best of them reported with the steps of each). BROAD rows are skipped,
    with a row saying so, when the data is absent."""
    speed_rounds = [bench_filter_speed(repeat=max(7, repeat))]
    try:
        yield from broad_rows(broad_dir, workers)
    except PolnavError as e:
        yield "filter BROAD", f"skipped: {e}"
    # the camera's observations with a clear sky: the sun vector and the horizon's roll/pitch,
    # each at the compass' reported sigma
    for r in evaluate_flights(n_flights, workers=workers, horizon_sigma_deg=HORIZON_SIGMA_DEG):
        head = _flights_head(r)
        yield _rmse_row(head, r)
        yield (f"{head}: NEES mean (3 ideal) / median (2.37), in 95 % band, ANEES in band",
               (f"{r['nees_mean']:.2f} / {r['nees_median']:.2f}, {100 * r['nees_in_95']:.0f} %, "
               f"{100 * r['anees_in_95']:.0f} %"))
        yield f"{head}: diverged (final error > 10 deg)", f"{r['diverged']}"
        yield (f"{head}: rejected observations",
               (f"{r['n_rejected']} rejected of {r['n_obs']}: {r['n_rejected_corrupted']} of the "
               f"{r['n_corrupted']} corrupted ({r['n_accepted_corrupted']} accepted), "
               f"{r['n_rejected_clean']} clean; {r['realignments']} realignments"))
        if "heading_rmse_ratio_vs_no_latency" in r:
            yield (f"{head}: RMSE ratio vs no latency: heading, total (pooled); total (median per flight)",
                   (f"{r['heading_rmse_ratio_vs_no_latency']:.3f}, {r['total_rmse_ratio_vs_no_latency']:.3f}; "
                   f"{r['total_rmse_ratio_vs_no_latency_median']:.3f}"))
            yield (f"{head}: heading RMSE and its ratio vs no latency over the start (t < {START_WINDOW_S:g} s)",
                   f"{r['heading_start_rmse_deg']:.3f} deg, {r['heading_start_rmse_ratio_vs_no_latency']:.3f}")
    speed_rounds.append(bench_filter_speed(repeat=max(7, repeat)))
    # the same flights again: with the filter's defaults (not configured for the IMU); with no
    # horizon in view (the sun alone beside the accelerometer), also after an accelerometer
    # calibration and with the airspeed for the centripetal compensation of gravity
    imu = replace(ICM42688P, accel_turn_on_bias_m_s2=CALIBRATED_ACCEL_MG * 1e-3 * STANDARD_GRAVITY_M_S2)
    extra = (("clear, AttitudeFilter() defaults", {"filter_kwargs": {"imu": None},
                                                   "horizon_sigma_deg": HORIZON_SIGMA_DEG}),
             (f"clear, the horizon {HORIZON_SIGMA_DEG:g} deg off over 10 s (a skyline's error)",
              {"horizon_sigma_deg": HORIZON_SIGMA_DEG, "horizon_terrain_deg": HORIZON_SIGMA_DEG}),
             ("sun only (no horizon in view)", {}),
             (f"sun only, accelerometer offset {CALIBRATED_ACCEL_MG:g} mg", {"flight_kwargs": {"imu": imu}}),
             ("sun only, airspeed-compensated gravity (gravity_mode=block)",
              {"airspeed": True, "filter_kwargs": {"gravity_mode": "block"}}))
    for case, kw in extra:  # the EKF alone (the UKF agrees with it to 0.001 deg in every case)
        for r in evaluate_flights(n_flights, ("ekf",), workers=workers, cases=((case, 0.0, 0.0),), **kw):
            head = _flights_head(r)
            yield _rmse_row(head, r)
            yield f"{head}: NEES mean / in 95 % band", f"{r['nees_mean']:.2f}, {100 * r['nees_in_95']:.0f} %"
    for r in evaluate_rendered_flights(RENDERED_FLIGHTS, workers=workers, camera_rate_hz=RENDERED_CAMERA_HZ):
        head = (f"filter full path {r['kind']} ({r['n_flights']} x {RENDERED_FLIGHT_DURATION_S:g} s, rendered 612x512 "
                f"frames at {RENDERED_CAMERA_HZ:g} Hz through the compass, sun + horizon)")
        yield _rmse_row(head, r)
        yield (f"{head}: sun fixes, horizon fixes of frames; sun vector error median",
               f"{r['sun_fixes']}, {r['horizon_fixes']} of {r['frames']}; {r['sun_error_median_deg']:.3f} deg")
    speed_rounds.append(bench_filter_speed(repeat=max(7, repeat)))
    for rs in zip(*speed_rounds):  # per kind, its three rounds
        best = {k: min(r[k] for r in rs) for k in ("predict_us", "update_gravity_us", "update_sun_us", "step_us",
                                                   "cpu_share")}
        kind = rs[0]["kind"]
        yield (f"filter {kind}: predict / update_gravity / update_sun (best of 3 rounds)",
               f"{best['predict_us']:.0f} / {best['update_gravity_us']:.0f} / {best['update_sun_us']:.0f} us")
        yield (f"filter {kind}: predict + update_sun, alternating (a step): best; the rounds",
               f"{best['step_us']:.0f} us; " + ", ".join(f"{r['step_us']:.0f}" for r in rs))
        yield (f"filter {kind}: CPU share, 400 Hz IMU + 50 Hz gravity + 30 Hz camera",
               f"{100 * best['cpu_share']:.1f} % of one core")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--broad-dir", help="directory of the BROAD trials (default: $POLNAV_BROAD_DIR)")
    ap.add_argument("--flights", type=int, default=int(os.environ.get("POLNAV_BENCH_FLIGHTS", "100")),
                    help="simulated flights per case (default 100, or $POLNAV_BENCH_FLIGHTS)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs of the speed rounds (at least 7)")
    args = ap.parse_args(argv)
    report("sims/bench_filter.py", bench_filter(args.repeat, args.flights, args.broad_dir, args.workers))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
