"""Ctrl-C and SIGTERM end a long command within a second or two, workers included, with a line
saying what was finished."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

POOL_SCRIPT = """
import os, sys, time
sys.path.insert(0, {root!r})
from sims.pool import map_jobs

def slow(x):
    with open(os.path.join({d!r}, f"worker-{{os.getpid()}}"), "w"):
        pass
    time.sleep(60)
    return x

if __name__ == "__main__":
    map_jobs(slow, list(range(6)), 2, "slow jobs")
"""


def _wait_for(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_process_pool_run_stops_at_once_and_leaves_no_worker(tmp_path, sig):
    script = tmp_path / "pool.py"
    script.write_text(POOL_SCRIPT.format(root=str(ROOT), d=str(tmp_path)))
    proc = subprocess.Popen([sys.executable, str(script)], stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    assert _wait_for(lambda: len(list(tmp_path.glob("worker-*"))) == 2, 30), "the workers did not start"
    workers = [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")]
    t0 = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=10)
    assert time.monotonic() - t0 < 2.0
    assert proc.returncode == 130 and "interrupted after 0 of 6 jobs" in err
    assert "Traceback" not in err
    assert _wait_for(lambda: not any(_alive(p) for p in workers), 2.0), "a worker outlived the run"


def test_sigterm_ends_the_demo_cleanly(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "polnav", "demo", "--frames", "30", "--out", str(tmp_path / "d")],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert _wait_for(lambda: (tmp_path / "d" / "camera.json").exists(), 60), "the demo did not start"
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=10)
    assert time.monotonic() - t0 < 2.0
    assert proc.returncode == 130 and "polnav demo: interrupted" in err and "Traceback" not in err


def test_a_worker_that_dies_ends_the_run_with_the_reason_not_a_hang(tmp_path):
    script = tmp_path / "die.py"
    script.write_text(f"""
import os, signal, sys, time
sys.path.insert(0, {str(ROOT)!r})
from sims.pool import map_jobs

def job(x):
    if x == 1:
        os.kill(os.getpid(), signal.SIGKILL)  # as the out-of-memory killer would
    time.sleep(0.2)
    return x

if __name__ == "__main__":
    map_jobs(job, list(range(4)), 2, "jobs")
""")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "a worker process died" in proc.stderr and "Traceback" not in proc.stderr
