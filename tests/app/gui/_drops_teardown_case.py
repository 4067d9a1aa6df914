"""Child pytest of test_drops_teardown.py (not collected directly: no test_ prefix): the
application's live Drops view played, reset, dragged with the mouse and closed with the
window, in the `window` fixture of conftest.py as every GUI test has it. The main window
outlives the test and the interpreter's module teardown (Qt signal connections hold its
bound methods, out of the garbage collector's sight): whatever core object it still holds
then is reported by nanobind on stderr, which the parent reads.

On an X display (FABSIM_GUI_DISPLAY_CASES=1, Xvfb: the VTK view in Qt, the mouse drives the
wiper) or offscreen (no window: the view steps into a renderer that draws nowhere). Scene:
$FABSIM_TEARDOWN_SCENE (rain-on-glass); what the parent checks besides stderr goes to the
JSON file $FABSIM_TEARDOWN_FACTS."""
from __future__ import annotations

import json
import os
import weakref

from PySide6.QtCore import QPoint, Qt
from PySide6.QtTest import QTest


def test_live_view_run_reset_drag_and_close(qtbot, window):
    from fabsim import _core

    _core.set_num_threads(1)
    scene = os.environ.get("FABSIM_TEARDOWN_SCENE", "rain-on-glass")
    window.resize(1100, 750)
    window.show()
    qtbot.waitExposed(window)
    window.project.set_workflow("drops")
    live = window.drops_panel.open_live(scene)
    live.set_playing(True)
    qtbot.waitUntil(lambda: live.steps() >= 10, timeout=300000)
    # a reset while playing: the first scene's simulation is replaced
    first = weakref.ref(live.view.sim)
    live.reset()
    qtbot.waitUntil(lambda: live.view.sim is not None and live.view.sim is not first() and live.steps() >= 10,
                    timeout=300000)
    had_widget = live.vtk_widget is not None
    if had_widget and live.view.wiper is not None:   # the mouse moves the wiper
        vw = live.vtk_widget
        dpr = vw.devicePixelRatioF() or 1.0

        def at(p):
            x, y = live.view.world_to_display(p)
            return QPoint(int(round(x / dpr)), int(round(vw.height() - y / dpr)))

        QTest.mousePress(vw, Qt.LeftButton, Qt.NoModifier, at((-6.0, 2.0, 0.0)))
        for x in (-4.0, -2.0, 0.0):
            QTest.mouseMove(vw, at((x, 2.0, 0.0)))
            qtbot.wait(30)
        QTest.mouseRelease(vw, Qt.LeftButton, Qt.NoModifier, at((0.0, 2.0, 0.0)))
        n = live.steps()
        qtbot.waitUntil(lambda: live.steps() >= n + 5, timeout=300000)
    sim = weakref.ref(live.view.sim)
    has_solids = live.view.sim.solids is not None
    drags = live.view.drags
    window.project.dirty = False
    window.close()
    facts = dict(scene=scene, vtk_widget=had_widget, drags=drags, thread_alive=live._thread.is_alive(),
                 has_solids=has_solids, first_sim_alive=first() is not None,
                 sim_alive_after_close=sim() is not None,
                 view_holds=[k for k in ("sim", "wiper", "scene", "setup") if getattr(live.view, k) is not None])
    with open(os.environ["FABSIM_TEARDOWN_FACTS"], "w") as f:
        json.dump(facts, f)
