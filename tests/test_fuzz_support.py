"""What the fuzz tests (``tests/test_fuzz_*.py``, issue 18) share: the hypothesis profiles, the
outcome counters and the nasty values. No tests here.

Every fuzz case ends in one of: ``error`` (a :class:`~polnav.errors.PolnavError` with a message,
or at the CLI exit 2 with one ``polnav <cmd>: error:`` line), ``result`` (an answer that passed
the test's checks), ``known_bug`` (an input of a bug already reported and pinned by a strict
xfail test) or a failure: ``traceback`` (any other exception) or ``wrong`` (a result that broke
a promise: NaN without a reason, a bad shape, a non-unit quaternion...). The counts are kept per
target in :data:`COUNTS`; with ``POLNAV_FUZZ_COUNTS=<dir>`` each test process writes its totals to
``<dir>/counts-<pid>.json`` as its fuzz modules finish (``sims/fuzz.py`` adds them up).

Profiles: ``polnav-fuzz`` (the normal suite: few examples, derandomized so CI is repeatable) and
``polnav-fuzz-long`` (``POLNAV_FUZZ_EXAMPLES=N``: random, N examples for a cheap test, ``N // cost``
for one that renders or runs the compass).
"""

from __future__ import annotations

import json
import os
import traceback
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any, Callable

import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from polnav.errors import PolnavError

OUTCOMES = ("cases", "error", "result", "known_bug", "traceback", "wrong")

#: target -> outcome -> count, for this process
COUNTS: dict[str, Counter] = defaultdict(Counter)
#: the first failures seen (target, kind, text), for the long run's report
FAILURES: list[tuple[str, str, str]] = []
#: known bug name -> times its input came up
KNOWN: Counter = Counter()
#: the known bugs still open: the strict-xfail tests of that name. A fuzz test's ``known`` filter
#: for a bug not listed here (fixed) no longer excuses its input: it fails as a regression.
OPEN_BUGS: set[str] = set()

_HEALTH = [HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large,
           HealthCheck.function_scoped_fixture]
settings.register_profile("polnav-fuzz", deadline=None, database=None, derandomize=True,
                          suppress_health_check=_HEALTH, print_blob=True)
settings.register_profile("polnav-fuzz-long", deadline=None, database=None, derandomize=False,
                          suppress_health_check=_HEALTH, print_blob=True)
LONG_EXAMPLES = int(os.environ.get("POLNAV_FUZZ_EXAMPLES") or 0)


def fuzz(n: int, cost: int = 1) -> settings:
    """The settings of a fuzz test: ``n`` examples in the normal suite; in the long run
    (``POLNAV_FUZZ_EXAMPLES=N``) ``max(n, N // cost)``."""
    if LONG_EXAMPLES:
        return settings(settings.get_profile("polnav-fuzz-long"), max_examples=max(n, LONG_EXAMPLES // cost))
    return settings(settings.get_profile("polnav-fuzz"), max_examples=n)


class _Err:
    """The marker :func:`attempt` returns for a clear error."""

    def __init__(self, exc: PolnavError) -> None:
        self.exc = exc

    def __repr__(self) -> str:
        return f"ERR({self.exc})"


def _fail(target: str, kind: str, text: str) -> None:
    COUNTS[target][kind] += 1
    if len(FAILURES) < 200:
        FAILURES.append((target, kind, text[:2000]))


class _Known:
    """The marker :func:`attempt` returns for an exception of a known bug."""

    def __init__(self, name: str) -> None:
        self.name = name


def attempt(target: str, fn: Callable[..., Any], *args: Any,
            known: Callable[[BaseException], str | None] | None = None, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` as one fuzz case of ``target``: a PolnavError with a message is
    counted as ``error`` and returned wrapped (:func:`is_error`); any other exception is counted
    as ``traceback`` and re-raised, unless ``known(exc)`` names the strict-xfail test of a bug
    already reported (counted as ``known_bug``, :func:`stop` is true). The caller checks a
    result and calls :func:`ok` (or :func:`wrong`)."""
    COUNTS[target]["cases"] += 1
    try:
        return fn(*args, **kwargs)
    except PolnavError as exc:
        if not str(exc).strip():
            wrong(target, f"PolnavError without a message from {fn.__name__}")
        COUNTS[target]["error"] += 1
        return _Err(exc)
    except Exception as exc:
        name = known(exc) if known is not None else None
        if name and name in OPEN_BUGS:
            known_bug(target, name)
            return _Known(name)
        _fail(target, "traceback", "".join(traceback.format_exception(exc))[-2000:])
        raise


def use(target: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """A follow-up call on an accepted result (not a new case): any exception, a PolnavError
    included, means the accepted input was not usable: ``wrong`` (PolnavError) or
    ``traceback``."""
    try:
        return fn(*args, **kwargs)
    except PolnavError as exc:
        wrong(target, f"accepted, then {fn.__name__} refused it: {exc}")
    except Exception as exc:
        _fail(target, "traceback", "".join(traceback.format_exception(exc))[-2000:])
        raise


def is_error(r: Any) -> bool:
    """The case ended in a clear error (``r.exc`` the PolnavError)."""
    return isinstance(r, _Err)


def stop(r: Any) -> bool:
    """The case ended without a result: a clear error or a known bug."""
    return isinstance(r, (_Err, _Known))


def ok(target: str) -> None:
    """The case ended in a result that passed its checks."""
    COUNTS[target]["result"] += 1


def cli_error(target: str) -> None:
    """A CLI case that ended in exit 2 with its one error line (counted as a clear error)."""
    COUNTS[target]["error"] += 1


def cases(target: str) -> None:
    COUNTS[target]["cases"] += 1


def wrong(target: str, msg: str) -> None:
    """A silent wrong answer: counted, then the test fails."""
    _fail(target, "wrong", msg)
    raise AssertionError(f"[{target}] {msg}")


def check(target: str, cond: Any, msg: str) -> None:
    if not cond:
        wrong(target, msg)


def known_bug(target: str, name: str) -> None:
    """The case hit a bug already reported (pinned by a strict xfail test named in ``name``); a
    bug that is fixed (not in :data:`OPEN_BUGS`) is a regression: the test fails."""
    if name not in OPEN_BUGS:
        _fail(target, "traceback", f"regression of the fixed bug {name}")
        raise AssertionError(f"[{target}] regression of the fixed bug pinned by {name}")
    COUNTS[target]["known_bug"] += 1
    KNOWN[name] += 1


def dump_counts() -> None:
    d = os.environ.get("POLNAV_FUZZ_COUNTS")
    if not d:
        return
    Path(d).mkdir(parents=True, exist_ok=True)
    data = {"counts": {k: dict(v) for k, v in COUNTS.items()}, "failures": FAILURES, "known": dict(KNOWN)}
    tmp = Path(d) / f".counts-{os.getpid()}.json.tmp"
    tmp.write_text(json.dumps(data))
    tmp.replace(Path(d) / f"counts-{os.getpid()}.json")


@pytest.fixture(scope="module", autouse=True)
def fuzz_counts():
    """Import into each fuzz module: writes this process' counts when the module's tests end."""
    yield COUNTS
    dump_counts()


def strict_json(text: str) -> Any:
    """``json.loads`` that refuses NaN and Infinity (which Python's json accepts)."""
    def bad(name: str) -> Any:
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=bad)


def strict_json_stream(text: str) -> list[Any]:
    """Every JSON value in ``text`` (one after another, whitespace between), strictly."""
    def bad(name: str) -> Any:
        raise ValueError(f"not JSON: {name}")
    dec = json.JSONDecoder(parse_constant=bad)
    out, i = [], 0
    while True:
        while i < len(text) and text[i].isspace():
            i += 1
        if i >= len(text):
            return out
        v, i = dec.raw_decode(text, i)
        out.append(v)


# -- nasty values ---------------------------------------------------------------------------
#: number-like text a user might type
NASTY_NUMBERS = ["", " ", "nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "1e400", "-1e400", "1e308",
                 "-1e308", "1e-400", "-0", "0", "-0.0", "+5", "5deg", "5 deg", "12m", "3s", "1,5", "1.5.1", "1_000",
                 "0x10", "0b1", "9" * 400, "-", "--", "None", "null", "true", "\u0663", "5\n", "\t7", "1e", "e5",
                 ".", "1j", "1/2", "\x00", "-1", "2147483648", "18446744073709551616", "1e19", "-1e19", "90.0000001",
                 "-90.0000001", "180.5", "360.0001", "1000", "100001"]


def number_text() -> st.SearchStrategy[str]:
    """A value for a numeric option: nasty text, any float's repr, a big integer or random text."""
    return st.one_of(
        st.sampled_from(NASTY_NUMBERS),
        st.floats().map(repr),
        st.floats(-400, 400).map(lambda x: f"{x:g}"),
        st.integers(-10**30, 10**30).map(str),
        st.text(max_size=12),
    )


#: scalars of every JSON/Python kind, in-range and not
def weird_scalar() -> st.SearchStrategy[Any]:
    return st.one_of(
        st.none(), st.booleans(), st.integers(-3, 3), st.integers(-2**70, 2**70),
        st.sampled_from([2**64, -2**63 - 1, 2**1100, 10**400]),
        st.floats(), st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324, float("nan"), float("inf"), -float("inf")]),
        st.text(max_size=8), st.sampled_from(["1", "1.0", "fisheye", "pinhole", "dofp", "stack", "spherical", "", "nan"]),
    )


def weird_value() -> st.SearchStrategy[Any]:
    return st.recursive(weird_scalar(), lambda c: st.lists(c, max_size=4)
                        | st.dictionaries(st.text(max_size=5), c, max_size=3), max_leaves=8)
