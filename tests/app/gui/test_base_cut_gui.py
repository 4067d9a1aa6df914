"""The import panel's base cut (offscreen): a ragged scan is cut on import, the
viewport shows the cut plane, the findings say how much was removed; 'off' in the
panel refuses the model and keeps the project as it was; the project stores it."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _ragged(path):
    s = trimesh.creation.icosphere(subdivisions=4, radius=30.0)
    c = s.triangles_center
    jag = 0.55 * (1 + np.sin(7 * np.arctan2(c[:, 1], c[:, 0])))
    m = trimesh.Trimesh(s.vertices, s.faces[c[:, 2] + 30.0 > jag], process=False)
    m.remove_unreferenced_vertices()
    m.export(path)
    return str(path)


def test_a_ragged_scan_is_cut_and_the_plane_shown(window, tmp_path):
    from fabsim.app.workbench.project import Placement

    assert window.import_model(_ragged(tmp_path / "scan.stl"), None, Placement()), window.messages
    mold, panel, vp = window.project.mold, window.import_panel, window.viewport
    assert mold.base_cut_mm is not None and 0.5 < mold.base_cut_mm < 3.0
    assert vp.mold is mold  # (the VTK viewport's plane: _display_cases.py)
    assert f"open base cut flat: {mold.base_cut_mm:.2f} mm removed" in panel.findings.toPlainText()
    assert window.project.placement.as_dict()["base_cut"] == "auto"
    panel.base_cut.setCurrentText("off")
    panel.apply_placement()
    assert window.project.mold is mold and window.project.placement.base_cut == "auto"
    assert any("--base-cut off" in text for _, text in window.messages), window.messages


def test_projects_store_the_base_cut_and_the_runs_get_it(window, tmp_path):
    from fabsim.app.workbench.project import Placement, Project

    p = Project()
    p.load_model(_ragged(tmp_path / "scan.stl"), None, Placement(base_cut="2.5"))
    assert p.mold.base_cut_mm == pytest.approx(2.5)
    q = Project()
    q.open(p.save(tmp_path / "cut.fabsim"))
    assert q.placement.base_cut == "2.5" and q.mold.base_cut_mm == pytest.approx(2.5)
    assert q.thermoform_inputs().base_cut == "2.5"
    assert window.open_project(tmp_path / "cut.fabsim"), window.messages
    assert window.import_panel.base_cut.currentText() == "2.5"
    assert window._hydrograph_inputs().base_cut == "2.5"
