"""What needs an X display (VTK in Qt): `fabsim gui --screenshot` and the
viewport's vent editing, each in a child process on Xvfb (this process runs
Qt offscreen)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from tests.app.gui.gui_helpers import earth_dome

HERE = Path(__file__).resolve().parent


def _env(display, state):
    env = dict(os.environ)
    env.pop("QT_QPA_PLATFORM", None)
    env.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
    env.update(DISPLAY=display, FABSIM_GUI_STATE_DIR=str(state))
    return env


def test_screenshot_shows_the_model_where_the_camera_puts_it(xvfb_display, tmp_path):
    from PIL import Image

    from fabsim.app.workbench.project import Placement, Project

    p = Project()
    p.load_model(earth_dome(), None, Placement(scale=30.0))
    proj = p.save(tmp_path / "dome.fabsim")
    png = tmp_path / "shot.png"
    env = _env(xvfb_display, tmp_path / "state")
    from fabsim.app.gui.xvfb import xvfb_available

    if xvfb_available():
        env.pop("DISPLAY")  # the headless path: `fabsim gui --screenshot` starts (and stops) its own Xvfb
    r = subprocess.run([sys.executable, "-m", "fabsim", "gui", "--screenshot", str(png), "--project", str(proj),
                        "--size", "1400x900"], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    info = json.loads(r.stdout.strip().splitlines()[-1])
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert list(img.shape[1::-1]) == info["image_size"] and img.std() > 10, "blank screenshot"
    vx, vy, vw, vh = info["viewport_rect"]
    mx, my, mw, mh = info["model_rect"]
    assert vw > 300 and vh > 300 and mw > 50 and mh > 50
    assert vx <= mx and vy <= my and mx + mw <= vx + vw and my + mh <= vy + vh, info
    view = img[vy:vy + vh, vx:vx + vw]
    # model pixels: the earth texture's blue and green (background and bed are neutral grey, b - r = 7;
    # the work-area frame is yellow)
    r, g, b = view[..., 0], view[..., 1], view[..., 2]
    sat = ((b - r) > 15) | ((g - r) > 15)
    inside = np.zeros_like(sat)
    inside[my - vy:my - vy + mh, mx - vx:mx - vx + mw] = True
    # a dome seen from above-front: an ellipse-like silhouette fills ~π/4 of its box (less the white ice)
    assert sat[inside].mean() > 0.5, f"model pixels fill only {sat[inside].mean():.0%} of where the camera puts it"
    assert sat[inside].sum() > 0.97 * sat.sum(), "model-coloured pixels outside the model's projection"
    ys, xs = np.nonzero(sat)
    tol = 0.05 * max(mw, mh)
    assert abs(xs.min() - (mx - vx)) < tol and abs(xs.max() - (mx - vx + mw)) < tol, (xs.min(), xs.max(), info)
    assert abs(ys.max() - (my - vy + mh)) < tol, (ys.min(), ys.max(), info)  # the top is white ice


def test_vtk_viewport_vent_editing(xvfb_display, tmp_path):
    env = _env(xvfb_display, tmp_path / "state")
    env["FABSIM_GUI_DISPLAY_CASES"] = "1"
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "--rootdir", str(HERE),
                        str(HERE / "_display_cases.py")], env=env, capture_output=True, text=True, timeout=180,
                       cwd=HERE)
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    assert "7 passed" in r.stdout
