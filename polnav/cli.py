"""The ``polnav`` command. Every subcommand explains itself with ``--help``.

Exit codes: 0 when every frame gave a result; 1 when some did not (each record says why);
2 for a bad argument or file (one line on stderr, never a traceback); 130 when interrupted
(Ctrl-C or SIGTERM), after a line saying what was finished.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from collections.abc import Sequence

from polnav import __version__
from polnav.errors import PolnavError

__all__ = ["build_parser", "main"]

EXIT_OK, EXIT_SOME_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

EPILOG = ("exit codes: 0 every frame gave a result; 1 some did not (each record says why); "
          "2 a bad argument or file; 130 interrupted (Ctrl-C, SIGTERM)")


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line: ``polnav <cmd>: error: ... (see --help)``, and
    every help ends with the exit codes."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("epilog", EPILOG)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _number(lo: float, hi: float, *, lo_open: bool = False, integer: bool = False):
    """An argparse type: a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    def parse(text: str) -> float | int:
        try:
            x = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'a whole number' if integer else 'a number'}, "
                                             f"got {text!r}") from None
        if (not integer and not math.isfinite(x)) or x < lo or x > hi or (lo_open and x == lo):
            raise argparse.ArgumentTypeError(f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {text}")
        return x
    return parse


def _direction(text: str) -> tuple[float, float, float]:
    """An argparse type: a finite non-zero 3-vector ``X,Y,Z``."""
    parts = text.split(",")
    try:
        v = tuple(float(p) for p in parts)
    except ValueError:
        v = ()
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise argparse.ArgumentTypeError(f"expected three finite numbers X,Y,Z, got {text!r}")
    if not any(v):
        raise argparse.ArgumentTypeError("a direction cannot be the zero vector")
    return v  # type: ignore[return-value]


ROLL = _number(-180.0, 180.0)
PITCH = _number(-90.0, 90.0)


def _demo_frames(text: str) -> int:
    from polnav.demo import DEMO_MAX_FRAMES

    return _number(1, DEMO_MAX_FRAMES, integer=True)(text)


def _bench_name(text: str) -> str:
    from polnav.bench import BENCH_NAMES

    if text not in BENCH_NAMES:
        raise argparse.ArgumentTypeError(f"unknown benchmark {text!r}; choose from {', '.join(BENCH_NAMES)}")
    return text


def _add_place(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("--time", required=required, metavar="ISO",
                   help="UTC time, ISO 8601 with a zone, e.g. 2012-07-05T11:00:00Z or ...+01:00")
    p.add_argument("--lat", type=_number(-90.0, 90.0), required=required, metavar="DEG",
                   help="latitude, degrees north (-90..90)")
    p.add_argument("--lon", type=_number(-180.0, 180.0), required=required, metavar="DEG",
                   help="longitude, degrees east (-180..180)")
    p.add_argument("--alt", type=_number(-1000.0, 100000.0), default=0.0, metavar="M",
                   help="altitude above sea level, metres (default 0)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="polnav",
        description="Skylight polarization to attitude: solar position, sky polarization, "
        "polarization-camera rendering. Frames: NED world, FRD body, OpenCV camera; angles in "
        "degrees on the command line.",
    )
    parser.add_argument("--version", action="version", version=f"polnav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("sun", help="solar zenith, azimuth and sun vector (NREL SPA)",
                       description="Topocentric solar position by the NREL Solar Position Algorithm, "
                       "with atmospheric refraction. Azimuth from north toward east; the sun "
                       "vector is in NED.")
    _add_place(p)
    p.add_argument("--pressure", type=_number(0.0, 2000.0), default=1013.25, metavar="HPA",
                   help="air pressure, hPa (default 1013.25)")
    p.add_argument("--temperature", type=_number(-100.0, 100.0), default=12.0, metavar="C",
                   help="air temperature, Celsius (default 12)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")

    p = sub.add_parser("render", help="render the raw frame a polarization camera records of the sky",
                       description="Render the raw frame a camera records of a model sky at a time, "
                       "place and attitude: a DoFP mosaic PNG at the camera's bit depth, or one file "
                       "per polarizer angle for a stack camera (named <stem>_<angle>deg.png).")
    p.add_argument("--camera", required=True, metavar="CAMERA.json", help="camera description file (docs/conventions.md)")
    _add_place(p)
    p.add_argument("--roll", type=ROLL, required=True, metavar="DEG", help="body roll, degrees (ZYX Euler, -180..180)")
    p.add_argument("--pitch", type=PITCH, required=True, metavar="DEG", help="body pitch, degrees (ZYX Euler, -90..90)")
    p.add_argument("--yaw", type=_number(-360.0, 360.0), required=True, metavar="DEG",
                   help="body yaw (heading), degrees from north toward east")
    p.add_argument("--sky", choices=("rayleigh", "berry"), default="rayleigh",
                   help="sky model: single-scattering Rayleigh, or Berry's four-neutral-point sky (default rayleigh)")
    p.add_argument("--dop-max", type=_number(0.0, 1.0), default=0.75, metavar="P",
                   help="maximum degree of polarization of the sky, 0..1 (default 0.75)")
    p.add_argument("--clouds", type=_number(0.0, 1.0), default=0.0, metavar="FRACTION",
                   help="cloud cover of the upper hemisphere, 0..1 (default 0)")
    p.add_argument("--noise", default="sensor", metavar="MODEL",
                   help="none | sensor | gaussian:MEAN,VAR | speckle:VAR; 'none' is deterministic "
                   "(quantization only); gaussian and speckle are the thesis' noise (MATLAB imnoise "
                   "on the frame scaled to [0, 1]) (default sensor: shot and read noise)")
    p.add_argument("--seed", type=_number(0, 2**63 - 1, integer=True), default=0, metavar="N",
                   help="random seed for noise and clouds (default 0)")
    p.add_argument("--exposure", type=_number(0.0, 1e12, lo_open=True), default=None, metavar="E_PER_UNIT",
                   help="electrons per unit sky radiance; default: the brightest sky pixel at 80%% of full scale")
    p.add_argument("--out", required=True, metavar="FRAME.png", help="output frame (PNG or TIFF)")
    p.add_argument("--truth", metavar="TRUTH.json", help="also write the truth (time, place, sun and attitude) as JSON")

    p = sub.add_parser("estimate", help="sun vector and heading from polarization frames",
                       description="For each frame (a DoFP mosaic, or for a stack camera the name given "
                       "to render --out, whose <stem>_<angle>deg files are read) print one JSON object: "
                       "the sun direction in the camera and body frames with its covariance, whether "
                       "sun and anti-sun are still ambiguous, and with --time/--lat/--lon the body's "
                       "heading with its sigma. A frame that cannot be used gives valid: false and a "
                       "reason; the others go on.")
    p.add_argument("frames", nargs="+", metavar="FRAME", help="raw frame files (PNG/TIFF)")
    p.add_argument("--camera", required=True, metavar="CAMERA.json", help="camera description file (docs/conventions.md)")
    _add_place(p, required=False)
    p.add_argument("--roll", type=ROLL, default=None, metavar="DEG",
                   help="body roll, degrees, for the heading (with --pitch; default: the polarization horizon's)")
    p.add_argument("--pitch", type=PITCH, default=None, metavar="DEG",
                   help="body pitch, degrees, for the heading (with --roll; default: the polarization horizon's)")
    p.add_argument("--tilt-sigma", type=_number(0.0, 90.0), default=1.0, metavar="DEG",
                   help="standard deviation of the given --roll and --pitch, degrees; it is part of the "
                   "heading's sigma (default 1)")
    p.add_argument("--prior-sun-camera", type=_direction, metavar="X,Y,Z",
                   help="a prior sun direction in the camera frame, to choose sun over anti-sun")
    p.add_argument("--json", action="store_true", help="one JSON object per line (default: indented)")

    p = sub.add_parser("demo", help="fly a built-in simulated flight: camera frames, compass, attitude filter",
                       description="The main job on an embedded default, no hardware needed: a 30 s "
                       "simulated UAV flight (coordinated turns banked up to 45 deg, an ICM-42688-P IMU "
                       "at 200 Hz with vibration) under a clear sky, seen once a second by the default "
                       "fisheye DoFP camera; the compass runs on every frame and the attitude filter "
                       "fuses its sun vectors and horizon roll/pitch with the IMU. Writes the frames with "
                       "their truth, the camera file, a preview of the angle and degree of polarization, "
                       "demo.json (estimates and the filter's accuracy) and filter.npz (its history "
                       "beside the truth).")
    p.add_argument("--out", default="logs/demo", metavar="DIR", help="output folder (default logs/demo)")
    p.add_argument("--frames", type=_demo_frames, default=None, metavar="N",
                   help="camera frames, one a second of flight (default 30; the most is said if exceeded)")
    p.add_argument("--filter", choices=("ekf", "ukf"), default="ekf", help="attitude filter (default ekf)")
    p.add_argument("--camera", metavar="CAMERA.json", help="camera file (default: built-in fisheye DoFP, 1224x1024)")
    p.add_argument("--seed", type=_number(0, 2**63 - 1, integer=True), default=0, metavar="N",
                   help="noise seed (default 0)")

    p = sub.add_parser("replay", help="replay flight logs: what a polarization compass would have given, beside the autopilot",
                       description="Replay ArduPilot DataFlash (.bin), MAVLink telemetry (.tlog) and PX4 (.ulg) logs, "
                       "detected from their content. A polarization camera is synthesized along the autopilot's logged "
                       "attitude at the log's GPS time and place (or --time/--lat/--lon), polnav's filter runs on the "
                       "log's own gyro and accelerometer with its observations, and the result is compared with the "
                       "autopilot (heading, roll, pitch: RMS, max, in turns) and the magnetometer's heading. A log "
                       "whose IMU is too thin for gyro propagation, or without time and place, is refused with the "
                       "reason. Prints a table per log, or with --json one JSON line per log.",
                       epilog="exit codes: 0 every log replayed; 2 a log was refused (its record says why) or a bad "
                       "argument; 130 interrupted (Ctrl-C, SIGTERM)")
    p.add_argument("logs", nargs="+", metavar="LOG", help="flight logs (.bin, .tlog, .ulg; the content decides)")
    p.add_argument("--camera", metavar="CAMERA.json", help="camera file (default: built-in fisheye DoFP, 1224x1024)")
    p.add_argument("--observations", choices=("model", "render"), default="model",
                   help="model: the compass' observation model with its own sigma (fast); render: draw each "
                   "frame and run the compass on it (default model)")
    p.add_argument("--camera-rate", type=_number(0.0, 1000.0, lo_open=True), default=None, metavar="HZ",
                   help="exposures per second (default 10 for model, 1 for render)")
    p.add_argument("--sun-sigma", type=_number(0.0, 45.0, lo_open=True), default=None, metavar="DEG",
                   help="the model's sun sigma, degrees (default: the compass' Cramer-Rao bound for the camera "
                   "under a clear sky)")
    p.add_argument("--frames", metavar="DIR", help="recorded frames instead, named by their exposure time in integer "
                   "microseconds on the log's boot clock (ArduPilot TimeUS, PX4 timestamp): <us>.png, or "
                   "<us>_<angle>deg.png for a stack camera")
    _add_place(p, required=False)
    p.add_argument("--filter", choices=("ekf", "ukf"), default="ekf", help="attitude filter (default ekf)")
    p.add_argument("--seed", type=_number(0, 2**63 - 1, integer=True), default=0, metavar="N",
                   help="observation noise seed (default 0)")
    p.add_argument("--out", metavar="DIR", help="write per log <log>_states.parquet, <log>_innovations.parquet, "
                   "<log>_mag.parquet and a PNG report <log>_report.png")
    p.add_argument("--rrd", metavar="FILE", help="write a Rerun recording (open it with: rerun FILE); with several "
                   "logs, one per log named FILE's stem + _<log>.rrd")
    p.add_argument("--json", action="store_true", help="one JSON line per log instead of the table")
    p.add_argument("--jobs", type=_number(1, 256, integer=True), default=1, metavar="N",
                   help="replay the logs in N processes (default 1)")
    p.add_argument("--dask", metavar="ADDRESS", help="run the replays on a Dask distributed scheduler "
                   "(e.g. tcp://10.0.0.5:8786; pip install 'polnav[fleet]')")

    p = sub.add_parser("companion", help="the live pipeline on a companion computer: a heading to ArduPilot or PX4 "
                       "over MAVLink",
                       description="Run on the companion computer beside the autopilot. It waits for the autopilot's "
                       "HEARTBEAT on --mavlink (ArduPilot or PX4, recognized from it), then speaks as its onboard "
                       "controller (component 197): asks for its IMU, attitude, position and time streams, keeps "
                       "its clock in TIMESYNC, runs the compass on each camera exposure in a worker beside the "
                       "IMU loop, fuses each fix at its exposure time in the attitude filter and sends the attitude "
                       "with its covariance in the form that autopilot fuses (ODOMETRY; or GPS_INPUT's yaw). "
                       "Without a fix nothing is sent and the autopilot keeps its own heading. It never arms, "
                       "changes mode, uploads a mission or sets a parameter: --print-params lists the ones to set "
                       "by hand. A health line goes to stderr once a second, STATUSTEXT to the ground station on "
                       "each change; the link lost, the autopilot rebooting, a stalled camera or bad traffic are "
                       "said and survived. At the end (--duration, Ctrl-C or SIGTERM) one JSON summary on stdout.",
                       epilog="exit codes: 0 it ran and sent headings (or printed the parameters); 1 it ran but "
                       "never sent one (no autopilot, no fix); 2 a bad argument, camera file, source or link; "
                       "130 stopped by Ctrl-C or SIGTERM, after its summary")
    p.add_argument("--mavlink", metavar="URI", help="the link as pymavlink takes it: udpin:0.0.0.0:14550, "
                   "udpout:HOST:PORT, tcp:HOST:PORT, or a serial device /dev/ttyACM0,921600 (MAVLink 2)")
    p.add_argument("--camera", metavar="CAMERA.json", help="camera file (default: built-in fisheye DoFP, 1224x1024)")
    p.add_argument("--source", default="sim", metavar="SOURCE",
                   help="sim: render the sky along the attitude and at the time and place the autopilot reports "
                   "(a bench test, no camera); frames:DIR: recorded frames named by exposure microseconds, "
                   "played at their rate; video:PATH_OR_INDEX: a video file or a UVC/V4L2 camera through "
                   "OpenCV (default sim)")
    p.add_argument("--camera-rate", type=_number(0.0, 1000.0, lo_open=True), default=None, metavar="HZ",
                   help="exposures per second at most (default 10 for sim, the video's own rate otherwise)")
    p.add_argument("--filter", choices=("ekf", "ukf"), default="ekf", help="attitude filter (default ekf)")
    p.add_argument("--send", choices=("odometry", "gps-input"), default="odometry",
                   help="ODOMETRY (ArduPilot: LOCAL_FRD/BODY_FRD; PX4: LOCAL_NED, VISION), or the heading in "
                   "GPS_INPUT's yaw, which neither autopilot fuses as read in its source (default odometry)")
    p.add_argument("--rerun", metavar="spawn|FILE.rrd", help="show the live AoP/DoP images, the sun, the attitude "
                   "and the link's health in a spawned Rerun viewer, or record them to FILE.rrd")
    p.add_argument("--duration", type=_number(0.0, 1e9, lo_open=True), default=None, metavar="S",
                   help="stop after S seconds (default: run until Ctrl-C or SIGTERM)")
    p.add_argument("--print-params", action="store_true",
                   help="print the ArduPilot and PX4 parameters to set for --send, and exit")

    p = sub.add_parser("bench", help="measure speed on this computer: sun, rendering, Stokes, compass, filter step, "
                       "the companion pipeline's latency",
                       description="Quick benchmarks of what runs on a companion computer (a minute or two; pipeline "
                                   "runs the companion in real time against an autopilot stand-in). The long "
                                   "accuracy benchmarks (BROAD, the flight Monte Carlo, the compass and mirror "
                                   "calibration benches) are scripts in sims/.")
    p.add_argument("what", nargs="*", type=_bench_name, metavar="NAME",
                   help="which benchmarks: sun, render, stokes, compass, filter, replay, pipeline (default: all)")
    p.add_argument("--repeat", type=_number(1, 1000, integer=True), default=5, metavar="N",
                   help="timed repetitions, best is reported (default 5)")
    return parser


def _cmd_sun(args: argparse.Namespace) -> int:
    from polnav.sun import solar_position

    pos = solar_position(args.time, args.lat, args.lon, alt_m=args.alt,
                         pressure_hpa=args.pressure, temperature_c=args.temperature)
    out = {
        "time": args.time, "lat_deg": args.lat, "lon_deg": args.lon, "alt_m": args.alt,
        "zenith_deg": float(pos.zenith_deg), "azimuth_deg": float(pos.azimuth_deg),
        "elevation_deg": float(pos.elevation_deg), "sun_ned": [float(x) for x in pos.sun_ned],
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"zenith     {out['zenith_deg']:10.5f} deg\nazimuth    {out['azimuth_deg']:10.5f} deg (from north toward east)\n"
              f"elevation  {out['elevation_deg']:10.5f} deg\nsun_ned    [{', '.join(f'{x:.6f}' for x in out['sun_ned'])}]")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from polnav.camera.render import NoiseSpec
    from polnav.compass.heading import NIGHT_ELEVATION_DEG
    from polnav.io import read_camera
    from polnav.sim.scenario import Shot, make_sky, render_shot, write_shot
    from polnav.timeconv import to_posix_seconds

    noise = NoiseSpec.parse(args.noise)
    camera = read_camera(args.camera)
    sky = make_sky(args.sky, args.dop_max, args.clouds, args.seed)
    shot = Shot(float(to_posix_seconds(args.time)), args.lat, args.lon, args.alt, args.roll, args.pitch, args.yaw)
    rendered, truth = render_shot(camera, shot, sky, noise, args.exposure, rng=args.seed)
    paths = write_shot(camera, rendered.frames, args.out, truth, args.truth)
    for p in paths:
        print(p)
    elevation = 90.0 - truth["sun_zenith_deg"]
    if elevation < NIGHT_ELEVATION_DEG:
        print(f"polnav render: warning: the sun is {elevation:.1f} deg high (night): the frame holds no "
              "skylight to steer by", file=sys.stderr)
    return 0


def _cmd_estimate(args: argparse.Namespace) -> int:
    import numpy as np

    from polnav.compass.exposure import Ephemeris
    from polnav.estimate import estimate_frames, json_line
    from polnav.io import read_camera
    from polnav.progress import progress

    place = (args.time, args.lat, args.lon)
    if any(x is not None for x in place) and not all(x is not None for x in place):
        raise PolnavError("--time, --lat and --lon go together (all three for a heading, or none)")
    if (args.roll is None) != (args.pitch is None):
        raise PolnavError("--roll and --pitch go together (both, or neither for the polarization horizon's)")
    camera = read_camera(args.camera)
    eph = Ephemeris.at(args.time, args.lat, args.lon, args.alt) if args.time is not None else None
    tilt = {}
    if args.roll is not None:
        tilt = {"roll_pitch_rad": np.deg2rad([args.roll, args.pitch]),
                "roll_pitch_cov_rad2": np.eye(2) * np.deg2rad(args.tilt_sigma) ** 2}
    prior = None if args.prior_sun_camera is None else np.asarray(args.prior_sun_camera, float)
    done = failed = 0
    try:
        for rec in progress(estimate_frames(camera, args.frames, ephemeris=eph, prior_sun_camera=prior, **tilt),
                            total=len(args.frames), desc="frames", unit="frame"):
            print(json_line(rec, indent=None if args.json else 1), flush=True)
            done += 1
            failed += not rec["valid"]
    except KeyboardInterrupt:
        print(f"polnav estimate: interrupted after {done} of {len(args.frames)} frames", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_SOME_FAILED if failed else EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from polnav.demo import run_demo

    run_demo(args.out, n_frames=args.frames, camera_path=args.camera, seed=args.seed, kind=args.filter)
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from polnav.estimate import json_line
    from polnav.replay import ReplayOptions, replay_logs
    from polnav.replay.text import result_table, summary_table
    from polnav.timeconv import to_posix_seconds

    if args.dask is not None and args.jobs != 1:
        raise PolnavError("--jobs and --dask are two ways to run in parallel: give one")
    opts = ReplayOptions(observations=args.observations, camera_path=args.camera, camera_rate_hz=args.camera_rate,
                         frames_dir=args.frames, utc_start=None if args.time is None else float(to_posix_seconds(args.time)),
                         lat_deg=args.lat, lon_deg=args.lon, alt_m=args.alt, kind=args.filter, seed=args.seed,
                         sun_sigma_deg=args.sun_sigma, keep_images=args.rrd is not None)
    if args.camera:
        opts.camera()  # a bad camera file is a usage error before any log is read
    results = []
    try:
        for res in replay_logs(args.logs, opts, jobs=args.jobs, dask_address=args.dask):
            results.append(res)
            if not res.valid:
                print(f"polnav replay: {res.log}: refused: {res.reason}", file=sys.stderr)
            _write_outputs(res, args)
            print(json_line(res.record()) if args.json else result_table(res), flush=True)
    except KeyboardInterrupt:
        print(f"polnav replay: interrupted after {len(results)} of {len(args.logs)} logs", file=sys.stderr)
        return EXIT_INTERRUPTED
    if len(results) > 1 and not args.json:
        print(summary_table(results))
    return EXIT_USAGE if any(not r.valid for r in results) else EXIT_OK


def _write_outputs(res, args: argparse.Namespace) -> None:
    """The replay's files for one log: tables and report (``--out``), recording (``--rrd``)."""
    from pathlib import Path

    from polnav.replay.report import file_stem, write_report_png, write_tables

    if not res.valid:
        return
    stem = file_stem(res.log)
    if args.out:
        out = Path(args.out)
        write_tables(res, out)
        write_report_png(res, out / f"{stem}_report.png")
    if args.rrd:
        from polnav.recording import write_replay

        rrd = Path(args.rrd)
        write_replay(rrd if len(args.logs) == 1 else rrd.with_name(f"{rrd.stem}_{stem}.rrd"), res)


def _cmd_companion(args: argparse.Namespace) -> int:
    from polnav.companion import Companion, CompanionOptions
    from polnav.companion.runtime import STATE_AGE_MS
    from polnav.mavlink.params import GPS_INPUT_NOT_FUSED, required_params

    gps_input = args.send == "gps-input"
    if args.print_params:
        if gps_input:
            print(f"# --send gps-input: {GPS_INPUT_NOT_FUSED}")
        for autopilot, name in (("ardupilot", "ArduPilot"), ("px4", "PX4")):
            print(f"{name} (--send {args.send}):")
            for prm in required_params(autopilot, attitude_age_ms=STATE_AGE_MS, send=args.send):
                print(f"  {prm.name} = {prm.value:g}    # {prm.why}")
        return EXIT_OK
    if args.mavlink is None:
        raise PolnavError("--mavlink URI is needed, e.g. --mavlink udpin:0.0.0.0:14550")
    if gps_input:
        print(f"polnav companion: warning: {GPS_INPUT_NOT_FUSED}", file=sys.stderr)
    opts = CompanionOptions(mavlink=args.mavlink, camera_path=args.camera, source=args.source,
                            camera_rate_hz=args.camera_rate, kind=args.filter, send=args.send, rerun=args.rerun,
                            duration_s=args.duration)
    summary = Companion(opts).run()
    print(json.dumps(summary), flush=True)
    if summary["interrupted"]:
        print("polnav companion: stopped; the summary above says what it did", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK if summary["counts"]["sent"] else EXIT_SOME_FAILED


def _cmd_bench(args: argparse.Namespace) -> int:
    from polnav.bench import BENCH_NAMES, run_benchmarks

    run_benchmarks(args.what or list(BENCH_NAMES), repeat=args.repeat)
    return 0


COMMANDS = {"sun": _cmd_sun, "render": _cmd_render, "estimate": _cmd_estimate, "demo": _cmd_demo,
            "replay": _cmd_replay, "bench": _cmd_bench, "companion": _cmd_companion}


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM ends a command as Ctrl-C does: cleanly, saying what was finished."""
    raise KeyboardInterrupt


def _os_error(exc: OSError) -> str:
    """An OS error as a person reads it: the file and what went wrong, not ``[Errno N]``."""
    if isinstance(exc, (FileExistsError, NotADirectoryError)) and exc.filename:
        return f"cannot make {exc.filename}: a file of that name is in the way (a folder is needed)"
    what = exc.strerror or str(exc)
    return f"{exc.filename}: {what[0].lower() + what[1:]}" if exc.filename else what


def _empty_option_value(argv: Sequence[str]) -> str | None:
    """The usage error for ``--opt=--``, which argparse hands on as an empty list unchecked."""
    for tok in argv:
        if tok.startswith("--") and tok.endswith("=--"):
            cmd = next((a for a in argv if a in COMMANDS), None)
            prog = f"polnav {cmd}" if cmd else "polnav"
            return f"{prog}: error: argument {tok[:-3]}: expected a value, got '--' (see '{prog} --help')"
    return None


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    bad = _empty_option_value(argv)
    if bad is not None:
        print(bad, file=sys.stderr)
        return EXIT_USAGE
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
    except SystemExit as exc:  # --help, --version or a usage error, already printed
        return int(exc.code or 0)
    if extra:
        prog = f"polnav {args.command}" if args.command else "polnav"
        print(f"{prog}: error: unrecognized arguments: {' '.join(extra)} (see '{prog} --help')", file=sys.stderr)
        return EXIT_USAGE
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return COMMANDS[args.command](args)
    except PolnavError as exc:
        print(f"polnav {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"polnav {args.command}: error: {_os_error(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"polnav {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, previous)
