"""Live Drops view cases on an X display (Xvfb): run by test_drops_live.py in a child pytest
(FABSIM_GUI_DISPLAY_CASES=1), not collected directly (no test_ prefix)."""
from __future__ import annotations

import json
import math
import os
import time

import numpy as np
from PySide6.QtCore import QPoint, Qt
from PySide6.QtTest import QTest


def _qt_point(live, p):
    x, y = live.view.world_to_display(p)
    dpr = live.vtk_widget.devicePixelRatioF() or 1.0
    return QPoint(int(round(x / dpr)), int(round(live.vtk_widget.height() - y / dpr)))


def _image(live):
    import vtkmodules.vtkRenderingCore as rc
    from vtkmodules.util import numpy_support as ns

    live.render_window.Render()
    w2i = rc.vtkWindowToImageFilter()
    w2i.SetInput(live.render_window)
    w2i.Update()
    img = w2i.GetOutput()
    w, h, _ = img.GetDimensions()
    a = ns.vtk_to_numpy(img.GetPointData().GetScalars()).reshape(h, w, -1)[::-1, :, :3]
    return a.astype(int)


def test_live_view_renders_drops_and_the_mouse_drags_the_wiper(qtbot, window):
    from fabsim import _core

    _core.set_num_threads(1)
    window.resize(1300, 850)
    window.show()
    qtbot.waitExposed(window)
    window.project.set_workflow("drops")
    live = window.drops_panel.open_live("rain-on-glass")
    assert live.vtk_widget is not None, "the VTK view must be used on an X display"
    assert window.centre.currentWidget() is live          # room for the view: the centre of the window
    qtbot.wait(200)
    live.set_playing(True)
    qtbot.waitUntil(lambda: live.steps() >= 20, timeout=300000)
    w = live.view.wiper
    assert w is not None
    # drag across the plate, a row 2 mm up the slope, left to right
    t = math.radians(live.view.scene.notes["tilt_deg"])
    up = np.array([0.0, math.cos(t), math.sin(t)])
    start, end = np.array([-7.0, 0, 0]) + 2.0 * up, np.array([5.0, 0, 0]) + 2.0 * up
    vw = live.vtk_widget
    QTest.mousePress(vw, Qt.LeftButton, Qt.NoModifier, _qt_point(live, start))
    for s in np.linspace(0, 1, 13)[1:]:
        QTest.mouseMove(vw, _qt_point(live, (1 - s) * start + s * end))
        qtbot.wait(60)
    QTest.mouseRelease(vw, Qt.LeftButton, Qt.NoModifier, _qt_point(live, end))
    assert live.view.drags >= 10
    goal = w.to_center(end)
    assert np.linalg.norm(w.targets[-1][1] - goal) < 0.3     # the pick landed on the plate where the mouse was
    qtbot.waitUntil(lambda: np.linalg.norm(w.center - goal) < 0.3, timeout=300000)
    # measure the steady play (with rendering) for a while
    live.reset_gap()
    n0, t0 = live.steps(), time.perf_counter()
    qtbot.wait(4000)
    steps_per_s = (live.steps() - n0) / (time.perf_counter() - t0)
    live.set_playing(False)
    qtbot.wait(300)

    def drawn_is_current():
        # the draw timer skips frames after a slow software-GL render: wait until the
        # frame on screen is the simulation's current state
        live._on_draw()
        snap = live._latest
        return snap is not None and live._drawn is snap and snap.steps == live.view.sim.steps

    qtbot.waitUntil(drawn_is_current, timeout=30000)
    img = _image(live)
    h = img.shape[0]
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    orange = (r > 180) & (g > 60) & (g < 170) & (b < 90)
    x, y = live.view.world_to_display(w.center)
    row, col = int(round(h - 1 - y)), int(round(x))
    # the wiper's pixels around where it is (their centre, not one patch: a drop it pushed can sit in
    # front of the blade's middle)
    ys, xs = np.nonzero(orange)
    assert len(xs) > 50, "the wiper is not drawn"
    # within a quarter of the blade's drawn length (at least 12 px): a drop in front of one end
    # moves the visible pixels' centre by up to that
    length = float(np.hypot(np.ptp(xs), np.ptp(ys)))
    offset = float(np.hypot(xs.mean() - col, ys.mean() - row))
    assert offset < max(12.0, 0.25 * length), (
        "the wiper is not drawn where it is", (xs.mean(), ys.mean()), (col, row), length)
    m = live.view.sim.mesh
    water = (b > r + 60) & (b > 120)
    if m.n_drops:
        dv = m.drop_of_vertex
        hits = 0
        for d in range(m.n_drops):
            x, y = live.view.world_to_display(m.V[dv == d].mean(0))
            row, col = int(round(h - 1 - y)), int(round(x))
            if 2 <= row < h - 2 and 2 <= col < img.shape[1] - 2:
                hits += water[row - 2:row + 3, col - 2:col + 3].mean() > 0.5
        assert hits >= 0.8 * m.n_drops, (hits, m.n_drops)
    stats = live.ui_stats()
    facts = dict(steps_per_s_with_rendering=steps_per_s, max_gap_s=stats["max_gap_s"],
                 max_gap_not_drawing_s=stats["max_gap_not_drawing_s"], max_render_s=stats["max_render_s"],
                 max_gap_build_s=stats["max_gap_build_s"], drops=m.n_drops, triangles=m.n_faces,
                 drop_pushes=w.drop_pushes, volume_relative_drift_max=live.view.volume_drift_max, wiper_steps_bounded=w.steps_bounded, steps=live.steps(),
                 wiper_drawn_length_px=length, wiper_drawn_offset_px=offset)
    out = os.environ.get("FABSIM_DROPS_LIVE_FACTS")
    if out:
        with open(out, "w") as f:
            json.dump(facts, f)
    print(facts)
