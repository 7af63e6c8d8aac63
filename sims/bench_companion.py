"""The companion's latency and CPU on 100 exposures at each size (``polnav bench pipeline`` runs
fewer): :func:`polnav.companion.latency.companion_latency`, one JSON line per size.

    python sims/bench_companion.py            # 612x512 and 1224x1024, 10 Hz camera, 200 Hz IMU
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from polnav.camera.camera import Camera  # noqa: E402
from polnav.camera.presets import default_fisheye_spec  # noqa: E402
from polnav.companion.latency import companion_latency  # noqa: E402


def main() -> None:
    for w, h in ((612, 512), (1224, 1024)):
        print(json.dumps(companion_latency(Camera(default_fisheye_spec(w, h)), n_frames=100)), flush=True)


if __name__ == "__main__":
    main()
