"""The replay's results as a person reads them on a terminal: a short table per log and one
line per log for a folder of them."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from polnav.replay.result import ReplayResult

__all__ = ["result_table", "summary_table"]


def _f(x: float | None, fmt: str = ".2f") -> str:
    return "-" if x is None else format(x, fmt)


def result_table(r: ReplayResult) -> str:
    """One log: what it is, what was observed, and polnav beside the autopilot."""
    head = f"{r.log}  [{r.format or 'unreadable'}]  {r.vehicle or ''}".rstrip()
    if not r.valid:
        return f"{head}\n  refused: {r.reason}"
    v = r.vs_autopilot
    lines = [
        head,
        f"  duration {r.duration_s:.1f} s   IMU {r.imu} {r.imu_rate_hz:.1f} Hz ({r.imu_samples} samples)   "
        f"time/place: {r.time_source}",
        f"  camera: {r.observation_mode} at {_f(r.camera_rate_hz, '.3g')} Hz   observations {r.observations}: "
        f"{r.accepted} accepted, {r.rejected} rejected   filter {r.filter.get('kind')} "
        f"(started from {r.filter.get('init_source')}, {r.filter.get('realignments', 0)} realignments)",
        f"  vs autopilot over {_f(v.get('scored_s'), '.1f')} s   {'':>9}{'RMS':>8}{'max':>8}{'in turns':>10}",
    ]
    for name in ("heading", "roll", "pitch"):
        lines.append(f"  {'':31}{name:>9}{_f(v.get(f'{name}_rms_deg')):>8}{_f(v.get(f'{name}_max_deg')):>8}"
                     f"{_f(v.get(f'{name}_rms_turns_deg')):>10}  deg")
    lines.append(f"  polnav heading sigma (median) {_f(v.get('heading_sigma_deg'), '.3f')} deg; "
                 f"within 2 sigma {_f(None if v.get('heading_within_2sigma') is None else 100 * v['heading_within_2sigma'], '.0f')} %; "
                 f"turning {_f(None if v.get('turn_fraction') is None else 100 * v['turn_fraction'], '.0f')} % of the time")
    m = r.magnetometer
    if m:
        if "unavailable" in m:
            lines.append(f"  magnetometer {m['source']}: no heading ({m['unavailable']})")
        else:
            lines.append(f"  magnetometer {m['source']} (declination {m['declination_deg']:+.2f} deg): heading vs "
                         f"autopilot RMS {_f(m['vs_autopilot_rms_deg'])} deg (median {_f(m['vs_autopilot_median_deg'], '+.2f')}), "
                         f"vs polnav RMS {_f(m.get('vs_polnav_rms_deg'))} deg")
    lines.append(f"  {_f(r.wall_s)} s wall, {_f(r.realtime_factor, '.3g')}x real time")
    return "\n".join(lines)


def summary_table(results: Sequence[ReplayResult]) -> str:
    """Every log on one line: format, duration, IMU rate, observations, the RMS to the autopilot."""
    rows = [f"{'log':<28}{'format':<10}{'dur s':>8}{'IMU Hz':>8}{'obs':>6}{'acc':>6}"
            f"{'hdg':>7}{'roll':>7}{'pitch':>7}  (RMS deg vs autopilot)"]
    for r in results:
        name = Path(r.log).name[:27]
        if not r.valid:
            rows.append(f"{name:<28}{r.format or '-':<10}refused: {r.reason}")
            continue
        v = r.vs_autopilot
        rows.append(f"{name:<28}{r.format:<10}{r.duration_s:>8.1f}{r.imu_rate_hz:>8.1f}{r.observations:>6}"
                    f"{r.accepted:>6}{_f(v.get('heading_rms_deg')):>7}{_f(v.get('roll_rms_deg')):>7}"
                    f"{_f(v.get('pitch_rms_deg')):>7}")
    return "\n".join(rows)
