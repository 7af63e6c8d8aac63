"""The ``polnav`` command. Every subcommand explains itself with ``--help``.

Bad arguments and bad files end in one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from polnav import __version__
from polnav.errors import PolnavError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line: ``polnav <cmd>: error: ... (see --help)``."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _float_triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z, got {text!r}")
    try:
        return tuple(float(p) for p in parts)  # type: ignore[return-value]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three numbers X,Y,Z, got {text!r}") from None


def _bench_name(text: str) -> str:
    from polnav.bench import BENCH_NAMES

    if text not in BENCH_NAMES:
        raise argparse.ArgumentTypeError(f"unknown benchmark {text!r}; choose from {', '.join(BENCH_NAMES)}")
    return text


def _add_place(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("--time", required=required, metavar="ISO",
                   help="UTC time, ISO 8601 with a zone, e.g. 2012-07-05T11:00:00Z or ...+01:00")
    p.add_argument("--lat", type=float, required=required, metavar="DEG", help="latitude, degrees north (-90..90)")
    p.add_argument("--lon", type=float, required=required, metavar="DEG", help="longitude, degrees east (-180..180)")
    p.add_argument("--alt", type=float, default=0.0, metavar="M", help="altitude above sea level, metres (default 0)")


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
    p.add_argument("--pressure", type=float, default=1013.25, metavar="HPA", help="air pressure, hPa (default 1013.25)")
    p.add_argument("--temperature", type=float, default=12.0, metavar="C", help="air temperature, Celsius (default 12)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")

    p = sub.add_parser("render", help="render the raw frame a polarization camera records of the sky",
                       description="Render the raw frame a camera records of a model sky at a time, "
                       "place and attitude: a DoFP mosaic PNG at the camera's bit depth, or one file "
                       "per polarizer angle for a stack camera (named <stem>_<angle>deg.png).")
    p.add_argument("--camera", required=True, metavar="CAMERA.json", help="camera description file (CONVENTIONS.md)")
    _add_place(p)
    p.add_argument("--roll", type=float, required=True, metavar="DEG", help="body roll, degrees (ZYX Euler)")
    p.add_argument("--pitch", type=float, required=True, metavar="DEG", help="body pitch, degrees (ZYX Euler)")
    p.add_argument("--yaw", type=float, required=True, metavar="DEG", help="body yaw (heading), degrees from north toward east")
    p.add_argument("--sky", choices=("rayleigh", "berry"), default="rayleigh",
                   help="sky model: single-scattering Rayleigh, or Berry's four-neutral-point sky (default rayleigh)")
    p.add_argument("--dop-max", type=float, default=0.75, metavar="P", help="maximum degree of polarization of the sky (default 0.75)")
    p.add_argument("--clouds", type=float, default=0.0, metavar="FRACTION", help="cloud cover of the upper hemisphere, 0..1 (default 0)")
    p.add_argument("--noise", default="sensor", metavar="MODEL",
                   help="none | sensor | gaussian:MEAN,VAR | speckle:VAR; 'none' is deterministic "
                   "(quantization only); gaussian and speckle are the thesis' noise (MATLAB imnoise "
                   "on the frame scaled to [0, 1]) (default sensor: shot and read noise)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="random seed for noise and clouds (default 0)")
    p.add_argument("--exposure", type=float, default=None, metavar="E_PER_UNIT",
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
    p.add_argument("--camera", required=True, metavar="CAMERA.json", help="camera description file (CONVENTIONS.md)")
    _add_place(p, required=False)
    p.add_argument("--roll", type=float, default=0.0, metavar="DEG", help="body roll, degrees (default 0)")
    p.add_argument("--pitch", type=float, default=0.0, metavar="DEG", help="body pitch, degrees (default 0)")
    p.add_argument("--prior-sun-camera", type=_float_triple, metavar="X,Y,Z",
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
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="camera frames, one a second (default 30: the whole flight)")
    p.add_argument("--filter", choices=("ekf", "ukf"), default="ekf", help="attitude filter (default ekf)")
    p.add_argument("--camera", metavar="CAMERA.json", help="camera file (default: built-in fisheye DoFP, 1224x1024)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="noise seed (default 0)")

    p = sub.add_parser("bench", help="measure speed on this computer: sun, rendering, Stokes, compass, filter step",
                       description="Quick benchmarks of what runs on a companion computer (about a minute). The long "
                                   "accuracy benchmarks (BROAD, the flight Monte Carlo, the compass and mirror "
                                   "calibration benches) are scripts in sims/.")
    p.add_argument("what", nargs="*", type=_bench_name, metavar="NAME",
                   help="which benchmarks: sun, render, stokes, compass, filter (default: all)")
    p.add_argument("--repeat", type=int, default=5, metavar="N", help="timed repetitions, best is reported (default 5)")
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
    return 0


def _cmd_estimate(args: argparse.Namespace) -> int:
    import numpy as np

    from polnav.compass.exposure import Ephemeris
    from polnav.estimate import estimate_frames
    from polnav.io import read_camera

    place = (args.time, args.lat, args.lon)
    if any(x is not None for x in place) and not all(x is not None for x in place):
        raise PolnavError("--time, --lat and --lon go together (all three for a heading, or none)")
    camera = read_camera(args.camera)
    eph = Ephemeris.at(args.time, args.lat, args.lon, args.alt) if args.time is not None else None
    prior = None if args.prior_sun_camera is None else np.asarray(args.prior_sun_camera, float)
    records = estimate_frames(camera, args.frames, ephemeris=eph, roll_rad=np.deg2rad(args.roll),
                              pitch_rad=np.deg2rad(args.pitch), prior_sun_camera=prior)
    for rec in records:
        print(json.dumps(rec) if args.json else json.dumps(rec, indent=1))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from polnav.demo import run_demo

    run_demo(args.out, n_frames=args.frames, camera_path=args.camera, seed=args.seed, kind=args.filter)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from polnav.bench import BENCH_NAMES, run_benchmarks

    run_benchmarks(args.what or list(BENCH_NAMES), repeat=args.repeat)
    return 0


COMMANDS = {"sun": _cmd_sun, "render": _cmd_render, "estimate": _cmd_estimate, "demo": _cmd_demo,
            "bench": _cmd_bench}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        return COMMANDS[args.command](args)
    except (PolnavError, OSError) as exc:
        print(f"polnav {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"polnav {args.command}: interrupted", file=sys.stderr)
        return 130
