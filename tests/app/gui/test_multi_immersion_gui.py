"""Multi-immersion run from the Directions tab (offscreen): the project's
directions through sim/multi_immersion; regions coloured in the viewport and a
pattern thumbnail per dip."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def test_multi_immersion_regions_and_pattern_thumbnails(qtbot, window):
    from fabsim.app.workbench.project import Placement
    from fabsim.resources import model_path

    assert not window.run_multi_immersion() and "Load a model" in window.messages.pop()[1]
    assert window.import_model(str(model_path("spot", "spot_triangulated.obj")), None, Placement(scale=60.0))
    assert not window.run_multi_immersion() and "directions" in window.messages.pop()[1]
    window.workflow_actions["hydrographics"].trigger()
    t = np.radians(10.0)
    window.add_direction([np.cos(t), 0.0, -np.sin(t)])
    window.add_direction([-np.cos(t), 0.0, -np.sin(t)])
    window.hydro_panel.dpi.setValue(30)
    dp = window.directions_panel
    dp.mi_model.setCurrentText("stokes")
    assert window.run_multi_immersion()
    qtbot.waitUntil(lambda: not window.is_running(), timeout=300000)
    qtbot.wait(50)
    assert not window.messages, window.messages
    reg = window.viewport.regions
    assert reg.shape == (len(window.project.mold.faces),) and (reg == 0).any() and (reg == 1).any()
    # +x dip prints the +x side, -x dip the -x side (least stretch where each film lands first)
    c = window.project.mold.vertices[window.project.mold.faces].mean(axis=1)
    assert np.median(c[reg == 0, 0]) > np.median(c[reg == 1, 0])
    assert len(dp.thumb_labels) == 2 and all(not lab.pixmap().isNull() for lab in dp.thumb_labels)
    assert "dip 1" in dp.thumb_labels[0].toolTip() and "2 pattern(s)" in dp.mi_summary.text()
    assert "regions +" in dp.mi_summary.text() and "seam" in dp.mi_summary.text()


def test_a_rotated_model_dips_as_placed(window, monkeypatch):
    """The Model panel's rotation: multi-immersion's directions are relative to the placed
    model (MultiImmersionInputs.rotate_deg), the single dip turns the model by it before
    the Hydrographics panel's pose."""
    from fabsim.app.workbench.project import Placement
    from fabsim.resources import model_path
    from fabsim.sim.model_io import rotation_xyz

    started = []
    monkeypatch.setattr(window, "start_pipeline", lambda kind, run, make=None: started.append((kind, make())) or True)
    assert window.import_model(str(model_path("spot", "spot_triangulated.obj")), None,
                               Placement(scale=60.0, up="y", rotate_deg=(0.0, 0.0, 30.0)))
    window.add_direction([0.0, 0.0, -1.0])
    window.add_direction([1.0, 0.0, -1.0])
    assert window.run_multi_immersion() and not window.messages
    kind, inp = started.pop()
    assert kind == "multi-immersion" and tuple(inp.rotate_deg) == (0.0, 0.0, 30.0) and inp.up == "y"
    assert inp.seam_cost_mm == 1.0 and inp.min_region_area_mm2 == 80.0       # the panel's defaults: the options'
    window.directions_panel.mi_seam_cost.setValue(2.5)
    assert window.run_multi_immersion() and started.pop()[1].seam_cost_mm == 2.5
    inp.validate()
    assert window.run_hydrographics()
    kind, single = started.pop()
    panel_pose = window.hydro_panel.pose()
    want = rotation_xyz(panel_pose[:3]) @ rotation_xyz((0.0, 0.0, 30.0))
    assert np.allclose(rotation_xyz(single.pose[:3]), want) and tuple(single.pose[3:]) == tuple(panel_pose[3:])
