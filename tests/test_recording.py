"""The Rerun recording of a replay, read back with Rerun's own reader: the entities, their
timeline and the number of rows of each are what was sent, and the layout is in the file."""

from __future__ import annotations

import os
from collections import Counter
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.io.logs.model import LogEvent
from polnav.recording import TIMELINE, RecordingWriter, write_replay
from polnav.replay.result import ReplayImage, ReplayResult, ReplaySeries
from polnav.viz import aop_dop_image

N, N_IMAGES, N_EVENTS = 500, 5, 3
KINDS = {"sun": 40, "heading": 25}  # observations per kind (sun: 2-D residuals, heading: 1-D)
H, W = 24, 32


def _result(valid: bool = True) -> ReplayResult:
    rng = np.random.default_rng(1)
    t = np.linspace(10.0, 60.0, N)
    euler_deg = np.c_[5 * np.sin(t), 3 * np.cos(t), np.linspace(-170, 170, N)]
    q_nb = Rotation.from_euler("ZYX", euler_deg[:, ::-1], degrees=True).as_quat(scalar_first=True)
    ap_euler = euler_deg + 0.5
    ap_q = Rotation.from_euler("ZYX", ap_euler[:, ::-1], degrees=True).as_quat(scalar_first=True)
    ap_q[:20] = np.nan  # before the log's attitude starts
    ap_euler[:20] = np.nan
    series = ReplaySeries(t=t, q_nb=q_nb, euler_deg=euler_deg, sigma_deg=np.full((N, 3), 0.8),
                          gyro_bias_rad_s=np.full((N, 3), 1e-3), P=np.zeros((N, 6, 6)), autopilot_q_nb=ap_q,
                          autopilot_euler_deg=ap_euler, diff_deg=euler_deg - ap_euler,
                          turning=np.zeros(N, bool), scored=np.ones(N, bool))
    kind = np.concatenate([np.full(n, k) for k, n in KINDS.items()])
    n_obs = kind.size
    innov = rng.normal(size=(n_obs, 3)) * 1e-2
    innov[kind == "sun", 2] = np.nan
    innov[kind == "heading", 1:] = np.nan
    innovations = {"t": np.sort(rng.uniform(10, 60, n_obs)), "kind": kind, "innov": innov,
                   "innov_var": np.full((n_obs, 3), 1e-4), "test_ratio": rng.uniform(0, 2, n_obs),
                   "accepted": rng.uniform(size=n_obs) < 0.8}
    t_sun = np.linspace(10, 60, KINDS["sun"])
    sun_ned = np.tile([0.5, 0.5, -np.sqrt(0.5)], (t_sun.size, 1))
    images = [ReplayImage(t=10.0 + 10 * i, aop_rad=rng.uniform(0, np.pi, (H, W)).astype(np.float32),
                          dop=rng.uniform(0, 0.8, (H, W)).astype(np.float32),
                          sun_camera=None if i == 2 else np.array([0.3, -0.2, 0.93]),
                          sun_uv=None if i == 2 else np.array([0.6 * W, 0.25 * H]))
              for i in range(N_IMAGES)]
    images[0].dop[0, 0] = np.nan  # an invalid sample
    events = [LogEvent(12.0, "Mode AUTO"), LogEvent(20.5, "EKF3 IMU0 is using GPS", 6),
              LogEvent(41.0, "Bad compass health", 2)]
    return ReplayResult(
        log="flight.bin", format="dataflash", valid=valid, reason=None if valid else "no IMU",
        series=series if valid else None, innovations=innovations if valid else None,
        mag_heading={"t": t[::10], "heading_deg": np.linspace(10, 350, N // 10)} if valid else None,
        sun={"t": t_sun, "sun_body": sun_ned, "sun_ned": sun_ned} if valid else None,
        images=images if valid else [], events=events)


def _temporal_rows(path) -> tuple[Counter, dict[str, pa.RecordBatch]]:
    """Rows per entity on the timeline (every chunk checked to be on it alone), and each
    entity's static data."""
    rows, static = Counter(), {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            static[chunk.entity_path] = chunk.to_record_batch()
        else:
            assert chunk.timeline_names == [TIMELINE], chunk.entity_path
            rows[chunk.entity_path] += chunk.num_rows
    return rows, static


def _column(path, entity: str, component: str) -> list:
    """Every row of one component of a temporal entity, in file order."""
    out = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == entity and not chunk.is_static:
            out += chunk.to_record_batch().column(component).to_pylist()
    return out


@pytest.fixture(scope="module")
def replay_rrd(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "flight.rrd"
    write_replay(path, _result())
    return path


def test_every_series_has_one_row_per_sample(replay_rrd):
    rows, _ = _temporal_rows(replay_rrd)
    for angle in ("roll", "pitch", "yaw"):
        for who in ("polnav", "polnav_sigma", "autopilot"):
            assert rows[f"/series/{angle}_deg/{who}"] == N, (angle, who)
    assert rows["/series/yaw_deg/magnetometer"] == N // 10
    assert rows["/series/diff_deg"] == rows["/series/gyro_bias_deg_s"] == N
    for kind, n in KINDS.items():
        assert rows[f"/series/innovation/{kind}"] == rows[f"/series/test_ratio/{kind}"] == n
    assert rows["/series/test_ratio/gate"] == sum(KINDS.values())


def test_the_sigma_band_brackets_the_estimate_and_the_innovations_keep_their_finite_components(replay_rrd):
    band = np.array(_column(replay_rrd, "/series/yaw_deg/polnav_sigma", "Scalars:scalars"))
    yaw = np.array(_column(replay_rrd, "/series/yaw_deg/polnav", "Scalars:scalars"))[:, 0]
    np.testing.assert_allclose(band - yaw[:, None], np.tile([-0.8, 0.8], (N, 1)), atol=1e-9)
    assert {len(r) for r in _column(replay_rrd, "/series/innovation/sun", "Scalars:scalars")} == {2}
    assert {len(r) for r in _column(replay_rrd, "/series/innovation/heading", "Scalars:scalars")} == {1}


def test_attitudes_are_transforms_in_a_ned_world_with_xyzw_quaternions(replay_rrd):
    rows, static = _temporal_rows(replay_rrd)
    assert rows["/world/polnav/body"] == N
    assert rows["/world/autopilot/body"] == N - 20  # the rows outside the log's attitude are left out
    assert "/world" in static  # its ViewCoordinates
    assert {"/world/polnav/body", "/world/autopilot/body"} <= static.keys()  # their axes
    q_xyzw = np.array(_column(replay_rrd, "/world/polnav/body", "Transform3D:quaternion"))[:, 0]
    q_nb = _result().series.q_nb
    np.testing.assert_allclose(q_xyzw, q_nb[:, [1, 2, 3, 0]], atol=1e-6)


def test_the_sun_is_drawn_in_the_world_and_in_the_body(replay_rrd):
    rows, _ = _temporal_rows(replay_rrd)
    assert rows["/world/sun"] == rows["/world/polnav/body/sun"] == KINDS["sun"]


def test_each_pattern_is_a_colour_image_and_a_dop_image_with_the_sun_where_fixed(replay_rrd):
    rows, static = _temporal_rows(replay_rrd)
    assert rows["/images/aop_dop"] == rows["/images/dop"] == N_IMAGES
    first = _result().images[0]
    expected = aop_dop_image(SimpleNamespace(aop=first.aop_rad, dop=first.dop, valid=np.isfinite(first.dop)))
    buffers = _column(replay_rrd, "/images/aop_dop", "Image:buffer")
    assert [len(b[0]) for b in buffers] == [H * W * 3] * N_IMAGES
    assert bytes(buffers[0][0]) == expected.tobytes()  # polnav's colour map, black where invalid
    assert "DepthImage:colormap" in static["/images/dop"].schema.names
    marks = _column(replay_rrd, "/images/aop_dop/sun", "Points2D:positions")
    assert [len(m) for m in marks] == [1, 1, 0, 1, 1]  # none without a fix
    np.testing.assert_allclose(marks[0][0], [0.6 * W, 0.25 * H], rtol=1e-6)


def test_events_are_text_logs_at_their_times(replay_rrd):
    rows, _ = _temporal_rows(replay_rrd)
    assert rows["/events"] == N_EVENTS
    assert [r[0] for r in _column(replay_rrd, "/events", "TextLog:level")] == ["INFO", "INFO", "CRITICAL"]


def test_the_file_holds_one_polnav_recording_and_its_blueprint(replay_rrd):
    reader = RrdReader(replay_rrd)
    assert [r.application_id for r in reader.recordings()] == ["polnav"]
    (blueprint,) = reader.blueprints()
    text = " ".join(str(c.to_record_batch().to_pydict()) for c in reader.stream(store=blueprint))
    for origin in ("world", "images/aop_dop", "series/yaw_deg", "series/test_ratio", "events"):
        assert f"'{origin}'" in text or f"'/{origin}'" in text, origin
    for view in ("3D", "2D", "TimeSeries", "TextLog"):
        assert f"'{view}'" in text, view
    assert os.path.getsize(replay_rrd) < 1000 * N  # 0.32 kB per state row, and the layout


def test_a_refused_replay_records_only_its_record(tmp_path):
    path = tmp_path / "refused.rrd"
    write_replay(path, _result(valid=False))
    rows, static = _temporal_rows(path)
    assert not rows
    assert set(static) - {"/__properties"} == {"/record"}
    assert "no IMU" in static["/record"].column("TextDocument:text").to_pylist()[0][0]


def test_a_live_writer_takes_one_row_at_a_time(tmp_path):
    path = tmp_path / "live.rrd"
    with RecordingWriter(path) as w:
        for k in range(3):
            w.attitude("polnav", [float(k)], [[1.0, 0.0, 0.0, 0.0]])
            w.scalars("series/link/latency_ms", [float(k)], [12.0 + k], ["latency"])
    rows, _ = _temporal_rows(path)
    assert rows["/world/polnav/body"] == rows["/series/link/latency_ms"] == 3


def test_an_unwritable_path_is_a_polnav_error(tmp_path):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where a folder should be")
    with pytest.raises(PolnavError, match="cannot write the recording"):
        write_replay(blocker / "flight.rrd", _result())
    with pytest.raises(PolnavError, match="an .rrd file"):
        write_replay(tmp_path / "flight.txt", _result())
