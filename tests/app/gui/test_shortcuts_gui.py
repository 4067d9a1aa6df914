"""The window's keyboard shortcuts (offscreen), pressed as a user does: each key is on
one action only (a key on two is "ambiguous" to Qt and neither fires); Ctrl+Z undoes,
Ctrl+Shift+Z and Ctrl+Y redo; Ctrl+1..3 switch the workflow, also with its toolbar hidden.
The same cases run again in a child pytest on Xvfb (Qt's xcb platform: its Redo key is
Ctrl+Shift+Z alone, the offscreen platform's includes Ctrl+Y)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtGui import QAction  # noqa: E402
from PySide6.QtWidgets import QApplication, QToolBar  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

CTRL, SHIFT = Qt.ControlModifier, Qt.ShiftModifier


@pytest.fixture
def shown(window, qtbot):
    window.show()
    window.activateWindow()
    qtbot.waitExposed(window)
    qtbot.waitUntil(lambda: window.isActiveWindow())
    return window


def _press(qtbot, window, key, mods):
    target = window.focusWidget() or window
    qtbot.keyClick(target, key, mods)
    qtbot.wait(10)


def test_every_key_is_on_one_action(shown):
    keys = {}
    for a in shown.findChildren(QAction):
        for k in a.shortcuts():
            keys.setdefault(k.toString(), []).append(a.text())
    twice = {k: v for k, v in keys.items() if len(v) > 1}
    assert not twice, twice
    assert {"Ctrl+Shift+Z", "Ctrl+Y"} <= set(keys) and keys["Ctrl+Y"] == keys["Ctrl+Shift+Z"] == ["&Redo"]


def test_undo_redo_and_workflow_keys(shown, qtbot, qtlog):
    friction = shown.thermo_panel.edits["friction"]
    before = friction.value()
    friction.setFocus()
    friction.lineEdit().selectAll()
    qtbot.keyClicks(friction.lineEdit(), "0.75")
    qtbot.keyClick(friction.lineEdit(), Qt.Key_Return)
    assert shown.project.setting("friction") == pytest.approx(0.75) and shown.undo_stack.count() == 1
    # out of the text field (there Ctrl+Z is the field's own undo, as in every Qt text field)
    qtbot.mouseClick(shown.log_panel.viewport(), Qt.LeftButton)
    assert QApplication.focusWidget() is shown.log_panel
    _press(qtbot, shown, Qt.Key_Z, CTRL)
    assert shown.project.setting("friction") == pytest.approx(before) and friction.value() == pytest.approx(before)
    _press(qtbot, shown, Qt.Key_Z, CTRL | SHIFT)
    assert shown.project.setting("friction") == pytest.approx(0.75) and friction.value() == pytest.approx(0.75)
    _press(qtbot, shown, Qt.Key_Z, CTRL)
    _press(qtbot, shown, Qt.Key_Y, CTRL)
    assert shown.project.setting("friction") == pytest.approx(0.75)
    # with the workflow toolbar hidden too (its context menu; or its buttons in the overflow)
    shown.findChild(QToolBar, "toolbar_workflow").toggleViewAction().trigger()
    assert not shown.findChild(QToolBar, "toolbar_workflow").isVisible()
    for key, name, page in ((Qt.Key_2, "hydrographics", 1), (Qt.Key_3, "drops", 2), (Qt.Key_1, "thermoforming", 0)):
        _press(qtbot, shown, key, CTRL)
        assert shown.project.workflow == name and shown.workflow_stack.currentIndex() == page
        assert shown.workflow_actions[name].isChecked()
    assert not [r.message for r in qtlog.records if "Ambiguous" in r.message]


@pytest.mark.skipif(os.environ.get("FABSIM_GUI_DISPLAY_CASES") == "1", reason="(this is the child)")
def test_the_keys_on_an_x_display(xvfb_display, tmp_path):
    here = Path(__file__).resolve().parent
    env = {k: v for k, v in os.environ.items() if k not in ("QT_QPA_PLATFORM", "VTK_DEFAULT_OPENGL_WINDOW")}
    env.update(DISPLAY=xvfb_display, FABSIM_GUI_STATE_DIR=str(tmp_path / "state"), FABSIM_GUI_DISPLAY_CASES="1")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "--rootdir", str(here),
                        __file__, "-k", "not x_display"], env=env, capture_output=True, text=True, timeout=300, cwd=here)
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    assert "2 passed" in r.stdout, r.stdout[-2000:]
