"""Rerun recordings of polnav: a replay now (issue 12), the live companion later (issue 13).

:class:`RecordingWriter` is one ``rerun.RecordingStream`` (application id ``"polnav"``) writing
to an ``.rrd`` file or a spawned viewer, with its layout (:func:`replay_blueprint`) sent along.
Every method takes numpy columns (one row per time, any number of rows, one for a live sample)
and sends them with ``send_columns`` on the timeline :data:`TIMELINE`: seconds on the
autopilot's boot clock. It is not Rerun's own ``log_time``, which is the wall clock at logging
(a timestamp, and the two cannot share a name). :func:`write_replay` records a replay's result.

Entities (docs/recording.md): ``world`` is NED (x north, y east, z down); ``world/<who>/body``
the attitude ``q_nb`` (body FRD -> NED) of ``polnav`` or the ``autopilot`` with its axes;
``world/sun`` the sun in NED, ``world/polnav/body/sun`` the observed sun in polnav's body;
``images/aop_dop`` and ``images/dop`` the compass' patterns, each with its ``sun``;
``series/...`` the time series; ``events`` the log's messages and mode changes; ``record`` the
replay's JSON record.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.geometry import wrap_angle_deg
from polnav.viz import aop_dop_image

__all__ = ["APPLICATION_ID", "TIMELINE", "RecordingWriter", "attitude_and_patterns_view", "euler_views", "replay_blueprint",
           "write_replay"]

APPLICATION_ID = "polnav"
#: the time of every row: seconds on the autopilot's boot clock (a Rerun duration timeline)
TIMELINE = "boot_time"

_ANGLES = ("roll", "pitch", "yaw")
_BLUE, _LIGHT_BLUE, _ORANGE, _GREEN, _RED, _GREY = (
    0x1F77B4FF, 0x9EC5E8FF, 0xFF7F0EFF, 0x2CA02CFF, 0xD62728FF, 0x808080FF)
_COLORS = {"polnav": _BLUE, "autopilot": _ORANGE, "magnetometer": _GREEN}
#: MAVLink / syslog severity (0 emergency .. 7 debug) -> Rerun's text log level
_LEVELS = ("CRITICAL", "CRITICAL", "CRITICAL", "ERROR", "WARN", "INFO", "INFO", "DEBUG")
_SUN_LENGTH = 1.5  # the sun arrows reach past the body axes (length 1 for polnav)


@dataclass(frozen=True)
class _Pattern:
    """The part of a Stokes image :func:`polnav.viz.aop_dop_image` reads."""

    aop: NDArray
    dop: NDArray
    valid: NDArray[np.bool_]


def attitude_and_patterns_view() -> rrb.Vertical:
    """The 3D attitudes and sun over the two pattern images (the replay's and the live view's)."""
    return rrb.Vertical(
        rrb.Spatial3DView(origin="world", name="attitude and sun (NED)"),
        rrb.Horizontal(
            rrb.Spatial2DView(origin="images/aop_dop", name="AoP (hue), DoP (brightness)"),
            rrb.Spatial2DView(origin="images/dop", name="DoP"),
        ),
        row_shares=[3, 2],
    )


def euler_views() -> list[rrb.TimeSeriesView]:
    """Yaw, roll and pitch (deg), one view each."""
    return [rrb.TimeSeriesView(origin=f"series/{a}_deg", name=f"{a} (deg)") for a in ("yaw", "roll", "pitch")]


def replay_blueprint() -> rrb.Blueprint:
    """The layout: the 3D attitudes and sun with the two pattern images under them; yaw, roll
    and pitch with their sigma bands, then tabs of test ratios, innovations, polnav minus the
    autopilot and the gyro bias; the event log and the record."""
    return rrb.Blueprint(
        rrb.Horizontal(
            attitude_and_patterns_view(),
            rrb.Vertical(
                *euler_views(),
                rrb.Tabs(
                    rrb.TimeSeriesView(origin="series/test_ratio", name="test ratios (gate 1)"),
                    rrb.TimeSeriesView(origin="series/innovation", name="innovations"),
                    rrb.TimeSeriesView(origin="series/diff_deg", name="polnav - autopilot (deg)"),
                    rrb.TimeSeriesView(origin="series/gyro_bias_deg_s", name="gyro bias (deg/s)"),
                ),
            ),
            rrb.Vertical(
                rrb.TextLogView(origin="events", name="log events"),
                rrb.TextDocumentView(origin="record", name="record"),
            ),
            column_shares=[2, 3, 1.2],
        ),
        rrb.TimePanel(timeline=TIMELINE),
    )


def _record_blueprint() -> rrb.Blueprint:
    """The layout of a refused replay: its record alone."""
    return rrb.Blueprint(rrb.TextDocumentView(origin="record", name="record"))


class RecordingWriter:
    """One Rerun recording, to ``target``: a path ending in ``.rrd`` (its folder is made) or
    ``"spawn"`` (a viewer). ``name`` is the recording's name in the viewer; ``blueprint`` its
    layout (:func:`replay_blueprint` by default). Use it as a context manager, or call
    :meth:`close` (which finishes the file). An unwritable path is a :class:`PolnavError`.

    Times ``t_s`` are seconds on the boot clock, ``(n,)``; the other columns have ``n`` rows."""

    def __init__(self, target: str | Path, *, name: str | None = None,
                 blueprint: rrb.Blueprint | None = None) -> None:
        path = None if str(target) == "spawn" else _writable(Path(target))
        self._rec = rr.RecordingStream(APPLICATION_ID)
        self._styled: set[str] = set()
        layout = replay_blueprint() if blueprint is None else blueprint
        if path is None:
            self._rec.spawn(default_blueprint=layout)
        else:
            self._rec.save(path, default_blueprint=layout)
        if name is not None:
            self._rec.send_recording_name(name)

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Send everything and finish the file (or the connection to the viewer)."""
        self._rec.flush()
        self._rec.disconnect()

    def scalars(self, entity: str, t_s: ArrayLike, values: ArrayLike, names: Sequence[str],
                colors: Sequence[int] | None = None, *, width: float | None = None) -> None:
        """A time series at ``entity``: ``values`` ``(n,)`` or ``(n, k)``, one line per column
        named by ``names`` (``k``), coloured by ``colors`` (RGBA ints), NaN for a gap."""
        t = _times(t_s)
        if not t.size:
            return
        v = np.asarray(values, dtype=np.float64).reshape(t.size, -1)
        if v.shape[1] != len(names):
            raise ValueError(f"{entity}: {v.shape[1]} columns of values for {len(names)} names")
        self._style(entity, rr.SeriesLines(names=list(names), colors=colors,
                                           widths=None if width is None else [width] * len(names)))
        self._rec.send_columns(entity, [_index(t)], rr.Scalars.columns(scalars=v))

    def euler(self, who: str, t_s: ArrayLike, euler_deg: ArrayLike, sigma_deg: ArrayLike | None = None) -> None:
        """ZYX roll, pitch, yaw ``(n, 3)`` (degrees) of ``who`` at ``series/<angle>_deg/<who>``,
        and with ``sigma_deg`` ``(n, 3)`` the band ``value -+ sigma`` at ``.../<who>_sigma``."""
        t = _times(t_s)
        e = np.asarray(euler_deg, dtype=np.float64).reshape(t.size, 3)
        color = _COLORS.get(who, _GREY)
        for i, a in enumerate(_ANGLES):
            self.scalars(f"series/{a}_deg/{who}", t, e[:, i], [who], [color])
        if sigma_deg is not None:
            s = np.asarray(sigma_deg, dtype=np.float64).reshape(t.size, 3)
            for i, a in enumerate(_ANGLES):
                self.scalars(f"series/{a}_deg/{who}_sigma", t, np.stack([e[:, i] - s[:, i], e[:, i] + s[:, i]], 1),
                             [f"{who} -1 sigma", f"{who} +1 sigma"], [_LIGHT_BLUE] * 2, width=1.0)

    def attitude(self, who: str, t_s: ArrayLike, q_nb: ArrayLike, *, axis_length: float = 1.0) -> None:
        """The attitude ``q_nb`` ``(n, 4)`` (scalar first, body FRD -> NED) of ``who`` as the
        transform of ``world/<who>/body``, drawn as body axes of ``axis_length``; rows that are
        not finite (an attitude outside its log's span) are left out."""
        t = _times(t_s)
        q = np.asarray(q_nb, dtype=np.float64).reshape(t.size, 4)
        keep = np.isfinite(q).all(axis=1)
        if not keep.any():
            return
        entity = f"world/{who}/body"
        self._world()
        self._style(entity, rr.TransformAxes3D(axis_length))
        self._rec.send_columns(entity, [_index(t[keep])],
                               rr.Transform3D.columns(quaternion=q[keep][:, [1, 2, 3, 0]]))  # Rerun: xyzw

    def sun(self, t_s: ArrayLike, sun_ned: ArrayLike | None = None, sun_body: ArrayLike | None = None) -> None:
        """The sun's unit vector ``(n, 3)``: ``sun_ned`` at ``world/sun`` (the ephemeris) and
        ``sun_body`` (as observed, body FRD) at ``world/polnav/body/sun``, which polnav's
        attitude turns into the world: the two arrows meet when it is right."""
        t = _times(t_s)
        if not t.size:
            return
        self._world()
        for entity, v, color, label in (("world/sun", sun_ned, 0xFFD700FF, "sun (NED)"),
                                        ("world/polnav/body/sun", sun_body, _RED, "sun observed (body)")):
            if v is not None:
                self._style(entity, rr.Arrows3D.from_fields(colors=[color], labels=[label], radii=[0.02]))
                vec = np.asarray(v, dtype=np.float64).reshape(t.size, 3) * _SUN_LENGTH
                self._rec.send_columns(entity, [_index(t)], rr.Arrows3D.columns(vectors=vec))

    def patterns(self, t_s: ArrayLike, aop_rad: Sequence[NDArray], dop: Sequence[NDArray],
                 sun_uv: Sequence[NDArray | None]) -> None:
        """Polarization patterns, one per time: ``aop_rad`` and ``dop`` ``(h, w)`` (image frame,
        NaN where invalid) as ``images/aop_dop`` (:func:`polnav.viz.aop_dop_image`: hue = AoP,
        brightness = DoP) and ``images/dop`` (DoP 0..1, colour-mapped); ``sun_uv`` the estimated
        sun's pixel ``(u, v)`` in that image (None: no fix, or outside it) as a point
        ``images/*/sun``."""
        t = _times(t_s)
        if not t.size:
            return
        bgr, fmt_bgr, dop_bytes, fmt_dop, points, counts = [], [], [], [], [], []
        for a, p, uv in zip(aop_rad, dop, sun_uv, strict=True):
            a, p = np.asarray(a), np.asarray(p, dtype=np.float32)
            h, w = p.shape
            bgr.append(aop_dop_image(_Pattern(a, p, np.isfinite(a) & np.isfinite(p))).reshape(-1))
            fmt_bgr.append(rr.components.ImageFormat(width=w, height=h, color_model="BGR", channel_datatype="U8"))
            dop_bytes.append(np.ascontiguousarray(p).reshape(-1).view(np.uint8))
            fmt_dop.append(rr.components.ImageFormat(width=w, height=h, channel_datatype="F32"))
            counts.append(0 if uv is None else 1)
            if uv is not None:
                points.append(np.asarray(uv, dtype=np.float64).reshape(2))
        index = [_index(t)]
        self._rec.send_columns("images/aop_dop", index, rr.Image.columns(buffer=bgr, format=fmt_bgr))
        self._style("images/dop", rr.DepthImage.from_fields(meter=1.0, depth_range=(0.0, 1.0), colormap="viridis"))
        self._rec.send_columns("images/dop", index, rr.DepthImage.columns(buffer=dop_bytes, format=fmt_dop))
        marks = rr.Points2D.columns(positions=np.reshape(points, (-1, 2)))
        for entity in ("images/aop_dop/sun", "images/dop/sun"):
            self._style(entity, rr.Points2D.from_fields(colors=[_RED], labels=["sun"], radii=[3.0]))
            self._rec.send_columns(entity, index, marks.partition(counts))

    def test_ratios(self, kind: str, t_s: ArrayLike, test_ratio: ArrayLike, accepted: ArrayLike) -> None:
        """The innovation test ratios ``(n,)`` of the observations of ``kind`` as points at
        ``series/test_ratio/<kind>`` (green accepted, red rejected), and the gate (1) at the same
        times at ``series/test_ratio/gate``."""
        t = _times(t_s)
        if not t.size:
            return
        r = np.asarray(test_ratio, dtype=np.float64).reshape(t.size)
        ok = np.asarray(accepted, dtype=bool).reshape(t.size)
        entity = f"series/test_ratio/{kind}"
        self._style(entity, rr.SeriesPoints(names=[kind], marker_sizes=[2.0]))
        colors = np.where(ok, _GREEN, _RED).astype(np.uint32)
        self._rec.send_columns(entity, [_index(t)],
                               [*rr.Scalars.columns(scalars=r), *rr.SeriesPoints.columns(colors=colors)])
        self.scalars("series/test_ratio/gate", t, np.ones(t.size), ["gate"], [_GREY])

    def events(self, t_s: ArrayLike, texts: Sequence[str], severities: Sequence[int | None]) -> None:
        """Text events at ``events``; ``severities`` MAVLink / syslog levels (0 emergency ..
        7 debug; None for a mode change or an unknown level, shown as INFO)."""
        t = _times(t_s)
        if not t.size:
            return
        levels = [_LEVELS[min(max(s, 0), 7)] if s is not None else "INFO" for s in severities]
        self._rec.send_columns("events", [_index(t)], rr.TextLog.columns(text=list(texts), level=levels))

    def document(self, entity: str, markdown: str) -> None:
        """A static Markdown text at ``entity``."""
        self._rec.log(entity, rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN), static=True)

    def _world(self) -> None:
        """Say once that ``world`` is NED: x north (forward), y east (right), z down."""
        self._style("world", rr.ViewCoordinates.FRD)

    def _style(self, entity: str, static: Any) -> None:
        """Log ``static`` at ``entity`` the first time only."""
        if entity not in self._styled:
            self._styled.add(entity)
            self._rec.log(entity, static, static=True)


def write_replay(target: str | Path, result: Any) -> None:
    """Record one replay (a :class:`polnav.replay.ReplayResult`, read by its attributes) to
    ``target`` (see :class:`RecordingWriter`): its record always; when it is valid, polnav's and
    the autopilot's attitudes and angles, the sun, the magnetometer heading, the innovations and
    test ratios per kind, the gyro bias, the patterns and the log's events (each where present)."""
    record = "```json\n" + json.dumps(result.record(), indent=2) + "\n```"
    if not result.valid:
        with RecordingWriter(target, name=result.log, blueprint=_record_blueprint()) as w:
            w.document("record", record)
        return
    with RecordingWriter(target, name=result.log) as w:
        w.document("record", record)
        s = result.series
        if s is not None:
            w.attitude("polnav", s.t, s.q_nb)
            w.attitude("autopilot", s.t, s.autopilot_q_nb, axis_length=0.7)
            w.euler("polnav", s.t, s.euler_deg, s.sigma_deg)
            w.euler("autopilot", s.t, s.autopilot_euler_deg)
            w.scalars("series/diff_deg", s.t, s.diff_deg, list(_ANGLES))
            w.scalars("series/gyro_bias_deg_s", s.t, np.degrees(s.gyro_bias_rad_s), ["x", "y", "z"])
        if result.mag_heading is not None:
            w.scalars("series/yaw_deg/magnetometer", result.mag_heading["t"],
                      wrap_angle_deg(result.mag_heading["heading_deg"]), ["magnetometer"], [_GREEN])
        if result.sun is not None:
            w.sun(result.sun["t"], result.sun["sun_ned"], result.sun["sun_body"])
        if result.innovations is not None:
            _innovations(w, result.innovations)
        if result.images:
            w.patterns([i.t for i in result.images], [i.aop_rad for i in result.images],
                       [i.dop for i in result.images], [i.sun_uv for i in result.images])
        if result.events:
            w.events([e.t for e in result.events], [e.text for e in result.events],
                     [e.severity for e in result.events])


def _innovations(w: RecordingWriter, innov: dict[str, NDArray]) -> None:
    """Per observation kind: the innovation components that are ever finite at
    ``series/innovation/<kind>`` (the model's measurement space: radians for angles, the
    tangent-plane residual for unit vectors) and the test ratios."""
    kinds = np.asarray(innov["kind"]).astype(str)
    t, y = np.asarray(innov["t"]), np.asarray(innov["innov"], dtype=np.float64)
    ratio, accepted = np.asarray(innov["test_ratio"]), np.asarray(innov["accepted"])
    for kind in np.unique(kinds):
        m = kinds == kind
        cols = np.flatnonzero(np.isfinite(y[m]).any(axis=0))
        w.scalars(f"series/innovation/{kind}", t[m], y[m][:, cols], [f"{kind} y[{c}]" for c in cols])
        w.test_ratios(kind, t[m], ratio[m], accepted[m])


def _times(t_s: ArrayLike) -> NDArray[np.float64]:
    return np.asarray(t_s, dtype=np.float64).reshape(-1)


def _index(t: NDArray[np.float64]) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=t)


def _writable(path: Path) -> Path:
    """``path`` once it is known to take a file: it ends in ``.rrd`` and can be created."""
    if path.suffix != ".rrd":
        raise PolnavError(f"{path}: a Rerun recording is an .rrd file")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb"):
            pass
    except OSError as e:
        raise PolnavError(f"{path}: cannot write the recording ({e.strerror or e})") from e
    return path
