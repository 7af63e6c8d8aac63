"""One simulated UAV flight for the attitude filter: its summary, IMU and observation figures,
and (with matplotlib) a PNG of the attitude truth and the gyro in logs/sims/.

Run: python sims/filter_flight.py [--duration 60] [--rate 400] [--seed 0] [--imu icm-42688-p|bmi088]
                                  [--camera-rate 10] [--rendered N]
(``--rendered N`` also renders the first N camera frames at 306x256 through the compass.)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from polnav.imu import IMU_DATASHEETS, imu_datasheet
from polnav.sim import (
    heading_observations,
    rendered_observations,
    simulate_flight,
    sun_observations,
)

OUT_DIR = Path(__file__).resolve().parent.parent / "logs" / "sims"


def plot(flight, path: Path) -> bool:
    """Attitude truth (roll, pitch, yaw) and the gyro (truth and measured); False without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    t = flight.t
    for name, a in (("roll", flight.roll), ("pitch", flight.pitch), ("yaw (unwrapped)", flight.yaw)):
        ax[0].plot(t, np.rad2deg(a), label=name)
    ax[0].set_ylabel("attitude, deg")
    ax[0].legend(loc="upper left", fontsize=8)
    for i, axis in enumerate("xyz"):
        ax[1].plot(t, np.rad2deg(flight.gyro_meas[:, i]), lw=0.3, alpha=0.4, color=f"C{i}")
        ax[1].plot(t, np.rad2deg(flight.omega_body[:, i]), lw=1.0, color=f"C{i}", label=f"omega_{axis} truth")
    ax[1].set_ylabel("body rate, deg/s")
    ax[1].legend(loc="upper left", fontsize=8)
    for i, axis in enumerate("xyz"):
        ax[2].plot(t, flight.acc_meas[:, i], lw=0.3, alpha=0.4, color=f"C{i}")
        ax[2].plot(t, flight.f_body[:, i], lw=1.0, color=f"C{i}", label=f"f_{axis} truth")
    ax[2].set_ylabel("specific force, m/s^2")
    ax[2].set_xlabel("t, s")
    ax[2].legend(loc="upper left", fontsize=8)
    fig.suptitle(f"simulated flight, seed {flight.seed}, {flight.imu.name} at {flight.imu_rate_hz:g} Hz "
                 "(thin: measured, thick: truth)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=400.0, help="IMU rate, Hz")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--imu", choices=sorted(IMU_DATASHEETS), default="icm-42688-p")
    ap.add_argument("--camera-rate", type=float, default=10.0, help="camera rate, Hz")
    ap.add_argument("--rendered", type=int, default=0, help="render this many frames through the compass")
    args = ap.parse_args()

    t0 = time.perf_counter()
    flight = simulate_flight(args.duration, args.rate, args.seed, imu=imu_datasheet(args.imu))
    t_sim = time.perf_counter() - t0
    summary = flight.summary()
    print(f"flight: {summary['duration_s']:.1f} s, {summary['samples']} IMU samples at {summary['imu_rate_hz']:g} Hz "
          f"(generated in {t_sim * 1e3:.0f} ms), {summary['speed_m_s']:g} m/s")
    print(f"  max bank {summary['max_bank_deg']:.1f} deg, max pitch {summary['max_pitch_deg']:.1f} deg, "
          f"max rate {summary['max_rate_deg_s']:.1f} deg/s (roll {summary['max_roll_rate_deg_s']:.1f}), "
          f"max load {summary['max_specific_force_g']:.2f} g")
    print(f"  heading change {summary['heading_change_deg']:+.0f} deg, climb {summary['climb_m']:+.0f} m, "
          f"vibration {summary['vibration_rms_m_s2']:.2f} m/s^2 RMS per axis")
    for s in summary["segments"]:
        print(f"    {s}")
    imu = flight.imu
    print(f"IMU {imu.summary()}")
    print(f"  per sample: gyro {np.rad2deg(imu.gyro_sigma(flight.imu_rate_hz)):.4f} deg/s, "
          f"accel {imu.accel_sigma(flight.imu_rate_hz):.4f} m/s^2; turn-on gyro bias drawn "
          f"{np.rad2deg(flight.gyro_bias_true[0]).round(3).tolist()} deg/s")
    print(f"  source: {imu.source}")

    sun = sun_observations(flight, args.camera_rate, seed=args.seed, outlier_fraction=0.02, latency_s=0.05)
    _, elev = flight.sun_ned_at([0.0])
    print(f"sun observations (fast path): {len(sun)} at {args.camera_rate:g} Hz, sigma 0.1 deg, "
          f"{int(sun.outlier.sum())} outliers, latency 50 ms; sun elevation {np.rad2deg(elev[0]):.1f} deg; "
          f"inlier error RMS {np.rad2deg(np.sqrt(np.mean(sun.error_rad[~sun.outlier] ** 2))):.3f} deg")
    head = heading_observations(flight, args.camera_rate, seed=args.seed)
    print(f"heading observations: {len(head)}, sigma {np.rad2deg(np.sqrt(head[0].cov[0, 0])):.3f} deg")

    record = {"summary": summary, "imu": imu.name, "imu_source": imu.source, "sun_observations": len(sun),
              "sun_outliers": int(sun.outlier.sum())}
    if args.rendered > 0:
        from polnav.camera.camera import Camera
        from polnav.camera.presets import default_fisheye_spec

        cam = Camera(default_fisheye_spec(306, 256))
        t0 = time.perf_counter()
        ren = rendered_observations(flight, cam, args.camera_rate, seed=args.seed, max_frames=args.rendered)
        per = (time.perf_counter() - t0) / max(ren.frames, 1)
        sig = np.array([np.sqrt(np.trace(o.cov) / 2) for o in ren])
        ratio = ren.error_rad / sig if len(ren) else np.array([np.nan])
        print(f"rendered (306x256 fisheye, Rayleigh sky, sensor noise): {len(ren)} fixes of {ren.frames} frames "
              f"({ren.skipped} skipped {ren.reasons}), {per:.3f} s/frame, median error "
              f"{np.rad2deg(np.median(ren.error_rad)) if len(ren) else float('nan'):.4f} deg, "
              f"error/sigma median {np.median(ratio):.2f} (Rayleigh ideal 1.18), max {ratio.max():.2f}")
        record["rendered"] = {"fixes": len(ren), "frames": ren.frames, "skipped": ren.skipped, "s_per_frame": per}

    OUT_DIR.mkdir(parents=True, exist_ok=True)
    stem = f"filter_flight_seed{args.seed}"
    (OUT_DIR / f"{stem}.json").write_text(json.dumps(record, indent=1) + "\n")
    if plot(flight, OUT_DIR / f"{stem}.png"):
        print(f"wrote {OUT_DIR / (stem + '.png')} and {stem}.json")
    else:
        print(f"wrote {OUT_DIR / (stem + '.json')} (no matplotlib: no figure)")


if __name__ == "__main__":
    main()
