"""The hydrographics results are part of the project (offscreen): a single dip
and a multi-immersion run, saved and reopened, come back — the dip's summary,
pattern (shown, printable) and dip report; the per-dip thumbnails, the summary
and the regions on the model while the directions are the run's."""
from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from tests.app.gui.gui_helpers import wait_for_run  # noqa: E402  (after the importorskips)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def test_single_dip_and_multi_immersion_come_back_with_the_project(qtbot, window, tmp_path):
    from fabsim.app.workbench.project import FACE_REGION_FILE, Placement
    from fabsim.app.gui.window import MainWindow
    from fabsim.resources import model_path

    assert window.import_model(str(model_path("earth", "earth_sphere.obj")), None, Placement(scale=30.0))
    window.workflow_actions["hydrographics"].trigger()
    window.hydro_panel.dpi.setValue(30)
    assert window.run_hydrographics()
    wait_for_run(qtbot, window)
    hydro_summary = window.hydro_panel.summary.text()
    assert "248 × 351 px" in hydro_summary and "210.0 × 297.2 mm" in hydro_summary, hydro_summary
    assert window.pattern_path() is not None and window.pattern_panel.pixmap is not None
    t = np.radians(10.0)
    window.add_direction([np.cos(t), 0.0, -np.sin(t)])
    window.add_direction([-np.cos(t), 0.0, -np.sin(t)])
    assert window.run_multi_immersion()
    wait_for_run(qtbot, window)
    run = window.project.multi
    region = window.viewport.regions.copy()
    assert run is not None and (run.folder / FACE_REGION_FILE).is_file()
    assert np.array_equal(run.face_region(), region) and len(window.directions_panel.thumb_labels) == 2
    before = window.project.state()
    mi_summary = window.directions_panel.mi_summary.text().split("; results in")[0]

    proj = tmp_path / "sphere.fabsim"
    assert window.save_as(proj)
    with zipfile.ZipFile(proj) as z:
        m = json.loads(z.read("manifest.json"))
        names = set(z.namelist())
    assert m["multi_immersion"]["patterns"] == [1, 2] and m["multi_immersion"]["face_region"] == FACE_REGION_FILE
    assert np.allclose(m["multi_immersion"]["directions"], [d.tolist() for d in run.directions])
    assert {"assets/multi_immersion/pattern_1.png", "assets/multi_immersion/face_region.npy",
            "assets/hydrographics_results/pattern.png", "assets/hydrographics_results/report.json"} <= names

    w2 = MainWindow(restore_layout=False)
    qtbot.addWidget(w2)
    assert w2.open_project(proj), w2.messages
    assert w2.project.state() == before and not w2.project.dirty
    # the single dip: summary, the pattern shown and printable in Hydrographics, the dip's report
    assert w2.project.workflow == "hydrographics"
    assert w2.hydro_panel.summary.text().split("; results in")[0] == hydro_summary.split("; results in")[0]
    assert w2.pattern_path() is not None and w2.pattern_panel.pixmap is not None
    assert w2.device_panel.report_edit.text().endswith("report.json")
    assert w2.export_pdf(str(tmp_path / "film.pdf")) is not None
    # the multi-immersion run: thumbnails, summary, regions
    dp = w2.directions_panel
    assert len(dp.thumb_labels) == 2 and all(not lab.pixmap().isNull() for lab in dp.thumb_labels)
    assert dp.mi_summary.text().split("; results in")[0] == mi_summary
    assert np.array_equal(w2.viewport.regions, region)
    # the regions belong to those directions: an edit clears them, undo brings them back
    w2.set_direction(0, [0.0, 1.0, -0.2])
    assert w2.viewport.regions is None and len(dp.thumb_labels) == 2
    w2.undo_stack.undo()
    assert np.array_equal(w2.viewport.regions, region)
    # another model: the results of the old one go
    assert w2.import_model(str(model_path("earth", "earth_north_dome.obj")), None, Placement(scale=30.0))
    assert w2.project.multi is None and w2.project.hydro_results_dir is None
    assert dp.thumb_labels == [] and w2.viewport.regions is None and w2.pattern_path() is None
    w2.project.dirty = False
    w2.close()


def test_the_automatic_choice_comes_back_with_the_project(qtbot, window, tmp_path):
    """"Choose automatically" coloured the faces and wrote a summary that a saved project lost."""
    from fabsim.app.workbench.project import FACE_REGION_FILE, Placement
    from fabsim.app.gui.window import MainWindow
    from fabsim.resources import model_path

    assert window.import_model(str(model_path("earth", "earth_sphere.obj")), None, Placement(scale=30.0))
    window.workflow_actions["hydrographics"].trigger()
    assert window.choose_directions_automatically(2, 0)   # the hand choice (±x, ±y, -z) only
    wait_for_run(qtbot, window)
    ch = window.project.direction_choice
    region = window.viewport.regions.copy()
    summary = window.directions_panel.auto_summary.text()
    assert ch is not None and "dips in order" in summary and ch.summary == summary
    assert np.array_equal(ch.face_region(), region) and (ch.folder / FACE_REGION_FILE).is_file()
    before = window.project.state()
    proj = tmp_path / "chosen.fabsim"
    assert window.save_as(proj)
    w2 = MainWindow(restore_layout=False)
    qtbot.addWidget(w2)
    assert w2.open_project(proj), w2.messages
    assert w2.project.state() == before
    assert w2.directions_panel.auto_summary.text() == summary and np.array_equal(w2.viewport.regions, region)
    w2.undo_stack.clear()
    w2.delete_direction(1)   # an edit: the colours go; undo: back
    assert w2.viewport.regions is None
    w2.undo_stack.undo()
    assert np.array_equal(w2.viewport.regions, region)
    w2.project.dirty = False
    w2.close()
