"""``polnav replay`` end to end: the table and the JSON records, the exit code of refused logs,
the render and recorded-frames paths through the compass, --out files, --jobs and --dask giving
the same records as one process."""

from __future__ import annotations

import json

import numpy as np
import pytest

from logwriters import truth_of_flight, write_dataflash, write_tlog
from polnav.camera.camera import Camera
from polnav.camera.presets import default_fisheye_spec
from polnav.cli import main
from polnav.io import write_camera
from polnav.io.frames import write_frame
from polnav.replay import ReplayOptions, replay_path
from polnav.replay.sources import Exposures, exposure_times, rendered_exposures
from polnav.replay.context import AutopilotAttitude, time_place
from polnav.io.logs import read_log
from polnav.sim import simulate_flight

RECORD_KEYS = ("log", "format", "valid", "reason", "duration_s", "imu_rate_hz", "imu_samples", "observations",
               "accepted", "vs_autopilot", "realtime_factor")


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """A 30 s simulated flight as a DataFlash and a telemetry log, and a thin (10 Hz) one."""
    d = tmp_path_factory.mktemp("logs")
    tr = truth_of_flight(simulate_flight(30.0, 100.0, seed=5, vibration_m_s2=0.3))
    write_dataflash(d / "a.bin", tr)
    write_tlog(d / "b.tlog", tr)
    write_dataflash(d / "thin.bin", truth_of_flight(simulate_flight(20.0, 10.0, seed=1), att_hz=5.0))
    return d


@pytest.fixture(scope="module")
def small_camera(tmp_path_factory):
    path = tmp_path_factory.mktemp("cam") / "cam.json"
    write_camera(default_fisheye_spec(612, 512), path)  # at 306x256 the compass loses the horizon (its lattice)
    return path


def _records(out: str) -> list[dict]:
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def test_json_records_and_the_exit_code_of_a_refused_log(logs, capsys):
    code = main(["replay", str(logs / "a.bin"), str(logs / "thin.bin"), "--json", "--sun-sigma", "0.05"])
    out, err = capsys.readouterr()
    assert code == 2
    recs = {r["log"].rsplit("/", 1)[-1]: r for r in _records(out)}
    assert set(recs) == {"a.bin", "thin.bin"}
    for r in recs.values():
        assert all(k in r for k in RECORD_KEYS)
    assert recs["a.bin"]["valid"] and recs["a.bin"]["format"] == "dataflash"
    assert recs["a.bin"]["vs_autopilot"]["heading_rms_deg"] < 0.5
    assert not recs["thin.bin"]["valid"] and "10.0 Hz" in recs["thin.bin"]["reason"]
    assert err.count("\n") == 1 and "thin.bin: refused:" in err  # one line per refused log
    assert "Traceback" not in err


def test_table_for_a_folder_of_logs(logs, capsys):
    code = main(["replay", str(logs / "a.bin"), str(logs / "b.tlog"), "--sun-sigma", "0.05"])
    out, _ = capsys.readouterr()
    assert code == 0
    assert "vs autopilot" in out and "heading" in out and "dataflash" in out and "tlog" in out
    assert out.count("\n") > 10


def test_jobs_give_the_same_records_as_one_process(logs, capsys):
    argv = ["replay", str(logs / "a.bin"), str(logs / "b.tlog"), str(logs / "thin.bin"), "--json", "--sun-sigma", "0.05"]
    main(argv)
    one = {r["log"]: r for r in _records(capsys.readouterr()[0])}
    main(argv + ["--jobs", "2"])
    two = {r["log"]: r for r in _records(capsys.readouterr()[0])}
    assert set(one) == set(two)
    for k in one:
        assert one[k]["vs_autopilot"] == two[k]["vs_autopilot"] and one[k]["reason"] == two[k]["reason"]


def test_dask_local_cluster_gives_the_same_records(logs):
    distributed = pytest.importorskip("distributed")
    from polnav.replay import replay_logs

    opts = ReplayOptions(sun_sigma_deg=0.05, show_progress=False)
    paths = [logs / "a.bin", logs / "thin.bin"]
    here = {r.log: r.record() for r in replay_logs(paths, opts)}
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        there = {r.log: r.record() for r in replay_logs(paths, opts, dask_address=cl.scheduler_address)}
    assert set(here) == set(there)
    for k in here:
        assert here[k]["vs_autopilot"] == there[k]["vs_autopilot"] and here[k]["valid"] == there[k]["valid"]


def test_an_unreachable_dask_scheduler_is_one_line(logs, capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr("polnav.replay.fleet.DASK_CONNECT_TIMEOUT_S", 1.0)
    code = main(["replay", str(logs / "a.bin"), "--dask", "tcp://127.0.0.1:9"])
    _, err = capsys.readouterr()
    assert code == 2 and "Dask scheduler" in err and "Traceback" not in err


def test_out_writes_tables_and_a_report(logs, tmp_path, capsys):
    code = main(["replay", str(logs / "a.bin"), "--sun-sigma", "0.05", "--out", str(tmp_path / "out")])
    capsys.readouterr()
    assert code == 0
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"a_bin_states.parquet", "a_bin_innovations.parquet", "a_bin_report.png"} <= names


def test_render_path_runs_the_compass_on_rendered_frames(logs, small_camera):
    opts = ReplayOptions(observations="render", camera_path=str(small_camera), camera_rate_hz=1.0,
                         show_progress=False, keep_images=True)
    res = replay_path(logs / "a.bin", opts)
    assert res.valid, res.reason
    assert res.observation_mode == "render" and res.filter["compass_fixes"] >= 25
    # an exposure a second where the log has an attitude (its first ATT is 0.1 ms after the IMU)
    assert res.accepted >= 0.9 * res.observations and len(res.images) == 29
    # the sun marked where the sky is unpolarized (Rayleigh: DoP 0 at the sun)
    near = []
    for im in res.images:
        if im.sun_uv is not None:
            j, i = np.round(im.sun_uv).astype(int)
            if 0 <= i < im.dop.shape[0] and 0 <= j < im.dop.shape[1] and np.isfinite(im.dop[i, j]):
                near.append(im.dop[i, j] < 0.1 * np.nanmax(im.dop))
    assert len(near) > 10 and all(near)
    # the compass, blind to the attitude, against the logged truth: within its sigma
    s = res.series
    z = s.diff_deg[s.scored] / s.sigma_deg[s.scored]
    assert np.mean(np.abs(z) <= 3) > 0.95


def test_recorded_frames_named_by_boot_microseconds(logs, small_camera, tmp_path):
    camera = Camera(read_camera_spec(small_camera))
    log = read_log(logs / "a.bin")
    where = time_place(log)
    ex = Exposures(exposure_times(log.t_start + 1.0, log.t_end - 1.0, 0.5), where, AutopilotAttitude(log.attitude),
                   camera)
    folder = tmp_path / "frames"
    for ev in rendered_exposures(camera, ex, seed=2):
        write_frame(folder / f"{round(ev.t * 1e6)}.png", ev.frames[0])
    (folder / "notes.txt").write_text("not a frame")
    res = replay_path(logs / "a.bin", ReplayOptions(frames_dir=str(folder), camera_path=str(small_camera),
                                                     show_progress=False))
    assert res.valid, res.reason
    assert res.observation_mode == "frames" and res.filter["compass_fixes"] == int(ex.usable.sum())
    assert res.camera_rate_hz == pytest.approx(0.5, rel=1e-3)
    empty = tmp_path / "empty"
    empty.mkdir()
    code = main(["replay", str(logs / "a.bin"), "--frames", str(empty), "--camera", str(small_camera)])
    assert code == 2


def read_camera_spec(path):
    from polnav.io import read_camera

    return read_camera(path).spec



def test_rrd_recording_of_a_replay(logs, tmp_path, capsys):
    from test_recording import _temporal_rows

    rrd = tmp_path / "a.rrd"
    code = main(["replay", str(logs / "a.bin"), "--sun-sigma", "0.05", "--rrd", str(rrd)])
    capsys.readouterr()
    assert code == 0
    rows, static = _temporal_rows(rrd)
    res = replay_path(logs / "a.bin", ReplayOptions(sun_sigma_deg=0.05, show_progress=False))
    n = res.series.t.size
    assert rows["/world/polnav/body"] == n
    assert rows["/world/autopilot/body"] == np.isfinite(res.series.autopilot_q_nb[:, 0]).sum()
    assert rows["/series/test_ratio/sun"] == np.sum(res.innovations["kind"] == "sun")
    assert rows["/events"] == 2  # the log's message and its mode change
    assert "/record" in static
