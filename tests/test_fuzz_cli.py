"""Fuzz target 3 (issue 18): the command line. ``polnav.cli.main(argv)`` with nasty option values
(random text, huge numbers, nan, inf, -0, units, empty strings) ends in exit 0, 1 or 2; exit 2
with exactly one stderr line ``polnav <cmd>: error: ...``; ``--json`` output strict JSON. ``demo``
and ``bench`` run with their work replaced by a stub (the fuzz is about the arguments)."""

from __future__ import annotations

import contextlib
import datetime as dt
import io
import math
import warnings
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from polnav import cli
from polnav.camera.presets import default_catadioptric_spec
from polnav.io import write_camera
from test_fuzz_support import (  # noqa: F401
    _fail, cases, check, cli_error, fuzz, fuzz_counts, number_text, ok, strict_json, strict_json_stream, wrong,
)

GOOD_TIME = "2012-07-03T09:30:00Z"


def run(argv: list[str]) -> tuple[int, str, str]:
    """``cli.main(argv)``: exit code (or the exception that escaped), stdout, stderr. Python
    warnings are added to stderr as the command would print them (pytest would hide them)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rc = cli.main(argv)
        except SystemExit as exc:  # main should return, not exit
            rc = ("SystemExit", exc.code)
        except Exception as exc:  # a traceback: the caller tells a known bug from a new one
            rc = exc
    shown = "".join(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line) for w in caught)
    return rc, out.getvalue(), shown + err.getvalue()


def run_case(target: str, cmd: str, argv: list[str]) -> tuple[int, str, str] | None:
    """One fuzz case of ``polnav cmd``: run, check the exit; None after a usage error (counted)."""
    cases(target)
    rc, out, err = run(argv)
    check_exit(target, cmd, argv, rc, err)
    if rc == 2:
        cli_error(target)
        return None
    return rc, out, err


def check_exit(target: str, cmd: str, argv: list[str], rc, err: str) -> None:
    """Exit 0, 1 or 2; exit 2 with one ``polnav <cmd>: error:`` line on stderr."""
    if isinstance(rc, BaseException):
        _fail(target, "traceback", f"{argv!r}: {type(rc).__name__}: {rc}")
        raise rc
    check(target, rc in (0, 1, 2), f"exit {rc!r} for {argv!r}; stderr {err[-500:]!r}")
    if rc == 2:
        lines = err.splitlines()
        check(target, len(lines) == 1 and lines[0].startswith(f"polnav {cmd}: error:"),
              f"exit 2 for {argv!r} with stderr {err[-800:]!r}")


def time_text() -> st.SearchStrategy[str]:
    zones = st.sampled_from([dt.UTC, dt.timezone(dt.timedelta(hours=5, minutes=30)),
                             dt.timezone(-dt.timedelta(hours=12)), dt.timezone(dt.timedelta(hours=14))])
    return st.one_of(
        st.just(GOOD_TIME),
        st.datetimes(min_value=dt.datetime(1, 1, 1), max_value=dt.datetime(9999, 12, 30), timezones=zones).map(
            lambda t: t.isoformat()),
        st.sampled_from(["2012-07-03T09:30:00", "2012-07-03", "2012-07-03T09:30:00+25:00", "2012-02-30T00:00:00Z",
                         "0001-01-01T00:00:00Z", "9999-12-31T23:59:59Z", "-0001-01-01T00:00:00Z", "1341307800",
                         "now", "", "Z", "2012-07-03T09:30:00.123456789123Z", "2012-07-03 09:30:00Z",
                         "20120703T093000Z", "+275760-09-13T00:00:00Z", "2012-07-03T24:00:00Z", "nan", "NaT"]),
        st.text(max_size=20),
    )


def options(draw, spec: dict[str, tuple[str | None, st.SearchStrategy[str]]]) -> list[str]:
    """argv for ``spec`` (option -> (good value or None for "absent by default", strategy of
    any value)): up to three options given a value from their strategy (or left out), the
    others their good value."""
    argv: list[str] = []
    bad = draw(st.sets(st.sampled_from(sorted(spec)), max_size=3))
    for opt, (good, anyv) in spec.items():
        how = draw(st.sampled_from(["bad", "bad", "absent"])) if opt in bad else "good"
        value = good if how == "good" else (draw(anyv) if how == "bad" else None)
        if value is None:
            continue
        if draw(st.booleans()):
            argv.append(f"{opt}={value}")
        else:
            argv += [opt, value]
    return argv


# -- sun --------------------------------------------------------------------------------------
SUN_OPTIONS = {"--time": (GOOD_TIME, time_text()), "--lat": ("46.8", number_text()), "--lon": ("4.42", number_text()),
               "--alt": (None, number_text()), "--pressure": (None, number_text()),
               "--temperature": (None, number_text())}


@fuzz(150)
@given(st.data())
def test_fuzz_cli_sun(data):
    T = "cli sun"
    argv = ["sun", *options(data.draw, SUN_OPTIONS)] + (["--json"] if data.draw(st.booleans(), "json") else [])
    r = run_case(T, "sun", argv)
    if r is None:
        return
    rc, out, err = r
    check(T, rc == 0, f"sun exit {rc}")
    if "--json" in argv:
        try:
            rec = strict_json(out)
        except ValueError as exc:
            wrong(T, f"stdout of {argv!r} is not strict JSON ({exc}): {out!r}")
        check(T, 0 <= rec["zenith_deg"] <= 180 and 0 <= rec["azimuth_deg"] < 360, f"sun out of range: {rec}")
        check(T, abs(math.hypot(*rec["sun_ned"]) - 1) < 1e-9, f"sun_ned not unit: {rec}")
        check(T, -90 <= rec["lat_deg"] <= 90 and -180 <= rec["lon_deg"] <= 180, f"place out of range: {rec}")
    else:
        check(T, "nan" not in out.lower() and "inf" not in out.lower(), f"sun printed {out!r}")
    ok(T)


# -- render / estimate on a small catadioptric stack camera (128x128: fast) --------------------
@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("clifuzz")
    cam = d / "cam.json"
    write_camera(default_catadioptric_spec(128, 128), cam)
    rc, _, err = run(["render", "--camera", str(cam), "--time", GOOD_TIME, "--lat", "46.8", "--lon", "4.42",
                      "--roll", "2", "--pitch", "-3", "--yaw", "40", "--out", str(d / "sky.png")])
    assert rc == 0, err
    (d / "garbage.json").write_bytes(b"\x00\xff{")
    (d / "overflow.json").write_text(cam.read_text().replace("[1.0, 0.0, 0.0]", "[1e308, 1e308, 0.0]", 1))
    (d / "folder.png").mkdir()
    (d / "junk_0deg.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    for a in ("45", "90"):
        (d / f"junk_{a}deg.png").write_bytes((d / f"sky_{a}deg.png").read_bytes())
    small = np.zeros((64, 64), np.uint8)
    import cv2
    for a in ("0", "45", "90"):
        cv2.imwrite(str(d / f"small_{a}deg.png"), small)
    return {"dir": str(d), "cam": str(cam), "garbage": str(d / "garbage.json"), "overflow": str(d / "overflow.json"),
            "missing": str(d / "none.json"), "sky": str(d / "sky.png"), "folder": str(d / "folder.png"),
            "junk": str(d / "junk.png"), "small": str(d / "small.png"), "nowhere": str(d / "none.png")}


def noise_text() -> st.SearchStrategy[str]:
    return st.one_of(st.sampled_from(["none", "sensor", "gaussian:0,0.01", "speckle:0.04", "gaussian:", "gaussian:0",
                                      "gaussian:nan,0.01", "gaussian:0,nan", "gaussian:0,inf", "gaussian:1e400,0",
                                      "speckle:-1", "speckle:inf", "speckle:nan", "Gaussian:0,1", "sensor:1", ""]),
                     st.tuples(st.sampled_from(["gaussian:", "speckle:"]), number_text()).map("".join))


@fuzz(40, cost=10)
@given(st.data())
def test_fuzz_cli_render(files, data):
    T = "cli render"
    d = Path(files["dir"])
    out = data.draw(st.sampled_from([d / "out.png", d / "out.tif", d / "out.jpg", d / "folder.png", d / "no" / "x.png",
                                     d / "cam.json" / "x.png", d / "out"]), "out")
    spec = {
        "--camera": (files["cam"], st.sampled_from([files[k] for k in ("garbage", "overflow", "missing", "dir")])),
        "--time": (GOOD_TIME, time_text()), "--lat": ("46.8", number_text()), "--lon": ("4.42", number_text()),
        "--alt": (None, number_text()), "--roll": ("5", number_text()), "--pitch": ("-3", number_text()),
        "--yaw": ("40", number_text()), "--sky": (None, st.sampled_from(["rayleigh", "berry", "mie", ""])),
        "--dop-max": (None, number_text()), "--clouds": (None, number_text()), "--noise": (None, noise_text()),
        "--seed": (None, number_text()), "--exposure": (None, number_text()),
        "--out": (str(d / "out.png"), st.just(str(out))),
        "--truth": (None, st.sampled_from([str(d / "truth.json"), str(d / "folder.png"), str(d / "no" / "t.json")])),
    }
    argv = ["render", *options(data.draw, spec, )]
    r = run_case(T, "render", argv)
    if r is None:
        return
    rc, stdout, err = r
    check(T, rc == 0, f"render exit {rc}")
    for line in stdout.splitlines():
        check(T, Path(line).is_file(), f"render printed {line!r}, not a file")
    if "--truth" in " ".join(argv):
        t = next((a.split("=", 1)[1] if "=" in a else argv[i + 1] for i, a in enumerate(argv) if a.startswith("--truth")))
        try:
            strict_json(Path(t).read_text())
        except ValueError as exc:
            wrong(T, f"truth file of {argv!r} not strict JSON: {exc}")
    ok(T)


@fuzz(40, cost=10)
@given(st.data())
def test_fuzz_cli_estimate(files, data):
    T = "cli estimate"
    frames = data.draw(st.lists(st.sampled_from([files[k] for k in ("sky", "sky", "folder", "junk", "small", "nowhere")])
                                | st.text(max_size=6), min_size=1, max_size=3), "frames")
    spec = {
        "--camera": (files["cam"], st.sampled_from([files[k] for k in ("garbage", "overflow", "missing", "dir")])),
        "--time": (GOOD_TIME, time_text()), "--lat": ("46.8", number_text()), "--lon": ("4.42", number_text()),
        "--alt": (None, number_text()), "--roll": (None, number_text()), "--pitch": (None, number_text()),
        "--tilt-sigma": (None, number_text()),
        "--prior-sun-camera": (None, st.one_of(st.sampled_from(["0,0,0", "0,0,1", "1,2", "1,2,3,4", "nan,0,1",
                                                                "inf,0,0", "1e400,0,0", "-0,-0,-0", "0,0,1e-320", ""]),
                                               st.lists(number_text(), min_size=1, max_size=4).map(",".join))),
    }
    argv = ["estimate", *frames, *options(data.draw, spec), "--json"]
    r = run_case(T, "estimate", argv)
    if r is None:
        return
    rc, out, err = r
    try:
        recs = [strict_json(line) for line in out.splitlines()]
    except ValueError as exc:
        wrong(T, f"estimate --json output of {argv!r} is not strict JSON ({exc}): {out[:400]!r}")
    check(T, len(recs) == len(frames), f"{len(recs)} records for {len(frames)} frames")
    for rec in recs:
        check(T, rec["valid"] or rec["reason"], f"an invalid record without a reason: {rec}")
        if rec["heading_deg"] is not None:
            s = rec["heading_sigma_deg"]
            check(T, s is not None and s >= 0 and 0 <= rec["heading_deg"] < 360, f"heading without a sigma: {rec}")
    check(T, rc == (0 if all(r["valid"] for r in recs) else 1), f"exit {rc} for validity {[r['valid'] for r in recs]}")
    ok(T)


@fuzz(60)
@given(st.data())
def test_fuzz_cli_estimate_text_output(files, data):
    """Without --json (indented records): the same strict JSON, one value after another."""
    T = "cli estimate"
    frames = data.draw(st.lists(st.sampled_from([files[k] for k in ("folder", "junk", "small", "nowhere")]),
                                min_size=1, max_size=3), "frames")
    argv = ["estimate", *frames, "--camera", files["cam"], *options(data.draw, {
        "--roll": (None, number_text()), "--pitch": (None, number_text()), "--time": (None, time_text()),
        "--lat": (None, number_text()), "--lon": (None, number_text())})]
    r = run_case(T, "estimate", argv)
    if r is None:
        return
    rc, out, err = r
    try:
        recs = strict_json_stream(out)
    except ValueError as exc:
        wrong(T, f"estimate output of {argv!r} is not strict JSON ({exc})")
    check(T, rc == 1 and len(recs) == len(frames) and not any(r["valid"] for r in recs),
          f"exit {rc}, records {recs}")
    ok(T)


# -- demo and bench: the arguments only --------------------------------------------------------
@fuzz(100)
@given(st.data())
def test_fuzz_cli_demo_arguments(tmp_path_factory, data):
    T = "cli demo"
    from polnav.demo import DEMO_MAX_FRAMES

    d = tmp_path_factory.mktemp("demo")
    spec = {"--frames": ("10", number_text()), "--seed": (None, number_text()),
            "--filter": (None, st.sampled_from(["ekf", "ukf", "EKF", "", "kalman"])),
            "--out": (str(d / "out"), st.just(str(d / "out")))}
    argv = ["demo", *options(data.draw, spec, )]
    calls = []
    cases(T)
    with mock.patch("polnav.demo.run_demo", lambda *a, **k: calls.append((a, k))):
        rc, out, err = run(argv)
    check_exit(T, "demo", argv, rc, err)
    if rc == 2:
        check(T, not calls, "demo ran after a usage error")
        check(T, not (d / "out").exists(), "the output folder was made before the arguments were checked")
        cli_error(T)
        return
    check(T, rc == 0 and len(calls) == 1, f"demo exit {rc}, calls {calls}")
    (out_dir,), kw = calls[0]
    n = kw["n_frames"]
    check(T, n is None or (isinstance(n, int) and 1 <= n <= DEMO_MAX_FRAMES), f"demo would run {n!r} frames")
    seed = kw["seed"]
    check(T, isinstance(seed, int) and 0 <= seed < 2**63, f"demo seed {seed!r}")
    check(T, kw["kind"] in ("ekf", "ukf"), f"demo filter {kw['kind']!r}")
    ok(T)


@fuzz(100)
@given(st.lists(st.sampled_from(["sun", "render", "stokes", "compass", "filter"] * 3
                                + ["all", "", "Sun", "sun,render", "--repeat"]) | st.text(max_size=6), max_size=3),
       st.one_of(st.none(), number_text()))
def test_fuzz_cli_bench_arguments(names, repeat):
    T = "cli bench"
    from polnav.bench import BENCH_NAMES

    argv = ["bench", *names] + ([] if repeat is None else [f"--repeat={repeat}"])
    calls = []
    cases(T)
    with mock.patch("polnav.bench.run_benchmarks", lambda *a, **k: calls.append((a, k))):
        rc, out, err = run(argv)
    check_exit(T, "bench", argv, rc, err)
    if rc == 2:
        check(T, not calls, "bench ran after a usage error")
        cli_error(T)
        return
    check(T, rc == 0 and len(calls) == 1, f"bench exit {rc}, calls {calls}")
    (which,), kw = calls[0]
    check(T, which and all(w in BENCH_NAMES for w in which), f"bench would run {which!r}")
    r = kw["repeat"]
    check(T, isinstance(r, int) and 1 <= r <= 1000, f"bench --repeat {r!r}")
    ok(T)


def test_estimate_empty_frame_name_on_stack_camera(files):
    rc, out, err = run(["estimate", "", "--camera", files["cam"], "--json"])
    assert rc == 1 and strict_json(out)["valid"] is False


def test_option_equals_double_dash_is_a_usage_error():
    rc, out, err = run(["sun", "--time", GOOD_TIME, "--lat=--", "--lon", "4"])
    assert rc == 2 and err.startswith("polnav sun: error:") and len(err.splitlines()) == 1


def test_overflowing_camera_rotation_is_one_error_line(files):
    rc, out, err = run(["estimate", files["sky"], "--camera", files["overflow"]])
    assert rc == 2 and len(err.splitlines()) == 1, err


@pytest.mark.parametrize("argv", [["bench", "--repeat", "9" * 400], ["demo", "--frames", "9" * 400]],
                         ids=["bench-repeat", "demo-frames"])
def test_huge_whole_number_option_is_a_usage_error(argv):
    """Was: int() then math.isfinite() raised OverflowError in polnav.cli._number (fixed in 39dca3a)."""
    rc, out, err = run(argv)
    assert rc == 2 and len(err.splitlines()) == 1, (rc, err)


def test_unrecognized_argument_names_the_command():
    """Was: the top parser's 'polnav: error: unrecognized arguments' (fixed in 2b63113)."""
    rc, out, err = run(["sun", "--time", GOOD_TIME, "--lat", "4", "--lon", "4", "--bogus"])
    assert rc == 2 and err.startswith("polnav sun: error:") and len(err.splitlines()) == 1, err
