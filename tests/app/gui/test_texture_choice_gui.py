"""The import panel's texture (offscreen), as a user drives it: the Texture "…" button's
dialog opens in the model's folder; the texture chosen survives Apply placement (one
undoable step with the placement); another model loaded does not keep the previous
model's texture, and the log says so; a texture chosen for the next model goes with it."""
from __future__ import annotations

import shutil

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtWidgets import QPushButton  # noqa: E402

from fabsim.resources import model_path  # noqa: E402
from fabsim.sim.model_io import read_texture  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

SPOT = str(model_path("spot", "spot_triangulated.obj"))
BOB = str(model_path("bob", "bob_tri.obj"))
BOB_OWN = str(model_path("bob", "bob_diffuse.png"))


class FileDialog:
    """Stands in for QFileDialog.getOpenFileName: answers `answer`, records where it opened."""

    def __init__(self):
        self.answer, self.opened_in = "", []

    def __call__(self, parent, caption, directory="", filters=""):
        self.opened_in.append((caption, directory))
        return self.answer, filters


@pytest.fixture
def dialog(monkeypatch):
    from fabsim.app.gui import panels

    d = FileDialog()
    monkeypatch.setattr(panels.QFileDialog, "getOpenFileName", d)
    return d


def _browse_button(edit):
    """The "…" button beside a path field (path_row: the field and its button in one row)."""
    def rows(lay):
        yield lay
        for i in range(lay.count()):
            if lay.itemAt(i).layout() is not None:
                yield from rows(lay.itemAt(i).layout())
    for row in rows(edit.parentWidget().layout()):
        if row.indexOf(edit) >= 0:
            return next(row.itemAt(j).widget() for j in range(row.count())
                        if isinstance(row.itemAt(j).widget(), QPushButton))
    raise AssertionError("no browse button beside the field")


def _type(qtbot, edit, text):
    edit.selectAll()
    qtbot.keyClick(edit, Qt.Key_Delete)
    qtbot.keyClicks(edit, text)


def _load(qtbot, window, path, scale="34"):
    panel = window.import_panel
    _type(qtbot, panel.model_edit, path)
    panel.scale.lineEdit().selectAll()
    qtbot.keyClicks(panel.scale.lineEdit(), scale)
    qtbot.mouseClick(panel.load_button, Qt.LeftButton)
    assert not window.messages, window.messages


def _texture_is(mold, path):
    return mold.texture is not None and np.array_equal(mold.texture, read_texture(path))


def test_a_chosen_texture_survives_apply_placement_and_undoes(window, qtbot, dialog, tmp_path):
    panel = window.import_panel
    _load(qtbot, window, SPOT)
    assert window.project.mold.texture is None   # Spot's OBJ names no texture
    chosen = shutil.copy(BOB_OWN, tmp_path / "painted.png")
    dialog.answer = str(chosen)
    qtbot.mouseClick(_browse_button(panel.texture_edit), Qt.LeftButton)
    assert dialog.opened_in[-1] == ("Texture", str(model_path("spot", "spot_triangulated.obj").parent))
    assert panel.texture_edit.text() == str(chosen)
    panel.off[0].lineEdit().selectAll()
    qtbot.keyClicks(panel.off[0].lineEdit(), "5")
    qtbot.mouseClick(panel.place_button, Qt.LeftButton)
    assert not window.messages, window.messages
    p = window.project
    assert p.texture_path == str(chosen) and panel.texture_edit.text() == str(chosen)
    assert p.placement.offset_mm[0] == pytest.approx(5.0)
    assert _texture_is(p.mold, chosen) and p.mold.colour_source == "uv-texture"
    assert p.thermoform_inputs().texture_path == str(chosen)   # what a run forms it with
    window.undo_stack.undo()   # one step: the placement and its texture
    assert panel.texture_edit.text() == "" and p.mold.texture is None
    assert p.placement.offset_mm[0] == pytest.approx(0.0)
    window.undo_stack.redo()
    assert panel.texture_edit.text() == str(chosen) and _texture_is(p.mold, chosen)


def test_another_model_does_not_keep_the_previous_texture(window, qtbot, dialog, tmp_path):
    panel = window.import_panel
    _load(qtbot, window, SPOT)
    spot_tex = str(model_path("spot", "spot_texture.png"))
    dialog.answer = spot_tex
    qtbot.mouseClick(_browse_button(panel.texture_edit), Qt.LeftButton)
    qtbot.mouseClick(panel.place_button, Qt.LeftButton)
    assert window.project.texture_path == spot_tex
    _load(qtbot, window, BOB, scale="32")
    p = window.project
    assert p.model_path == BOB and p.texture_path is None
    assert panel.texture_edit.text() == ""   # the field shows "(the model's own texture)"
    assert _texture_is(p.mold, BOB_OWN)      # Bob's own, not Spot's
    assert "was the previous model's" in window.log_panel.toPlainText()   # and the log says so
    # a texture chosen for the next model (after the last load) goes with it
    chosen = shutil.copy(spot_tex, tmp_path / "for_spot.png")
    _type(qtbot, panel.model_edit, SPOT)
    dialog.answer = str(chosen)
    qtbot.mouseClick(_browse_button(panel.texture_edit), Qt.LeftButton)
    assert dialog.opened_in[-1][1] == str(model_path("spot", "spot_texture.png").parent)
    qtbot.mouseClick(panel.load_button, Qt.LeftButton)
    assert p.model_path == SPOT and p.texture_path == str(chosen) and _texture_is(p.mold, chosen)

