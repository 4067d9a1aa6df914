"""GUI tests: plain widgets under QT_QPA_PLATFORM=offscreen in this process
(the 3D viewport is then a stand-in: VTK cannot render in a Qt window
offscreen); the VTK viewport and `fabsim gui --screenshot` run in child
processes on an Xvfb display that the `xvfb_display` fixture starts (or the
DISPLAY already there). Tests needing a display skip, saying why, only when
no Xvfb can be had (`make test` installs it with apt-get when it can)."""
from __future__ import annotations

import os
import tempfile

import pytest

_DISPLAY_CASES = os.environ.get("FABSIM_GUI_DISPLAY_CASES") == "1"
if not _DISPLAY_CASES:
    os.environ["QT_QPA_PLATFORM"] = "offscreen"
os.environ.setdefault("FABSIM_GUI_STATE_DIR", tempfile.mkdtemp(prefix="fabsim-gui-state-"))
os.environ["FABSIM_GUI_NO_CONFIRM"] = "1"



@pytest.fixture(scope="session")
def xvfb_display():
    """An X display for VTK in Qt: $DISPLAY if set, else a private Xvfb."""
    from fabsim.app.gui.xvfb import start_xvfb, stop_xvfb, xvfb_available

    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    if not xvfb_available():
        pytest.skip("no X display and no Xvfb: VTK renders in a Qt window only on X/Xvfb "
                    "(apt-get install xvfb libxcb-icccm4 libxcb-keysyms1 libxcb-cursor0; `make test` does this)")
    proc, display = start_xvfb()
    yield display
    stop_xvfb(proc)


@pytest.fixture
def state_dir(tmp_path, monkeypatch):
    d = tmp_path / "state"
    monkeypatch.setenv("FABSIM_GUI_STATE_DIR", str(d))
    return d


@pytest.fixture
def window(qtbot, state_dir):
    from fabsim.app.gui.window import MainWindow

    w = MainWindow(restore_layout=False)
    qtbot.addWidget(w)
    yield w
    if w.is_running():
        w.worker.cancel()
        w.worker.wait(10000)
    w.project.dirty = False
    w.close()
