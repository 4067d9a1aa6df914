"""Walk-through fixes that need an X display (VTK in Qt): direction arrows outside the
model in their dip's colour, legible colour bars; in a child process on Xvfb."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

HERE = Path(__file__).resolve().parent


def test_viewport_walkthrough_cases(xvfb_display, tmp_path):
    env = dict(os.environ)
    env.pop("QT_QPA_PLATFORM", None)
    env.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
    env.update(DISPLAY=xvfb_display, FABSIM_GUI_STATE_DIR=str(tmp_path / "state"), FABSIM_GUI_DISPLAY_CASES="1")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "--rootdir", str(HERE),
                        str(HERE / "_display_cases_qa.py")], env=env, capture_output=True, text=True, timeout=300,
                       cwd=HERE)
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    assert "3 passed" in r.stdout
