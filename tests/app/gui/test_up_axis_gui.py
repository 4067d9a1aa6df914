"""The import panel's up axis (offscreen): the combo box places the model at once,
so the viewport shows it standing before anything runs; one undoable step; the
project stores it, and a project saved before it existed opens with the file's own."""
from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from fabsim.resources import model_path

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

SPOT = str(model_path("spot", "spot_triangulated.obj"))


def _choose(panel, up):
    """What a click in the combo box does: the index, then `activated`."""
    i = panel.up.findData(up)
    assert i >= 0
    panel.up.setCurrentIndex(i)
    panel.up.activated.emit(i)


def test_the_up_combo_places_the_model_and_undoes(window):
    from fabsim.app.workbench.project import Placement

    assert window.import_model(SPOT, None, Placement(scale=50.0)), window.messages
    panel, vp = window.import_panel, window.viewport
    lying = window.project.mold
    assert lying.up == "z" and panel.up.currentData() is None
    raw_y = np.ptp(lying.vertices[:, 1])   # Spot's height, along the file's y
    _choose(panel, "y")
    assert not window.messages, window.messages
    assert window.project.placement.up == "y" and window.project.mold.up == "y"
    assert vp.mold is window.project.mold   # the viewport shows the placed model
    assert np.ptp(vp.mold.vertices[:, 2]) == pytest.approx(raw_y, rel=1e-9)
    assert window.undo_stack.count() == 1   # the up axis (an import starts the stack afresh)
    window.undo_stack.undo()
    assert window.project.placement.up is None and panel.up.currentData() is None
    assert np.allclose(vp.mold.vertices, lying.vertices)
    window.undo_stack.redo()
    assert panel.up.currentData() == "y" and np.ptp(vp.mold.vertices[:, 2]) == pytest.approx(raw_y, rel=1e-9)
    # the runs get it: thermoforming's inputs and the single dip's
    assert window.project.thermoform_inputs().up == "y"
    assert window._hydrograph_inputs().up == "y"


def test_projects_store_the_up_axis_and_old_ones_open(window, tmp_path):
    from fabsim.app.workbench.project import Placement, Project

    p = Project()
    p.load_model(SPOT, None, Placement(scale=50.0, up="y"))
    saved = p.save(tmp_path / "up.fabsim")
    q = Project()
    q.open(saved)
    assert q.placement.up == "y" and q.mold.up == "y"
    # a project written before --up: no "up" in its model entry -> the file's own (z for an OBJ)
    with zipfile.ZipFile(saved) as src:
        m = json.loads(src.read("manifest.json"))
        m["model"].pop("up")
        old = tmp_path / "old.fabsim"
        with zipfile.ZipFile(old, "w") as z:
            for n in src.namelist():
                if n != "manifest.json":
                    z.writestr(n, src.read(n))
            z.writestr("manifest.json", json.dumps(m))
    assert window.open_project(old), window.messages
    assert window.project.placement.up is None and window.project.mold.up == "z"
    assert window.import_panel.up.currentData() is None
