"""The GUI's live Drops view (app/gui/drops_live.py): play / pause / reset and the scene choice
with the simulation stepping off the UI thread (offscreen, in this process; the view then
draws into a renderer with no window), the panel's hook-up, and, in a child process on
Xvfb, the rendered view with the mouse wiper dragged across rain-on-glass and the UI
thread's largest gap measured while it plays."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

HERE = Path(__file__).resolve().parent


@pytest.fixture
def live(qtbot):
    from fabsim import _core
    from fabsim.app.gui.drops_live import DropsLive

    _core.set_num_threads(1)
    w = DropsLive(scene="sessile")
    qtbot.addWidget(w)
    yield w
    w.shutdown()


def test_play_pause_reset_and_scene_choice_step_off_the_ui_thread(qtbot, live):
    assert live.view.sim is None                       # nothing built before Play
    live.play_button.click()
    qtbot.waitUntil(lambda: live.steps() >= 5, timeout=120000)
    assert live.view.inputs.scene == "sessile"
    assert live.step_thread_ids and threading.main_thread().ident not in live.step_thread_ids
    # pause: the steps stop (the one in flight may finish)
    live.play_button.click()
    assert not live.play_button.isChecked() and live.play_button.text() == "Play"
    n = live.steps()
    qtbot.wait(400)
    assert live.steps() <= n + 1
    n = live.steps()
    qtbot.wait(300)
    assert live.steps() == n
    # reset: a fresh scene at step 0, still paused
    old = live.view.sim
    live.reset_button.click()
    qtbot.waitUntil(lambda: live.view.sim is not old, timeout=120000)
    assert live.steps() == 0
    qtbot.wait(200)
    assert live.steps() == 0
    # scene choice: rain-on-glass comes with the wiper, and plays
    live.scene.setCurrentText("rain-on-glass")
    qtbot.waitUntil(lambda: live.view.inputs.scene == "rain-on-glass", timeout=120000)
    assert live.view.wiper is not None and live.view.sim.solids.n_blades == 1
    live.set_playing(True)
    qtbot.waitUntil(lambda: live.steps() >= 3, timeout=120000)
    assert "rain-on-glass" in live.status.text()
    st = live.ui_stats()
    assert st["heartbeats"] > 0 and st["max_gap_s"] > 0
    print(f"\noffscreen UI thread largest gap while stepping: {1e3 * st['max_gap_s']:.0f} ms")


def test_drops_panel_opens_the_live_view_and_the_window_stops_it(qtbot, window):
    from fabsim.app.gui.drops_live import DropsLive

    panel = window.drops_panel
    live = panel.open_live("sessile")
    assert isinstance(live, DropsLive) and panel.open_live() is live and not panel.live_button.isVisible()
    live.set_playing(True)
    qtbot.waitUntil(lambda: live.steps() >= 2, timeout=120000)
    thread = live._thread
    window.project.dirty = False
    window.close()
    assert not thread.is_alive()


def test_live_view_renders_and_the_mouse_drives_the_wiper(xvfb_display, tmp_path):
    env = dict(os.environ)
    env.pop("QT_QPA_PLATFORM", None)
    env.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
    env.update(DISPLAY=xvfb_display, FABSIM_GUI_STATE_DIR=str(tmp_path / "state"), FABSIM_GUI_DISPLAY_CASES="1",
               FABSIM_DROPS_LIVE_FACTS=str(tmp_path / "facts.json"))
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-s", "-p", "no:cacheprovider", "--rootdir",
                        str(HERE), str(HERE / "_drops_live_cases.py")], env=env, capture_output=True, text=True,
                       timeout=600, cwd=HERE)
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    assert "1 passed" in r.stdout
    assert "leaked" not in r.stderr, r.stderr[-4000:]   # nanobind: the closed view kept no core object
    facts = json.loads((tmp_path / "facts.json").read_text())
    print(f"\nXvfb live view: {facts['steps_per_s_with_rendering']:.1f} steps/s with rendering, "
          f"UI thread largest gap {1e3 * facts['max_gap_s']:.0f} ms ({1e3 * facts['max_gap_not_drawing_s']:.0f} ms "
          f"not drawing; slowest render {1e3 * facts['max_render_s']:.0f} ms), {facts['drops']} drops, "
          f"{facts['triangles']} triangles, wiper pushes {facts['drop_pushes']}, volume drift max "
          f"{facts['volume_relative_drift_max']:.1e}")
