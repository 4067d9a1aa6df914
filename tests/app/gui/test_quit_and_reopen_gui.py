"""Quitting and reopening (offscreen), as a user does: unsaved changes ask Save /
Discard / Cancel, and Save writes the project before the window closes (Cancel keeps
it open); a reopened project's Model and Texture fields show the files as they were
chosen, not the temporary folder the project was unpacked to, and it still forms from
its own copies when the originals are gone."""
from __future__ import annotations

import json
import os
import shutil
import zipfile
from contextlib import contextmanager
from pathlib import Path

import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from PySide6.QtCore import Qt, QTimer  # noqa: E402
from PySide6.QtWidgets import QApplication, QMessageBox  # noqa: E402

from fabsim.resources import model_path  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _answer_the_question(seen: list, button):
    """Click `button` of the message box once it is up (the question blocks until answered)."""
    def click():
        box = QApplication.activeModalWidget()
        if not isinstance(box, QMessageBox):
            QTimer.singleShot(20, click)
            return
        seen.append({b: box.button(b) is not None for b in (QMessageBox.Save, QMessageBox.Discard, QMessageBox.Cancel)})
        (box.button(button) or box.button(QMessageBox.Cancel)).click()   # (no such button: the test fails, not hangs)
    QTimer.singleShot(0, click)


@contextmanager
def asking(window, qtbot):
    """The window with the confirmation on (the tests' conftest turns it off) and an unsaved
    edit; at the end (pass or fail) nothing unsaved, the confirmation off: pytest-qt closes
    the window before any fixture's teardown, and a question then would wait for ever."""
    os.environ.pop("FABSIM_GUI_NO_CONFIRM", None)
    try:
        window.show()
        qtbot.waitExposed(window)
        window.set_setting("friction", 0.75)
        assert window.project.dirty
        yield window
    finally:
        window.project.dirty = False
        os.environ["FABSIM_GUI_NO_CONFIRM"] = "1"


def test_quit_offers_save_and_saves(window, qtbot, monkeypatch, tmp_path):
    from fabsim.app.gui import window as window_module

    target = tmp_path / "kept.fabsim"
    monkeypatch.setattr(window_module.QFileDialog, "getSaveFileName", lambda *a, **k: (str(target), ""))
    seen = []
    with asking(window, qtbot):
        _answer_the_question(seen, QMessageBox.Cancel)
        window.close()
        assert seen == [{QMessageBox.Save: True, QMessageBox.Discard: True, QMessageBox.Cancel: True}]
        assert window.isVisible() and not target.exists()   # Cancel: still open, nothing written
        _answer_the_question(seen, QMessageBox.Save)
        window.close()
        assert not window.isVisible()
    with zipfile.ZipFile(target) as z:
        m = json.loads(z.read("manifest.json"))
    assert m["thermoform"]["friction"] == pytest.approx(0.75)


def test_a_cancelled_save_dialog_keeps_the_window(window, qtbot, monkeypatch):
    from fabsim.app.gui import window as window_module

    monkeypatch.setattr(window_module.QFileDialog, "getSaveFileName", lambda *a, **k: ("", ""))
    with asking(window, qtbot):
        _answer_the_question([], QMessageBox.Save)
        window.close()
        assert window.isVisible() and window.project.dirty


def test_reopened_fields_show_the_original_files(window, qtbot, tmp_path):
    from fabsim.app.workbench.project import Placement

    folder = tmp_path / "models"
    folder.mkdir()
    spot = shutil.copy(model_path("spot", "spot_triangulated.obj"), folder / "spot.obj")
    tex = shutil.copy(model_path("spot", "spot_texture.png"), folder / "spot.png")
    assert window.import_model(str(spot), str(tex), Placement(scale=34.926)), window.messages
    saved = tmp_path / "spot.fabsim"
    assert window.save_as(saved)
    shutil.rmtree(folder)   # the originals are gone: the project holds its copies
    assert window.open_project(saved), window.messages
    panel, p = window.import_panel, window.project
    assert panel.model_edit.text() == str(spot) and panel.texture_edit.text() == str(tex)
    assert p.model_path != str(spot) and p.texture_path != str(tex)   # the runs read the copies
    # a placement change and a reload still read the copies, and the fields stay
    panel.off[1].lineEdit().selectAll()
    qtbot.keyClicks(panel.off[1].lineEdit(), "4")
    qtbot.mouseClick(panel.place_button, Qt.LeftButton)
    assert not window.messages, window.messages
    assert p.placement.offset_mm[1] == pytest.approx(4.0) and p.mold.texture is not None
    qtbot.mouseClick(panel.load_button, Qt.LeftButton)
    assert not window.messages, window.messages
    assert panel.model_edit.text() == str(spot) and panel.texture_edit.text() == str(tex)
    assert p.mold.texture is not None
    # saved again: the manifest still names the originals
    again = tmp_path / "again.fabsim"
    assert window.save_as(again)
    with zipfile.ZipFile(again) as z:
        model = json.loads(z.read("manifest.json"))["model"]
    assert model["original_path"] == str(spot) and model["original_texture"] == str(tex)


def test_the_makefile_and_readme_name_every_xcb_package_qt_needs():
    from fabsim.app.gui import xvfb

    root = Path(__file__).resolve().parents[3]
    make = next(line for line in (root / "Makefile").read_text().splitlines() if line.startswith("XVFB_PKGS"))
    readme = " ".join((root / "README.md").read_text().split())
    for pkg in ("xvfb", "libxcb-icccm4", "libxcb-keysyms1", "libxcb-cursor0"):
        assert pkg in make.split() and pkg in readme and pkg in xvfb.__doc__.replace("\n", " ")
