"""What a walk through the application as its users found (offscreen): the step
scrubber kept the chosen colour map's name over another field, a nearly constant
field coloured its rounding noise, a model in other units (the bundled ones are
1-2 units across) loaded as a 2 mm speck without a word, summaries printed raw
floats, the Pattern dock lost its "no pattern yet", the live Drops view was
squeezed into the workflow dock, and the Directions tab clipped its last group."""
from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from tests.app.gui.gui_helpers import COARSE, earth_dome

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _formed_dome(qtbot, window):
    from fabsim.app.workbench.project import Placement

    assert window.import_model(earth_dome(), None, Placement(scale=30.0)), window.messages
    for k, v in COARSE.items():
        window.set_setting(k, v)
    assert window.run_thermoforming()
    qtbot.waitUntil(lambda: not window.is_running(), timeout=120000)
    qtbot.wait(50)
    assert not window.messages, window.messages


def test_scrubbed_steps_keep_the_chosen_colour_map(qtbot, window):
    _formed_dome(qtbot, window)
    tp, pp, vp = window.thermo_panel, window.plot_panel, window.viewport
    tp.field.setCurrentIndex(tp.field.findData("trapped_air"))
    assert vp.field == "trapped_air" and vp.shown_field() == "trapped_air"
    pp.slider.setValue(0)   # a step records only its area stretch: shown so, and said so
    assert vp.field == "trapped_air" and vp.shown_field() == "area_stretch"
    assert "colours: this step's area stretch" in pp.step_label.text()
    pp.slider.setValue(pp.slider.maximum())   # the final state: the chosen map again
    assert vp.shown_field() == "trapped_air" and "colours:" not in pp.step_label.text()
    assert tp.field.currentData() == vp.field
    # the summary's numbers are rounded (the pattern size was a raw float)
    assert not re.search(r"\d\.\d{4,}", tp.summary.text()), tp.summary.text()


def test_colour_range_of_a_nearly_constant_field():
    from fabsim.app.gui.viewport import colour_range

    rng = np.random.default_rng(0)
    flat = 1.0 + 1e-6 * rng.standard_normal(1000)   # the flat sheet before contact
    lo, hi = colour_range(flat)
    assert lo == pytest.approx(flat.min()) and hi - lo >= 0.01   # the noise spans < 0.01 % of the scale
    assert colour_range([1.0, 1.9, np.nan]) == (1.0, 1.9)
    assert colour_range(np.zeros(5)) == (0.0, 0.01) and colour_range([]) == (0.0, 1.0)


def test_a_model_in_other_units_is_pointed_out(window):
    from fabsim.app.workbench.project import Placement

    assert window.import_model(earth_dome(), None, Placement())   # 2 units across, read as mm
    text = window.import_panel.findings.toPlainText()
    assert text.startswith("⚠ only 2 mm across in a 110 mm work area") and "Units or Scale" in text
    assert window.import_model(earth_dome(), None, Placement(units="cm", scale=3.0))
    assert "⚠ only" not in window.import_panel.findings.toPlainText()


def test_pattern_dock_says_when_there_is_no_pattern(window):
    window.pattern_panel.show_image(None)
    assert window.pattern_panel.image.text() == "no pattern yet"


def test_live_drops_view_takes_the_centre_and_pauses_when_left(qtbot, window):
    from fabsim import _core

    _core.set_num_threads(1)
    assert window.centre.currentWidget() is window.viewport
    window.workflow_actions["drops"].trigger()
    live = window.drops_panel.open_live("sessile")
    assert window.centre.currentWidget() is live and live.parent() is window.centre
    live.set_playing(True)
    qtbot.waitUntil(lambda: live.steps() >= 1, timeout=120000)
    window.workflow_actions["thermoforming"].trigger()   # the 3D viewport back; nobody watches: paused
    assert window.centre.currentWidget() is window.viewport and not live.play_button.isChecked()
    window.workflow_actions["drops"].trigger()
    assert window.centre.currentWidget() is live and not window.drops_panel.centre_button.isVisible()
    window.show_centre("viewport")   # as after "Run drops": the button brings the live view back
    window.drops_panel.centre_button.click()
    assert window.centre.currentWidget() is live


def test_directions_tab_scrolls(window):
    from PySide6.QtWidgets import QScrollArea

    tabs = window.workflow_stack.widget(1)
    assert isinstance(tabs.widget(1), QScrollArea) and tabs.widget(1).widget() is window.directions_panel


def test_thumbnails_replaced_leave_nothing_behind_and_carry_the_dip_colour(window, tmp_path):
    """A second show (a reopened project shows them twice) left the first labels drawn."""
    from PIL import Image
    from PySide6.QtWidgets import QLabel

    files = []
    for k in (1, 2):
        f = tmp_path / f"pattern_{k}.png"
        Image.new("RGB", (60, 120), (255, 255, 255)).save(f)
        files.append((k, f))
    dp = window.directions_panel
    dp.show_patterns(files)
    dp.show_patterns(files)
    shown = [lab for lab in dp.findChildren(QLabel) if lab.pixmap() is not None and not lab.pixmap().isNull()]
    assert shown == dp.thumb_labels and len(shown) == 2
    assert "rgb(229,76,63)" in shown[0].styleSheet() and "rgb(63,140,229)" in shown[1].styleSheet()
    assert shown[0].width() == 48 + 6 and shown[0].height() == 96 + 6


def test_plots_follow_the_theme_and_start_as_an_empty_frame(window):
    """The residual and bench plots stayed black in the light theme; the empty residual
    plot showed pyqtgraph's range around 0 (steps −400…400, 'x0.001')."""
    for dark, rgb in ((False, (255, 255, 255)), (True, (0x1e, 0x1f, 0x22))):
        window.set_theme(dark)
        for plot in (window.plot_panel.plot, window.bench_panel.plot):
            assert plot.backgroundBrush().color().getRgb()[:3] == rgb
    (x0, x1), (y0, y1) = window.plot_panel.plot.getViewBox().viewRange()
    assert (x0, x1) == (0, 10) and (y0, y1) == (-8, 0)


def test_print_preview_paints_the_page_at_100_percent_and_small_paper_is_named(qtbot, window, tmp_path):
    """There was no print preview; a paper smaller than the pattern cropped it silently."""
    from PIL import Image
    from PySide6.QtGui import QPageSize
    from PySide6.QtPrintSupport import QPrinter

    from fabsim.app.gui.printing import page_too_small, paint_on_printer

    assert window.print_preview() is None and "no pattern" in window.messages.pop()[1]
    _formed_dome(qtbot, window)
    dlg = window.print_preview()
    assert dlg is not None and dlg.isVisible()
    dlg.close()
    # the film of 150 × 150 mm: fits A4, not A5 (148 mm wide)
    png = tmp_path / "p.png"
    Image.new("RGB", (1772, 1772), (255, 255, 255)).save(png, dpi=(300, 300))
    pr = QPrinter(QPrinter.HighResolution)
    pr.setOutputFormat(QPrinter.PdfFormat)
    pr.setOutputFileName(str(tmp_path / "a4.pdf"))
    pr.setPageSize(QPageSize(QPageSize.A4))
    assert page_too_small(pr, png) is None
    w_mm, h_mm = paint_on_printer(pr, png)
    assert abs(w_mm - 150.0) < 0.1 and (tmp_path / "a4.pdf").stat().st_size > 0
    pr.setPageSize(QPageSize(QPageSize.A5))
    msg = page_too_small(pr, png)
    assert msg and "150.0 × 150.0 mm" in msg and "148.0 × 210.0 mm" in msg and "cropped" in msg


def test_a_recent_project_that_is_gone_leaves_the_list(window, tmp_path):
    from fabsim.app.workbench.project import Placement

    assert window.import_model(earth_dome(), None, Placement(scale=30.0))
    keep, gone = tmp_path / "keep.fabsim", tmp_path / "gone.fabsim"
    assert window.save_as(gone) and window.save_as(keep)
    gone.unlink()
    before = window.project.state()
    action = next(a for a in window.recent_menu.actions() if a.text() == str(gone.resolve()))
    action.trigger()
    assert "no longer there" in window.messages[-1][1] and str(gone.resolve()) in window.messages[-1][1]
    assert window.recent_files() == [str(keep.resolve())]
    assert [a.text() for a in window.recent_menu.actions()] == [str(keep.resolve())]
    assert window.project.state() == before


def test_devices_panel_fits_the_right_column(qtbot, window):
    """A long group title and unwrapped status lines made the Devices panel 447 px wide
    and more once connected: a sideways scroll bar in the 320 px right column, the
    Disconnect button out of sight."""
    p = window.device_panel
    assert p.minimumSizeHint().width() <= 300
    assert p.emulate(20.0)
    qtbot.waitUntil(lambda: p.snapshot["state"] == "ready", timeout=15000)
    p.home_button.click()
    qtbot.waitUntil(lambda: p.snapshot["homed"] and p.snapshot["busy"] is None, timeout=15000)
    qtbot.wait(300)
    assert p.minimumSizeHint().width() <= 300, [(lab.text(), lab.minimumSizeHint().width())
                                                for lab in p.findChildren(type(p.guide))]
    p.shutdown()


def test_the_delta_e_map_has_its_colour_scale(window):
    """The ΔE map (magma) had no scale: a mostly black disc read as 'no print'."""
    from PySide6.QtGui import QColor

    img = window.artist_panel.legend.pixmap().toImage()
    assert img.width() == 100
    lo, hi = QColor(img.pixel(0, 4)), QColor(img.pixel(99, 4))
    assert max(lo.red(), lo.green(), lo.blue()) < 20 and hi.red() > 200   # black (0) … light (20)
