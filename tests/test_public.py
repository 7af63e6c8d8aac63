"""The public surface: every exported name exists, and the top-level package loads lazily."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import polnav

PACKAGES = ["polnav", "polnav.geometry", "polnav.checks", "polnav.errors", "polnav.viz", "polnav.cli", "polnav.camera", "polnav.compass", "polnav.filter", "polnav.sky", "polnav.sim", "polnav.io",
            "polnav.optics", "polnav.sun", "polnav.observations", "polnav.pipeline", "polnav.io.logs"]


@pytest.mark.parametrize("name", PACKAGES)
def test_every_exported_name_exists(name):
    mod = importlib.import_module(name)
    missing = [n for n in mod.__all__ if not hasattr(mod, n)]
    assert not missing, f"{name}.__all__ names what it does not have: {missing}"


def test_import_polnav_loads_no_heavy_dependency_until_a_name_is_used():
    code = ("import sys, polnav; print([m for m in ('cv2', 'filterpy', 'scipy') if m in sys.modules]); "
            "polnav.AttitudeFilter; print('filterpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[:2] == ["[]", "True"], out
    assert polnav.Camera is importlib.import_module("polnav.camera").Camera
    with pytest.raises(AttributeError):
        polnav.no_such_name  # noqa: B018
