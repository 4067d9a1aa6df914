"""Multi-immersion directions (offscreen): "Choose automatically" runs
sim/auto_directions.choose_directions in the worker, replaces the project's
directions in one undoable step and colours each model face by its dip."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def test_choose_directions_automatically_colours_the_regions(qtbot, window):
    from fabsim.app.workbench.project import Placement
    from fabsim.resources import model_path

    assert window.import_model(str(model_path("spot", "spot_triangulated.obj")), None, Placement(scale=60.0))
    window.workflow_actions["hydrographics"].trigger()
    window.add_direction([0.0, 0.0, -1.0])   # a hand-made one, replaced by the choice
    dp = window.directions_panel
    dp.auto_n.setValue(2)
    dp.auto_candidates.setValue(0)           # the hand choice only (±x, ±y, -z): five fast dips
    progress = []
    assert window.choose_directions_automatically(dp.auto_n.value(), dp.auto_candidates.value())
    window.worker.progressed.connect(lambda f, m: progress.append(f))
    assert not dp.auto_button.isEnabled() and not dp.mi_run.isEnabled()   # one job at a time
    qtbot.waitUntil(lambda: not window.is_running(), timeout=180000)
    qtbot.wait(50)
    assert not window.messages, window.messages
    d = np.array(window.project.directions)
    assert d.shape == (2, 3) and np.allclose(np.linalg.norm(d, axis=1), 1.0) and (d[:, 2] < 0).all()
    reg = window.viewport.regions
    F = len(window.project.mold.faces)
    assert reg.shape == (F,) and set(np.unique(reg)) <= {-1, 0, 1} and (reg >= 0).mean() > 0.9
    assert (reg == 0).any() and (reg == 1).any()   # both dips print a part
    assert "dips in order" in dp.auto_summary.text() and dp.list.count() == 2 and progress
    # one undo step brings the hand-made direction back, and the stale regions go
    window.undo_stack.undo()
    assert len(window.project.directions) == 1 and np.allclose(window.project.directions[0], [0, 0, -1])
    assert window.viewport.regions is None
    # a rotated placement: the choice runs, its directions relative to the placed model
    assert window.change_placement(Placement(scale=60.0, rotate_deg=(0.0, 0.0, 30.0)))
    assert window.choose_directions_automatically(2, 0)
    qtbot.waitUntil(lambda: not window.is_running(), timeout=300000)
    qtbot.wait(50)
    assert not window.messages, window.messages
    d = np.array(window.project.directions)
    assert d.shape == (2, 3) and (d[:, 2] < 0).all()
