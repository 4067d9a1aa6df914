"""The project records the vents file its last run used (manifest
results.vents_file, a copy beside the results), and a reopened project shows it."""
from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from tests.app.gui.gui_helpers import COARSE, earth_dome

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def test_reopened_project_knows_the_vents_file_of_its_last_run(qtbot, window, tmp_path):
    from fabsim.app.workbench.project import Placement
    from fabsim.app.gui.window import MainWindow

    assert window.import_model(earth_dome(), None, Placement(scale=30.0))
    for k, v in COARSE.items():
        window.set_setting(k, v)
    v = window.project.mold.vertices
    window.add_vent(v[np.argmax(v[:, 2])])
    assert window.run_vacuum_check()
    qtbot.waitUntil(lambda: not window.is_running(), timeout=60000)
    qtbot.wait(50)
    p = window.project
    assert not window.messages and p.results_vents_file is not None
    used = json.loads(p.results_vents_file.read_text())
    assert np.allclose(used["vents"][0]["position_mm"], p.vents[0])
    assert p.results_vents_original.endswith(".json") and "vents file of the run" in window.vent_panel.status.text()
    # the user moves the vent afterwards: the record still says what the run read
    window.move_vent(0, v[np.argmax(v[:, 0] + v[:, 2])])
    path = tmp_path / "vented.fabsim"
    assert window.save_as(path)
    with zipfile.ZipFile(path) as z:
        m = json.loads(z.read("manifest.json"))
        assert m["results"]["vents_file"] == "assets/results/vents_input.json"
        assert json.loads(z.read(m["results"]["vents_file"])) == used
    assert m["results"]["vents_file_original"] == p.results_vents_original
    w2 = MainWindow(restore_layout=False)
    qtbot.addWidget(w2)
    assert w2.open_project(path), w2.messages
    assert w2.project.state() == p.state()
    assert json.loads(w2.project.results_vents_file.read_text()) == used
    assert not np.allclose(w2.project.vents[0], used["vents"][0]["position_mm"])
    assert "vents file of the run" in w2.vent_panel.status.text()
    # a plain run (vents placed by the pipeline) records none
    assert w2.run_thermoforming()
    qtbot.waitUntil(lambda: not w2.is_running(), timeout=60000)
    qtbot.wait(50)
    assert w2.project.results_vents_file is None and "placed its vents itself" in w2.vent_panel.status.text()
    w2.project.dirty = False
    w2.close()
