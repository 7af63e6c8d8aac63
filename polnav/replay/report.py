"""A replay's files for ``--out DIR``: its tables as Parquet and a PNG report.

Tables (one row per recorded filter step, innovation or magnetometer heading), each column with
``unit`` and ``description`` in its Parquet field metadata and the file with the replay's
:meth:`~polnav.replay.result.ReplayResult.record` (JSON) under ``polnav.record``:

- ``<stem>_states.parquet``: ``t_s``; polnav's ``q_nb_w`` .. ``q_nb_z``, ``roll_deg``,
  ``pitch_deg``, ``yaw_deg``, ``roll_sigma_deg`` .. ``yaw_sigma_deg``, ``gyro_bias_x_rad_s`` ..
  ``gyro_bias_z_rad_s``; the autopilot's ``autopilot_q_nb_w`` .. ``autopilot_q_nb_z``,
  ``autopilot_roll_deg`` .. ``autopilot_yaw_deg``; ``roll_diff_deg`` .. ``yaw_diff_deg``
  (polnav minus autopilot); ``turning``, ``scored``; and the upper triangle of the 6x6
  covariance ``P`` of ``[dtheta, dbias]``, row-major (MAVLink's 21-float order), as ``P_00``,
  ``P_01`` .. ``P_55``;
- ``<stem>_innovations.parquet``: ``t_s``, ``kind``, ``innov_0`` .. ``innov_2``,
  ``innov_var_0`` .. ``innov_var_2``, ``test_ratio``, ``accepted``;
- ``<stem>_mag.parquet`` (when the log has a magnetometer heading): ``t_s``, ``heading_deg``.

``<stem>`` is the log's file name with its dots as underscores (``sample.ulg`` ->
``sample_ulg``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, MaxNLocator
from numpy.typing import NDArray

from polnav.replay.result import ReplayResult, ReplaySeries

__all__ = ["file_stem", "write_report_png", "write_tables"]

_AXES = ("roll", "pitch", "yaw")
_XYZ = ("x", "y", "z")
_WXYZ = ("w", "x", "y", "z")

#: one column: name, values, unit, description
_Column = tuple[str, NDArray, str, str]


def file_stem(log: str | Path) -> str:
    """The stem of a log's output files: its file name with dots as underscores."""
    return Path(log).name.replace(".", "_")


def write_tables(result: ReplayResult, out_dir: str | Path) -> list[Path]:
    """Write the states, innovations and (when present) magnetometer tables of a replay into
    ``out_dir`` as Parquet (zstd); return their paths, none for a refused replay."""
    if not result.valid or result.series is None:
        return []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = file_stem(result.log)
    tables = {"states": _state_columns(result.series)}
    if result.innovations is not None:
        tables["innovations"] = _innovation_columns(result.innovations)
    if result.mag_heading is not None:
        m = result.mag_heading
        tables["mag"] = [("t_s", m["t"], "s", "time on the log's boot clock"),
                         ("heading_deg", m["heading_deg"], "deg",
                          "magnetometer heading, tilt-compensated, true (declination applied), from north toward east")]
    record = json.dumps(result.record())
    paths = []
    for name, cols in tables.items():
        p = out / f"{stem}_{name}.parquet"
        pq.write_table(_table(cols, {"polnav.table": name, "polnav.record": record}), p, compression="zstd")
        paths.append(p)
    return paths


def _table(cols: list[_Column], metadata: dict[str, str]) -> pa.Table:
    arrays = [pa.array(np.ascontiguousarray(v)) for _, v, _, _ in cols]
    fields = [pa.field(name, a.type, metadata={"unit": unit, "description": doc})
              for (name, _, unit, doc), a in zip(cols, arrays)]
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=metadata))


def _state_columns(s: ReplaySeries) -> list[_Column]:
    quat = "attitude quaternion q_nb, scalar-first, body FRD to NED"
    cols: list[_Column] = [("t_s", s.t, "s", "time on the log's boot clock")]
    cols += [(f"q_nb_{c}", s.q_nb[:, i], "1", f"polnav {quat}") for i, c in enumerate(_WXYZ)]
    cols += [(f"{a}_deg", s.euler_deg[:, i], "deg", f"polnav {a} (ZYX Euler; yaw from north toward east)")
             for i, a in enumerate(_AXES)]
    cols += [(f"{a}_sigma_deg", s.sigma_deg[:, i], "deg", f"polnav 1-sigma of {a}") for i, a in enumerate(_AXES)]
    cols += [(f"gyro_bias_{c}_rad_s", s.gyro_bias_rad_s[:, i], "rad/s", f"polnav gyro bias, body {c}")
             for i, c in enumerate(_XYZ)]
    cols += [(f"autopilot_q_nb_{c}", s.autopilot_q_nb[:, i], "1", f"autopilot {quat} (slerp to t; NaN outside the log)")
             for i, c in enumerate(_WXYZ)]
    cols += [(f"autopilot_{a}_deg", s.autopilot_euler_deg[:, i], "deg", f"autopilot {a} (ZYX Euler)")
             for i, a in enumerate(_AXES)]
    cols += [(f"{a}_diff_deg", s.diff_deg[:, i], "deg", f"polnav minus autopilot {a}, wrapped to (-180, 180]")
             for i, a in enumerate(_AXES)]
    cols += [("turning", s.turning, "", "the autopilot's yaw rate above the turn threshold"),
             ("scored", s.scored, "", "a row the statistics use (after the filter's start and settling)")]
    doc = "covariance of [dtheta (body attitude error, rad), gyro bias (rad/s)], row {}, column {}"
    units = ("rad^2", "rad^2/s", "rad^2/s^2")
    cols += [(f"P_{i}{j}", s.P[:, i, j], units[(i >= 3) + (j >= 3)], doc.format(i, j))
             for i in range(6) for j in range(i, 6)]
    return cols


def _innovation_columns(inn: dict[str, NDArray]) -> list[_Column]:
    space = "residual in the model's measurement space (tangent-plane rotation for vectors), NaN-padded"
    cols: list[_Column] = [("t_s", inn["t"], "s", "measurement time on the log's boot clock"),
                           ("kind", np.asarray(inn["kind"], dtype=str), "", "observation kind (sun, gravity, mag, ...)")]
    cols += [(f"innov_{k}", inn["innov"][:, k], "rad", f"{space}, component {k}") for k in range(3)]
    cols += [(f"innov_var_{k}", inn["innov_var"][:, k], "rad^2", f"diagonal {k} of the innovation covariance S")
             for k in range(3)]
    cols += [("test_ratio", inn["test_ratio"], "1", "NIS over the gate threshold (accepted when <= 1)"),
             ("accepted", np.asarray(inn["accepted"], dtype=bool), "", "the update was fused")]
    return cols


# -- the PNG ----------------------------------------------------------------------------------

_POLNAV, _AUTOPILOT, _MAG = "#1f77b4", "#222222", "#2ca02c"
_AXIS_COLOURS = ("#d62728", "#9467bd", "#1f77b4")
_KIND_COLOURS = {"sun": "#ff7f0e", "heading": "#1f77b4", "roll_pitch": "#9467bd", "gravity": "#7f7f7f",
                 "mag": "#2ca02c"}


def write_report_png(result: ReplayResult, path: str | Path) -> Path | None:
    """Draw a replay as a 1600x1200 PNG at ``path`` (None, and no file, for a refused replay):
    heading, roll and pitch of polnav (+-2 sigma) beside the autopilot (and the magnetometer
    heading), their differences with polnav's +-2 sigma, and the innovations' test ratios
    against the gate; turns and the unscored start shaded."""
    if not result.valid or result.series is None:
        return None
    s = result.series
    fig = Figure(figsize=(16, 12), dpi=100)
    axes = fig.subplots(5, 1, sharex=True, height_ratios=(1.4, 1, 1, 1.2, 1.2))
    fig.subplots_adjust(left=0.06, right=0.83, top=0.92, bottom=0.05, hspace=0.1)  # fixed: the legends fit at right
    _heading_panel(axes[0], s, result.mag_heading)
    for ax, i in zip(axes[1:3], (0, 1)):
        _angle_panel(ax, s, i)
    _diff_panel(axes[3], s)
    _innovation_panel(axes[4], result.innovations)
    for k, ax in enumerate(axes):
        _shade(ax, s, label=k == 0)
        ax.grid(alpha=0.3)
        ax.margins(x=0)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=10, framealpha=0.9, markerscale=2)
    axes[-1].set_xlabel("time on the log's boot clock (s)", fontsize=11)
    fig.suptitle(_title(result), fontsize=13)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=100)
    return p


def _title(r: ReplayResult) -> str:
    head = f"{Path(r.log).name}  |  {r.vehicle or 'vehicle unknown'}  |  {r.format or 'format unknown'}"
    if r.duration_s is not None:
        head += f"  |  {r.duration_s:.0f} s"
    obs = f"observations ({r.observation_mode or 'none'}): {r.observations}, {r.accepted} accepted, {r.rejected} rejected"
    rms = [f"{_figure_name(k)} {v:.2f}{' deg' if k.endswith('_deg') else ''}" for k, v in r.vs_autopilot.items()
           if "rms" in k and isinstance(v, (int, float)) and np.isfinite(v)]
    return "\n".join([head, obs] + (["vs autopilot: " + ",  ".join(rms)] if rms else []))


def _figure_name(key: str) -> str:
    """``heading_rms_deg`` -> ``heading RMS``."""
    return key.removesuffix("_deg").replace("_", " ").replace("rms", "RMS")


def _band(ax: Axes, t: NDArray, y: NDArray, sigma: NDArray, colour: str, label: str | None) -> None:
    ax.fill_between(t, y - 2 * sigma, y + 2 * sigma, color=colour, alpha=0.2, lw=0, label=label)


def _heading_panel(ax: Axes, s: ReplaySeries, mag: dict[str, NDArray] | None) -> None:
    """Heading unwrapped along polnav's track (no jump at north), labelled modulo 360; the
    autopilot and the magnetometer drawn on the same turn as polnav."""
    yaw = np.unwrap(s.euler_deg[:, 2], period=360.0)
    _band(ax, s.t, yaw, s.sigma_deg[:, 2], _POLNAV, "polnav +-2 sigma")
    ax.plot(s.t, yaw, color=_POLNAV, lw=1.6, label="polnav")
    ap = yaw - s.diff_deg[:, 2]
    ax.plot(s.t, ap, color=_AUTOPILOT, lw=1.1, ls="--", label="autopilot")
    m = np.array([])
    if mag is not None and s.t.size:
        near = np.interp(mag["t"], s.t, yaw)
        m = near + _wrap180(mag["heading_deg"] - near)
        ax.plot(mag["t"], m, ".", color=_MAG, ms=3, label="magnetometer")
    _fit(ax, yaw, ap, m, pad=5.0)
    ax.yaxis.set_major_locator(MaxNLocator(nbins=7, steps=[1, 2, 3, 5, 9, 10]))
    ax.yaxis.set_major_formatter(FuncFormatter(_compass))
    ax.set_ylabel("heading (deg)", fontsize=11)


def _compass(v: float, _pos: int) -> str:
    """A heading tick modulo 360, with its cardinal point on the quarters (``90 E``)."""
    h = round(v % 360.0, 1) % 360.0
    return f"{h:g} {'NESW'[int(h) // 90]}" if h % 90 == 0 else f"{h:g}"


def _wrap180(a: NDArray) -> NDArray:
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def _fit(ax: Axes, *lines: NDArray, pad: float) -> None:
    """The y range of ``lines`` and a margin: the lines set the scale, a wide early band is clipped."""
    y = np.concatenate([np.ravel(v) for v in lines])
    y = y[np.isfinite(y)]
    if y.size:
        lo, hi = y.min(), y.max()
        margin = 0.1 * (hi - lo) + pad
        ax.set_ylim(lo - margin, hi + margin)


def _angle_panel(ax: Axes, s: ReplaySeries, i: int) -> None:
    y, ap = s.euler_deg[:, i], s.autopilot_euler_deg[:, i]
    _band(ax, s.t, y, s.sigma_deg[:, i], _POLNAV, "polnav +-2 sigma")
    ax.plot(s.t, y, color=_POLNAV, lw=1.4, label="polnav")
    ax.plot(s.t, ap, color=_AUTOPILOT, lw=1.0, ls="--", label="autopilot")
    _fit(ax, y, ap, pad=1.0)
    ax.set_ylabel(f"{_AXES[i]} (deg)", fontsize=11)


def _diff_panel(ax: Axes, s: ReplaySeries) -> None:
    for i in (2, 0, 1):  # heading first: roll and pitch, usually smaller, on top
        c, name = _AXIS_COLOURS[i], ("roll", "pitch", "heading")[i]
        ax.fill_between(s.t, -2 * s.sigma_deg[:, i], 2 * s.sigma_deg[:, i], color=c, alpha=0.1, lw=0)
        ax.plot(s.t, s.diff_deg[:, i], color=c, lw=1.1, label=name)
    ax.fill_between([], [], [], color="#7f7f7f", alpha=0.25, lw=0, label="polnav +-2 sigma")
    ax.axhline(0, color="k", lw=0.6)
    scored = s.diff_deg[s.scored]
    if np.isfinite(scored).any():  # scaled to the scored rows: the settling transient may leave the panel
        lim = 1.3 * max(np.nanpercentile(np.abs(scored), 99.5), 2 * np.nanmedian(s.sigma_deg[s.scored]))
        ax.set_ylim(-max(lim, 0.5), max(lim, 0.5))
    ax.set_ylabel("polnav - autopilot (deg)", fontsize=11)


def _innovation_panel(ax: Axes, inn: dict[str, NDArray] | None) -> None:
    ax.axhline(1.0, color="k", lw=1.0, ls="--", label="gate (1)")
    ax.set_yscale("log")
    ax.set_ylabel("test ratio", fontsize=11)
    if inn is None or len(inn["t"]) == 0:
        ax.text(0.5, 0.5, "no innovations", transform=ax.transAxes, ha="center", va="center", fontsize=12)
        return
    kind, ok = np.asarray(inn["kind"], dtype=str), np.asarray(inn["accepted"], dtype=bool)
    ratio = np.clip(inn["test_ratio"], 1e-3, None)
    for k in np.unique(kind):
        m = kind == k
        c = _KIND_COLOURS.get(str(k), "#8c564b")
        ax.plot(inn["t"][m & ok], ratio[m & ok], ".", color=c, ms=3,
                label=f"{k}: {m.sum()}, {(m & ~ok).sum()} rejected")
        ax.plot(inn["t"][m & ~ok], ratio[m & ~ok], "x", color=c, ms=6, mew=1.5)
    ax.plot([], [], "x", color="k", ms=4, mew=1.5, label="rejected")


def _shade(ax: Axes, s: ReplaySeries, label: bool) -> None:
    """Turns (olive) and the rows before scoring (grey) as full-height bands."""
    x = ax.get_xaxis_transform()
    ax.fill_between(s.t, 0, 1, where=s.turning, transform=x, color="#bcbd22", alpha=0.15, lw=0,
                    label="turning" if label else None)
    ax.fill_between(s.t, 0, 1, where=~s.scored, transform=x, color="#7f7f7f", alpha=0.12, lw=0,
                    label="not scored" if label else None)
