"""The long fuzz run (issue 18): the fuzz tests of ``tests/test_fuzz_*.py`` with many more
examples, and per target how many cases ran and how each ended.

    python sims/fuzz.py                    # 2000 examples per cheap test, both cores
    python sims/fuzz.py --examples 20000 --workers 4 -k camera

The counts come from the tests themselves (``tests/test_fuzz_support.py``: every case is counted
as a clear error, a result that passed its checks, a known bug pinned by a strict xfail test, a
traceback or a silent wrong answer); this script only adds up what each test process wrote.
Exit code 0 when no case ended in a traceback or a wrong answer and pytest passed, else 1.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUTCOMES = ("cases", "error", "result", "known_bug", "traceback", "wrong")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=2000,
                    help="hypothesis examples per cheap fuzz test (those that render or run the compass get "
                         "a tenth or a half; default 2000)")
    ap.add_argument("--workers", type=int, default=2, help="pytest-xdist workers (default 2; 0: in one process)")
    ap.add_argument("-k", default=None, help="pytest -k expression, to run some targets only")
    args = ap.parse_args(argv)
    if args.examples < 1:
        ap.error("--examples must be >= 1")

    with tempfile.TemporaryDirectory(prefix="polnav-fuzz-") as d:
        env = dict(os.environ, POLNAV_FUZZ_EXAMPLES=str(args.examples), POLNAV_FUZZ_COUNTS=d)
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfE",
               *sorted(str(p.relative_to(REPO)) for p in (REPO / "tests").glob("test_fuzz_*.py"))]
        if args.workers > 0:
            cmd += ["-n", str(args.workers)]
        if args.k:
            cmd += ["-k", args.k]
        print("$ POLNAV_FUZZ_EXAMPLES=%d python %s" % (args.examples, " ".join(cmd[1:])), flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        counts: dict[str, Counter] = {}
        failures: list = []
        known: Counter = Counter()
        for f in sorted(Path(d).glob("counts-*.json")):
            data = json.loads(f.read_text())
            for target, c in data["counts"].items():
                counts.setdefault(target, Counter()).update(c)
            failures += data["failures"]
            known.update(data["known"])

    summary = [line for line in proc.stdout.splitlines() if line.startswith(("FAILED", "ERROR"))]
    tail = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    print(f"\npytest: {tail}  (exit {proc.returncode})")
    width = max([len(t) for t in counts] + [6])
    print(f"\n{'target':<{width}}  " + "  ".join(f"{o:>9}" for o in OUTCOMES))
    total: Counter = Counter()
    for target in sorted(counts):
        c = counts[target]
        total.update(c)
        print(f"{target:<{width}}  " + "  ".join(f"{c.get(o, 0):>9}" for o in OUTCOMES))
    print(f"{'total':<{width}}  " + "  ".join(f"{total.get(o, 0):>9}" for o in OUTCOMES))
    if known:
        print("\nknown bugs (each pinned by a strict xfail test of that name), times their input came up:")
        for name, n in known.most_common():
            print(f"  {n:>7}  {name}")
    bad = total.get("traceback", 0) + total.get("wrong", 0)
    if bad or summary or proc.returncode != 0:
        print(f"\n{bad} case(s) ended in a traceback or a wrong answer (hypothesis counts its shrinking "
              "replays too); pytest's failures:")
        for line in summary:
            print("  " + line)
        seen = set()
        for target, kind, text in failures:
            key = (target, kind, text.strip().splitlines()[-1] if text.strip() else "")
            if key not in seen:
                seen.add(key)
                print(f"  [{target}] {kind}: {key[2][:300]}")
        if proc.returncode not in (0, 1):
            print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
    else:
        print(f"\nnone of the {total.get('cases', 0)} cases ended in a traceback or a silent wrong answer")
    print(f"wall time {wall:.1f} s ({args.workers or 1} worker(s), {args.examples} examples per cheap test)")
    return 1 if (bad or proc.returncode != 0) else 0


if __name__ == "__main__":
    sys.exit(main())
