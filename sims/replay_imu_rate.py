"""How thin an IMU log the replay can propagate on: a simulated flight (coordinated turns banked
to 45 deg) sampled at several IMU rates, replayed on the model path, scored against the
truth (the log's attitude). The replay refuses logs under polnav.replay.MIN_IMU_RATE_HZ; this prints the
figures behind that threshold.

    python sims/replay_imu_rate.py [--duration 120] [--seeds 3]
"""

from __future__ import annotations

import argparse
from unittest.mock import patch

import numpy as np

from polnav.replay import ReplayOptions, context, replay_log
from polnav.sim import simulate_flight
from polnav.sim.log import flight_log

RATES_HZ = (5.0, 10.0, 20.0, 50.0, 100.0, 400.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=120.0, help="flight length, s (default 120)")
    ap.add_argument("--seeds", type=int, default=3, help="flights per rate (default 3)")
    ap.add_argument("--camera-rate", type=float, default=1.0, help="exposures per second (default 1)")
    ap.add_argument("--roll-rate", type=float, default=60.0, help="the flights' largest roll rate, deg/s (default 60)")
    a = ap.parse_args()
    opts = ReplayOptions(sun_sigma_deg=0.05, camera_rate_hz=a.camera_rate, show_progress=False)
    print(f"{'IMU Hz':>7} {'heading RMS':>12} {'roll RMS':>9} {'pitch RMS':>10} {'within 2 sigma':>15}  (deg, mean of "
          f"{a.seeds} flights of {a.duration:g} s, camera {a.camera_rate:g} Hz, roll rate up to {a.roll_rate:g} deg/s)", flush=True)
    for rate in RATES_HZ:
        rows = []
        for seed in range(a.seeds):
            log = flight_log(simulate_flight(a.duration, rate, seed=seed, max_roll_rate_deg_s=a.roll_rate))
            # what the threshold rests on is measured here: replay below it anyway
            with patch.object(context, "MIN_IMU_RATE_HZ", 0.0):
                r = replay_log(log, opts)
            v = r.vs_autopilot if r.valid else {}
            rows.append([v.get("heading_rms_deg", np.nan), v.get("roll_rms_deg", np.nan),
                         v.get("pitch_rms_deg", np.nan), v.get("heading_within_2sigma", np.nan)])
        m = np.nanmean(np.array(rows, dtype=float), axis=0)
        print(f"{rate:7.0f} {m[0]:12.3f} {m[1]:9.3f} {m[2]:10.3f} {100 * m[3]:14.0f}%", flush=True)


if __name__ == "__main__":
    main()
