"""The application's main actions without a screen (QT_QPA_PLATFORM=offscreen)."""
from __future__ import annotations

import json
import time
import zipfile

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from tests.app.gui.gui_helpers import COARSE, earth_dome

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _load_dome(window, scale=30.0):
    from fabsim.app.workbench.project import Placement

    assert window.import_model(earth_dome(), None, Placement(scale=scale)), window.messages
    return window.project.mold


def _coarse(window):
    for k, v in COARSE.items():
        window.set_setting(k, v)


def _run_to_end(qtbot, window, start, timeout_ms=60000):
    progress = []
    assert start()
    window.worker.progressed.connect(lambda f, m: progress.append(f))
    qtbot.waitUntil(lambda: not window.is_running(), timeout=timeout_ms)
    qtbot.wait(50)  # queued signals
    assert not window.messages, window.messages
    return progress


def test_gui_subcommand_registered():
    from fabsim.app.cli.main import build_parser

    a = build_parser().parse_args(["gui", "--screenshot", "x.png", "--project", "p.fabsim"])
    assert a.screenshot == "x.png" and a.project == "p.fabsim" and callable(a.func)


def test_window_has_the_workbench_parts(window):
    from PySide6.QtWidgets import QDockWidget

    docks = {d.windowTitle() for d in window.findChildren(QDockWidget)}
    assert {"Workflow", "Model", "Pattern", "Residuals", "Log"} <= docks
    window.workflow_actions["hydrographics"].trigger()
    assert window.project.workflow == "hydrographics" and window.workflow_stack.currentIndex() == 1
    window.workflow_actions["drops"].trigger()
    assert window.workflow_stack.currentIndex() == 2
    shortcuts = {a.shortcut().toString() for a in window.actions()}
    assert {"Ctrl+S", "Ctrl+O", "Ctrl+Z", "F5", "Ctrl+T"} <= shortcuts
    assert not window.windowIcon().isNull()


def test_import_bundled_model_shows_findings(window):
    mold = _load_dome(window)
    assert mold is not None and len(mold.faces) > 1000
    ext = mold.vertices.max(0) - mold.vertices.min(0)
    assert 55 < ext[0] < 65 and abs(mold.vertices[:, 2].min()) < 1e-9
    text = window.import_panel.findings.toPlainText()
    assert "vertices" in text and "uv-texture" in text and "extent: 60.0" in text
    assert window.viewport.mold is mold
    assert window.project.dirty and window.windowTitle().startswith("untitled *")


def test_import_mesh_with_a_texture_file_and_units(window):
    """Spot (OBJ with UVs, no MTL): the texture chosen in the panel, units cm, scale 5 → 50 mm units."""
    from fabsim.resources import model_path

    p = window.import_panel
    p.model_edit.setText(str(model_path("spot", "spot_triangulated.obj")))
    p.texture_edit.setText(str(model_path("spot", "spot_texture.png")))
    p.units.setCurrentText("cm")
    p.scale.setValue(5.0)
    p.rot[2].setValue(90.0)
    p.load_clicked()
    m = window.project.mold
    assert not window.messages and m is not None
    assert m.colour_source == "uv-texture" and m.texture.shape == (1024, 1024, 3)
    ext = m.vertices.max(0) - m.vertices.min(0)
    assert ext[0] == pytest.approx(84.5, abs=0.5) and ext[1] == pytest.approx(47.2, abs=0.5)  # turned 90° about z
    assert window.project.placement.units == "cm" and "spot_texture.png" in window.project.state()["texture"]


def test_bad_input_shows_message_and_leaves_project(window, tmp_path):
    _load_dome(window)
    window.add_vent(window.project.mold.vertices[np.argmax(window.project.mold.vertices[:, 2])])
    before = window.project.state()
    broken = tmp_path / "broken.obj"
    broken.write_text("this is not\na mesh v 1 2\nf 1 2 9\n")
    assert not window.import_model(str(broken))
    assert window.messages[-1][0] == "Cannot load the model" and "broken.obj" in window.messages[-1][1]
    assert window.message_box is not None and window.message_box.isVisible()
    assert window.project.state() == before
    assert not window.import_model(earth_dome(), str(tmp_path / "missing_texture.png"))
    assert "missing_texture.png" in window.messages[-1][1]
    assert window.project.state() == before
    bad_project = tmp_path / "bad.fabsim"
    bad_project.write_bytes(b"PK\x03\x04 truncated")
    assert not window.open_project(bad_project)
    assert "not a fabsim project" in window.messages[-1][1]
    assert not window.open_project(tmp_path / "nowhere.fabsim")
    assert "cannot read the project" in window.messages[-1][1]
    assert window.project.state() == before
    # a placement the loader rejects (too large for the work area): message, nothing changed
    from fabsim.app.workbench.project import Placement

    assert not window.change_placement(Placement(scale=300.0))
    assert window.project.state() == before and window.import_panel.scale.value() == 30.0


def test_thermoform_job_runs_to_the_end_with_progress(qtbot, window, tmp_path):
    _load_dome(window)
    _coarse(window)
    progress = _run_to_end(qtbot, window, window.run_thermoforming)
    assert len(progress) > 10 and progress[-1] == 1.0
    assert all(b >= a - 1e-9 for a, b in zip(progress, progress[1:]))
    assert window.progress.value() == 1000
    rep = window.project.report
    assert rep["ok"] and rep["inputs"]["max_area_mm2"] == 16.0 and len(rep["steps"]) > 5
    # colour maps on the formed sheet, the pattern image, the residual plot
    x, f, fields = window.viewport.sheet
    assert {"area_stretch", "thickness_mm", "attached"} <= set(fields) and len(x) == rep["mesh"]["sheet_vertices"]
    window.thermo_panel.field.setCurrentIndex(1)
    assert window.viewport.field == "thickness_mm"
    assert window.pattern_panel.pixmap is not None and "mm" in window.pattern_panel.info.text()
    assert len(window.plot_panel.curve.getData()[0]) == len(rep["steps"])
    window.plot_panel.slider.setValue(0)
    assert window.plot_panel.step_label.text().startswith("0: loading")
    assert "done" in window.thermo_panel.summary.text()
    # the artist's preview: side_by_side.png (target | predicted | ΔE00) and report.json's appearance
    ap = window.artist_panel
    assert set(ap.pixmaps) == {"side_by_side"} and ap.stats["texels_reached"] > 100
    de = ap.stats["delta_e"]
    assert 0 <= de["mean"] <= de["max"] and "dE00 mean" in ap.stats_label.text()
    # the pattern as a PDF page of exactly its physical size (pattern.png's DPI)
    import re

    pdf = window.export_pdf(str(tmp_path / "p.pdf"))
    size = rep["pattern"]["physical_size_mm"]
    w_mm, h_mm = (size, size) if isinstance(size, (int, float)) else size
    box = re.search(rb"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)", pdf.read_bytes())
    assert abs(float(box.group(1)) / 72 * 25.4 - w_mm) < 0.3 and abs(float(box.group(2)) / 72 * 25.4 - h_mm) < 0.3


def test_pause_holds_the_job_and_resume_finishes_it(qtbot, window):
    _load_dome(window)
    _coarse(window)
    seen = []
    assert window.run_thermoforming()
    window.worker.progressed.connect(lambda f, m: seen.append(f))
    qtbot.waitUntil(lambda: any(f > 0.06 for f in seen), timeout=60000)
    window.pause_button.setChecked(True)
    assert window.worker.is_paused() and "paused" in window.progress_label.text()
    qtbot.wait(300)
    n = len(seen)
    qtbot.wait(700)
    assert len(seen) == n and window.is_running()  # held: no step in 0.7 s
    window.pause_button.setChecked(False)
    qtbot.waitUntil(lambda: not window.is_running(), timeout=60000)
    qtbot.wait(50)
    assert window.project.report["ok"] and not window.pause_button.isChecked()


def test_cancel_stops_the_run_and_the_ui_keeps_running(qtbot, window):
    _load_dome(window)
    window.set_setting("max_area_mm2", 2.0)  # a long job
    seen = []
    assert window.run_thermoforming()
    window.worker.progressed.connect(lambda f, m: seen.append(f))
    # the UI thread keeps running while the pipeline works: a 20 ms timer's largest gap
    from PySide6.QtCore import QTimer

    ticks = []
    timer = QTimer()
    timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
    timer.start(20)
    qtbot.waitUntil(lambda: any(f > 0.06 for f in seen), timeout=60000)  # inside the loading phase
    qtbot.wait(1500)
    timer.stop()
    gap = float(np.max(np.diff(ticks)))
    print(f"largest UI-thread gap while running: {gap * 1000:.0f} ms over {len(ticks)} ticks")
    # (the gap and the cancel latency are measurements, printed, not limits: a loaded machine
    # stretches both; what must hold is that the UI timer kept ticking while the pipeline ran)
    assert len(ticks) > 20, f"the UI thread ticked {len(ticks)} times in 1.5 s (largest gap {gap:.2f} s)"
    before = window.project.state()
    assert not window.import_model(earth_dome()) and "running" in window.messages.pop()[1]
    assert window.project.state() == before
    t0 = time.perf_counter()
    window.cancel_job()
    qtbot.waitUntil(lambda: not window.is_running(), timeout=10000)
    dt = time.perf_counter() - t0
    print(f"cancel took effect after {dt:.3f} s")
    qtbot.wait(50)
    assert window.project.report is None and "cancelled" in window.progress_label.text()
    assert not window.messages


def test_vent_move_undo_redo_delete(window):
    mold = _load_dome(window)
    v = mold.vertices
    a, b = v[np.argmax(v[:, 2])], v[np.argmax(v[:, 0] + v[:, 2])]
    window.add_vent(a)
    assert len(window.project.vents) == 1 and window.vent_panel.list.count() == 1
    window.move_vent(0, b)
    assert np.allclose(window.project.vents[0], b) and np.allclose(window.viewport.vents[0], b)
    window.undo_stack.undo()
    assert np.allclose(window.project.vents[0], a) and np.allclose(window.viewport.vents[0], a)
    window.undo_stack.redo()
    assert np.allclose(window.project.vents[0], b)
    # the viewport's drag: live moves, then one undoable command
    window.viewport.signals.vent_dragged.emit(0, a)
    window.viewport.signals.vent_drag_finished.emit(0, b, a)
    assert np.allclose(window.project.vents[0], a)
    window.undo_stack.undo()
    assert np.allclose(window.project.vents[0], b)
    window.delete_vent(0)
    assert window.project.vents == []
    window.undo_stack.undo()
    assert np.allclose(window.project.vents[0], b)
    assert "vent 1" in window.vent_panel.list.item(0).text()


def test_placement_change_carries_vents_and_undoes(window):
    from fabsim.app.workbench.project import Placement

    mold = _load_dome(window)
    top = mold.vertices[np.argmax(mold.vertices[:, 2])].copy()
    window.add_vent(top)
    assert window.change_placement(Placement(scale=30.0, offset_mm=(10.0, -5.0)))
    assert np.allclose(window.project.vents[0], top + [10.0, -5.0, 0.0], atol=1e-6)
    assert window.project.mold.bounds[0][0] == pytest.approx(mold.bounds[0][0] + 10.0)
    assert window.change_placement(Placement(scale=15.0, offset_mm=(10.0, -5.0)))
    assert window.project.vents[0][2] == pytest.approx(15.0, abs=1e-6)
    window.undo_stack.undo()
    window.undo_stack.undo()
    assert np.allclose(window.project.vents[0], top, atol=1e-6)
    assert window.import_panel.off[0].value() == 0.0 and window.import_panel.scale.value() == 30.0


def test_vacuum_check_with_edited_vents_and_vented_mold(qtbot, window, tmp_path):
    mold = _load_dome(window)
    _coarse(window)
    top = mold.vertices[np.argmax(mold.vertices[:, 2])]
    window.add_vent(top)
    _run_to_end(qtbot, window, window.run_vacuum_check)
    rep = window.project.report
    assert rep["air_pockets"]["mode"] == "vents_file" and rep["vents"]["count"] == 1
    assert np.allclose(rep["vents"]["vents"][0]["position_mm"], top, atol=0.5)
    assert "vents_file" in window.vent_panel.status.text()
    out = window.export_vented_mold(str(tmp_path / "vented.stl"))
    assert out is not None and out.stat().st_size > 1000
    import trimesh

    m = trimesh.load(out, force="mesh")
    assert m.is_watertight and m.volume < trimesh.Trimesh(mold.vertices, mold.faces).volume


def test_save_and_reopen_nothing_lost(qtbot, window, tmp_path):
    _load_dome(window)
    _coarse(window)
    window.set_setting("friction", 0.5)
    v = window.project.mold.vertices
    window.add_vent(v[np.argmax(v[:, 2])])
    window.add_direction([0.0, 0.3, -1.0])
    _run_to_end(qtbot, window, window.run_thermoforming)
    before = window.project.state()
    report = window.project.report
    path = tmp_path / "job.fabsim"
    assert window.save_as(path)
    assert not window.project.dirty and window.windowTitle().startswith("job — ")
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        m = json.loads(z.read("manifest.json"))
    assert {"manifest.json", "assets/model/earth_north_dome.obj", "assets/model/earth_north_dome.mtl",
            "assets/results/report.json", "assets/results/pattern.png", "assets/results/formed_sheet.ply"} <= names
    assert any(n.endswith(".jpg") or n.endswith(".png") for n in names if n.startswith("assets/model/"))
    assert m["format"] == "fabsim-project" and m["thermoform"]["friction"] == 0.5 and len(m["vents"]) == 1
    assert not list(tmp_path.glob(".*.tmp"))  # no temp file left by the atomic write

    from fabsim.app.gui.window import MainWindow

    w2 = MainWindow(restore_layout=False)
    qtbot.addWidget(w2)
    assert w2.open_project(path), w2.messages
    assert w2.project.state() == before
    assert w2.project.report == json.loads(json.dumps(report))
    assert w2.project.mold.texture is not None and w2.viewport.sheet is not None
    assert w2.pattern_panel.pixmap is not None
    assert str(path.resolve()) in w2.recent_files()
    w2.close()


def test_save_is_atomic_on_a_crash(window, tmp_path, monkeypatch):
    _load_dome(window)
    path = tmp_path / "keep.fabsim"
    window.save_as(path)
    good = path.read_bytes()
    window.add_vent(window.project.mold.vertices[0])

    def boom(*a, **k):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(zipfile.ZipFile, "writestr", boom)
    assert not window.save_as(path)
    assert "disk full" in window.messages[-1][1]
    assert path.read_bytes() == good and not list(tmp_path.glob(".keep.*"))
    assert window.project.dirty


def test_autosave_and_recovery(qtbot, window):
    from fabsim.app.gui import window as wmod

    _load_dome(window)
    window.add_vent(window.project.mold.vertices[5])
    state = window.project.state()
    auto = window.autosave_now()
    assert auto is not None and auto.is_file()
    assert auto not in wmod.recovery_candidates()  # its session is alive
    wmod._LIVE_SESSIONS.discard(window.session_id)  # as if that session had crashed
    w2 = wmod.MainWindow(restore_layout=False)
    qtbot.addWidget(w2)
    assert auto in wmod.recovery_candidates()
    assert w2.recover(auto)
    assert w2.project.state() == state and w2.project.dirty
    assert not auto.exists()
    w2.project.dirty = False
    w2.close()
    wmod._LIVE_SESSIONS.add(window.session_id)


def test_directions_add_drag_delete_undo(window):
    _load_dome(window)
    window.add_direction([0, 0, -2])
    window.add_direction([1, 0, -1])
    assert len(window.project.directions) == 2 and np.allclose(window.project.directions[0], [0, 0, -1])
    assert window.directions_panel.list.count() == 2 and len(window.viewport.directions) == 2
    window.set_direction(1, [0, 1, -1])
    assert np.allclose(window.project.directions[1], np.array([0, 1, -1]) / np.sqrt(2))
    window.delete_direction(0)
    assert len(window.project.directions) == 1
    window.undo_stack.undo()  # the delete
    window.undo_stack.undo()  # the change
    assert len(window.project.directions) == 2 and np.allclose(window.project.directions[1], np.array([1, 0, -1]) / np.sqrt(2))


def test_theme_and_layout_remembered(qtbot, window):
    from fabsim.app.gui.window import MainWindow, settings

    window.set_theme(False)
    window.docks["pattern"].hide()
    window.project.dirty = False
    window.close()
    assert settings().value("theme") == "light"
    w2 = MainWindow(restore_layout=True)
    qtbot.addWidget(w2)
    assert not w2.dark and not w2.theme_action.isChecked()
    assert w2.docks["pattern"].isHidden()
    w2.set_theme(True)
    w2.close()


def test_hydrographics_panel_runs_the_pipeline(qtbot, window):
    _load_dome(window)
    window.workflow_actions["hydrographics"].trigger()
    window.hydro_panel.dpi.setValue(50)
    _run_to_end(qtbot, window, window.run_current)
    assert window.pattern_panel.pixmap is not None and "pattern" in window.hydro_panel.summary.text()
    assert window.progress.value() == 1000
    # the artist's preview shows the dip's side_by_side.png and its per-texel ΔE00 figures
    ap = window.artist_panel
    assert set(ap.pixmaps) == {"side_by_side"} and ap.stats["texels_reached"] > 100
    assert "above 5" in ap.stats_label.text()


def test_drops_panel_runs_a_scene(qtbot, window):
    window.workflow_actions["drops"].trigger()
    window.drops_panel.frames.setValue(5)
    _run_to_end(qtbot, window, window.run_current)
    assert window.viewport.sheet is not None and "vertices" in window.drops_panel.summary.text()


def test_all_inputs_table_edits_and_bad_settings(window):
    _load_dome(window)
    t = window.all_settings_panel
    row = t.names.index("pressure_pa")
    assert t.table.item(row, 1).text() == "none"  # the pipeline's default (80 kPa)
    t.table.item(row, 1).setText("60000")
    assert window.project.setting("pressure_pa") == 60000.0
    window.undo_stack.undo()
    assert window.project.setting("pressure_pa") is None and t.table.item(row, 1).text() == "none"
    r2 = t.names.index("mirror")
    t.table.item(r2, 1).setText("maybe")
    assert "mirror" in window.messages[-1][1] and window.project.setting("mirror") is False
    t.table.item(t.names.index("dpi"), 1).setText("5")  # out of the field's range: refused as typed
    assert window.messages[-1][0] == "Bad value" and "dpi: '5' is out of range" in window.messages[-1][1]
    assert window.project.setting("dpi") == 300
    # each in range, together not: the pipeline's validate() says so when the run starts
    t.table.item(t.names.index("vent_surface_diameter_mm"), 1).setText("5")
    before = window.project.report
    assert not window.run_thermoforming()
    assert window.messages[-1][0] == "Bad settings" and "--vent-diameter" in window.messages[-1][1]
    assert window.project.report is before and not window.is_running()


def test_default_layout_tab_groups_without_stale_tab_bars(qtbot, window):
    """First show without a remembered layout: the bottom and right tab groups, each
    drawn by exactly one tab bar, and the window keeps the size asked for."""
    from PySide6.QtWidgets import QTabBar

    window.resize(1400, 900)
    window.show()
    qtbot.waitExposed(window)
    qtbot.wait(200)
    bars = [tuple(tb.tabText(i) for i in range(tb.count())) for tb in window.findChildren(QTabBar)
            if tb.isVisible() and tb.window() is window]
    dock_bars = [b for b in bars if "Residuals" in b or "Pattern" in b]
    assert sorted(dock_bars) == [("Pattern", "Devices", "Calibration"),
                                 ("Residuals", "Artist preview", "Log", "Error vs run time")], bars
    # (not grown by the untabbed dock column: only up to the tabbed layout's own minimum)
    assert window.width() == 1400 and window.height() == max(900, window.minimumSizeHint().height())
