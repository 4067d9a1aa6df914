"""The undercut and web maps in the GUI (offscreen): the undercut shows on
the placed mold before any run and follows a new placement; a run's web map
is a colour-map field of the formed sheet and its figures are in the summary."""
from __future__ import annotations

import numpy as np
import pytest
from manifold3d import Manifold

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")
from tests import molds
from tests.app.gui.gui_helpers import COARSE, earth_dome, wait_for_run

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def test_undercut_on_the_placed_mold_before_any_run(qtbot, window, tmp_path):
    cap_on_stem = Manifold.cylinder(16.0, 5.0, 5.0, 32) + Manifold.cylinder(6.0, 14.0, 14.0, 32).translate((0, 0, 15))
    path = molds.write_stl(cap_on_stem, tmp_path / "mushroom.stl")
    assert window.import_model(str(path)), window.messages
    tp = window.thermo_panel
    tp.show_undercut.setChecked(True)
    u = window.viewport.undercut
    mold = window.project.mold
    assert u is not None and u.shape == (len(mold.faces),)
    tri_z = mold.vertices[mold.faces][:, :, 2]
    z0 = mold.vertices[:, 2].min()
    stem_side = (tri_z.max(axis=1) <= z0 + 15.0 + 1e-6) & (tri_z.min(axis=1) > z0 + 1e-6)
    assert stem_side.any() and np.all(u[stem_side] == 1.0)
    assert np.all(u[tri_z.min(axis=1) >= z0 + 15.0 + 1e-6] == 0.0)   # the cap seen from above
    tp.show_undercut.setChecked(False)
    assert window.viewport.undercut is None


def test_web_field_and_summary_after_a_run(qtbot, window):
    assert window.import_model(earth_dome()), window.messages
    for k, v in COARSE.items():
        window.set_setting(k, v)
    assert window.run_thermoforming()
    wait_for_run(qtbot, window)
    rep = window.project.report
    x, f, fields = window.viewport.sheet
    assert fields["web"].shape == (len(f),)
    web = np.isfinite(fields["web"])
    assert web.sum() == rep["web"]["triangles"]
    assert "undercut" in window.thermo_panel.summary.text()
    assert rep["undercut"]["percent_of_surface"] < 1.0   # a dome is a height field
