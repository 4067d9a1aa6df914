"""The drop scenes leave no core object behind at exit: nanobind reports, when the core
module is torn down, every instance of a bound class (DropMesh, DropSolids, ...) still alive
("nanobind: leaked N instances ... of type fabsim._core.DropSolids"). A run that ends with such
a report kept a simulation past its end. Each case runs in a child process and reads its
stderr: the plain `fabsim droplets rain-on-glass` run, the VTK view (`--view --frames N`, on
Xvfb) and the application's live Drops view (app/gui/drops_live.py: played, reset, the wiper
dragged, the window closed; on Xvfb and offscreen). A control first shows that a core object
kept alive to the end is reported on this build (the check is not blind)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def _leaks(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if "leaked" in ln]


def _env(display=None):
    env = dict(os.environ)
    env.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
    env["FABSIM_THREADS"] = "1"
    if display is not None:
        env.pop("QT_QPA_PLATFORM", None)
        env["DISPLAY"] = display
    return env


def test_a_core_object_alive_at_exit_is_reported():
    code = ("import ctypes\nfrom fabsim import _core\ns = _core.DropSolids()\n"
            "ctypes.pythonapi.Py_IncRef(ctypes.py_object(s))   # a reference nobody gives back\n")
    r = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert any("DropSolids" in ln for ln in _leaks(r.stderr)), r.stderr[-2000:]


def test_plain_run_leaves_no_core_object(tmp_path):
    out = tmp_path / "rain"
    r = subprocess.run([sys.executable, "-m", "fabsim", "droplets", "rain-on-glass", "--frames", "20", "--out",
                        str(out)], env=_env(), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    assert json.loads((out / "report.json").read_text())["ok"]
    assert _leaks(r.stderr) == [], r.stderr[-3000:]


def test_view_leaves_no_core_object(xvfb_display, tmp_path):
    out = tmp_path / "live"
    r = subprocess.run([sys.executable, "-m", "fabsim", "droplets", "rain-on-glass", "--view", "--frames", "30",
                        "--out", str(out)], env=_env(xvfb_display), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    d = json.loads((out / "report.json").read_text())
    assert d["live"]["frames"] == 30 and d["live"]["wiper"]["wiper_steps"] == 30   # the wiper hook ran
    assert _leaks(r.stderr) == [], r.stderr[-3000:]


@pytest.mark.parametrize("platform", ["xvfb", "offscreen"])
def test_application_live_view_leaves_no_core_object(platform, request, tmp_path):
    display = request.getfixturevalue("xvfb_display") if platform == "xvfb" else None
    env = _env(display)
    facts = tmp_path / "facts.json"
    env.update(FABSIM_GUI_STATE_DIR=str(tmp_path / "state"), FABSIM_TEARDOWN_FACTS=str(facts))
    if display is not None:
        env["FABSIM_GUI_DISPLAY_CASES"] = "1"
    else:
        env.pop("FABSIM_GUI_DISPLAY_CASES", None)
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "--rootdir", str(HERE),
                        str(HERE / "_drops_teardown_case.py")], env=env, capture_output=True, text=True,
                       timeout=900, cwd=HERE)
    assert _leaks(r.stdout + r.stderr) == [], (r.stdout + r.stderr)[-4000:]
    assert r.returncode == 0 and "1 passed" in r.stdout, (r.stdout + r.stderr)[-4000:]
    f = json.loads(facts.read_text())
    assert f["vtk_widget"] == (display is not None)
    if display is not None:
        assert f["drags"] > 0                        # the mouse reached the wiper
    assert f["has_solids"] and not f["thread_alive"]
    # the closed view holds nothing of the simulation; the replaced and the last one are gone
    assert f["view_holds"] == [] and not f["first_sim_alive"] and not f["sim_alive_after_close"]
