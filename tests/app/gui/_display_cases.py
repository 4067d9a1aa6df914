"""VTK viewport cases: run by test_app_display.py in a child pytest on an X
display (Xvfb), not collected directly (the name does not start with test_)."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPoint, Qt
from PySide6.QtTest import QTest

from tests.app.gui.gui_helpers import earth_dome


def _qt_point(vp, p):
    x, y = vp.world_to_display(p)
    dpr = vp.vtk_widget.devicePixelRatioF() or 1.0
    return QPoint(int(round(x / dpr)), int(round(vp.vtk_widget.height() - y / dpr)))


def test_vtk_viewport_click_adds_drag_moves_undo(qtbot, window):
    from fabsim.app.workbench.project import Placement
    from fabsim.app.gui.viewport import Viewport

    assert isinstance(window.viewport, Viewport), "the VTK viewport must be used on an X display"
    window.resize(1200, 800)
    window.show()
    qtbot.waitExposed(window)
    assert window.import_model(earth_dome(), None, Placement(scale=30.0)), window.messages
    vp = window.viewport
    vp.render()
    v = window.project.mold.vertices
    top = v[np.argmax(v[:, 2])]
    window.vent_panel.edit_mode.setChecked(True)
    assert vp.vent_mode
    pos = _qt_point(vp, top)
    QTest.mouseClick(vp.vtk_widget, Qt.LeftButton, Qt.NoModifier, pos)
    assert len(window.project.vents) == 1
    added = window.project.vents[0].copy()
    assert np.linalg.norm(added - top) < 2.0, added
    # the vent is drawn where it is: vent-coloured pixels at its projection
    img = vp.grab_image()
    x, y = vp.world_to_display(added)
    h = img.shape[0]
    patch = img[int(h - y) - 2:int(h - y) + 3, int(x) - 2:int(x) + 3].reshape(-1, 3).astype(int)
    assert (patch[:, 0] > patch[:, 2] + 60).mean() > 0.5, patch
    # drag it 40 px to the left along the surface
    target = QPoint(pos.x() - 40, pos.y() + 10)
    QTest.mousePress(vp.vtk_widget, Qt.LeftButton, Qt.NoModifier, pos)
    QTest.mouseMove(vp.vtk_widget, QPoint(pos.x() - 20, pos.y() + 5))
    QTest.mouseMove(vp.vtk_widget, target)
    QTest.mouseRelease(vp.vtk_widget, Qt.LeftButton, Qt.NoModifier, target)
    moved = window.project.vents[0].copy()
    assert np.linalg.norm(moved - added) > 3.0
    # on the surface: within 0.5 mm of the mold (what the vents file needs)
    from fabsim.sim.thermoforming.mold_sdf import mold_bvh
    from fabsim.sim.thermoforming.vents import surface_points

    _, _, dist = surface_points(window.project.mold, mold_bvh(v, window.project.mold.faces), moved[None])
    assert dist[0] < 0.5
    assert window.undo_stack.count() == 2
    window.undo_stack.undo()
    assert np.allclose(window.project.vents[0], added)
    window.undo_stack.undo()
    assert window.project.vents == []
    # camera interaction still works when not editing (no vent added)
    window.vent_panel.edit_mode.setChecked(False)
    QTest.mouseClick(vp.vtk_widget, Qt.LeftButton, Qt.NoModifier, pos)
    assert window.project.vents == []


def test_vtk_viewport_sheet_colour_map(qtbot, window):
    """The formed sheet's colour maps (stretch/thickness/attached) draw with a scalar bar."""
    from fabsim.app.workbench.project import Placement

    window.show()
    qtbot.waitExposed(window)
    assert window.import_model(earth_dome(), None, Placement(scale=30.0))
    vp = window.viewport
    g = np.linspace(-50, 50, 21)
    X, Y = np.meshgrid(g, g)
    x = np.c_[X.ravel(), Y.ravel(), np.full(X.size, 35.0)]
    idx = np.arange(X.size).reshape(21, 21)
    f = np.r_[np.c_[idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()],
              np.c_[idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]]
    fields = {"area_stretch": 1 + np.hypot(x[:, 0], x[:, 1]) / 50, "thickness_mm": np.ones(len(x)),
              "attached": (x[:, 0] > 0).astype(float)}
    before = vp.grab_image()
    vp.set_sheet(x, f, fields)
    assert vp.sheet_actor is not None and vp.bar is not None
    for name in ("thickness_mm", "attached", "area_stretch"):
        window.thermo_panel.field.setCurrentIndex(window.thermo_panel.field.findData(name))
        assert vp.field == name and vp.bar.GetTitle()
    after = vp.grab_image()
    assert np.abs(after.astype(int) - before.astype(int)).sum(axis=2).__gt__(30).mean() > 0.1
    window.thermo_panel.show_sheet.setChecked(False)
    assert not vp.sheet_actor.GetVisibility()


def test_vtk_viewport_direction_arrows_add_and_drag(qtbot, window):
    from fabsim.app.workbench.project import Placement

    window.resize(1200, 800)
    window.show()
    qtbot.waitExposed(window)
    assert window.import_model(earth_dome(), None, Placement(scale=30.0))
    window.workflow_actions["hydrographics"].trigger()
    vp = window.viewport
    v = window.project.mold.vertices
    top = v[np.argmax(v[:, 2])]
    window.directions_panel.edit_mode.setChecked(True)
    pos = _qt_point(vp, top)
    QTest.mouseClick(vp.vtk_widget, Qt.LeftButton, Qt.NoModifier, pos)
    assert len(window.project.directions) == 1 and len(vp.dir_actors) == 1
    d0 = window.project.directions[0].copy()
    assert d0[2] < -0.9  # from the top towards the centre: straight down
    window.directions_panel.list.setCurrentRow(0)
    target = QPoint(pos.x() - 60, pos.y() + 20)
    QTest.mousePress(vp.vtk_widget, Qt.LeftButton, Qt.NoModifier, pos)
    QTest.mouseMove(vp.vtk_widget, QPoint(pos.x() - 30, pos.y() + 10))
    QTest.mouseMove(vp.vtk_widget, target)
    QTest.mouseRelease(vp.vtk_widget, Qt.LeftButton, Qt.NoModifier, target)
    d1 = window.project.directions[0].copy()
    assert np.degrees(np.arccos(np.clip(d0 @ d1, -1, 1))) > 10
    window.undo_stack.undo()
    assert np.allclose(window.project.directions[0], d0)


def test_vtk_viewport_per_triangle_map_and_scan_residuals(qtbot, window):
    """Per-triangle fields (air pockets, a scrubbed step's stretch) draw as cell
    colours; a calibration scan draws as residual-coloured points with the posed model."""
    window.show()
    qtbot.waitExposed(window)
    vp = window.viewport
    g = np.linspace(-50, 50, 21)
    X, Y = np.meshgrid(g, g)
    x = np.c_[X.ravel(), Y.ravel(), np.full(X.size, 5.0)]
    idx = np.arange(X.size).reshape(21, 21)
    f = np.r_[np.c_[idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()],
              np.c_[idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]]
    c = x[f].mean(axis=1)
    fields = {"area_stretch": np.ones(len(x)), "trapped_air": (np.hypot(c[:, 0], c[:, 1]) < 20).astype(float)}
    vp.set_sheet(x, f, fields)
    blank = vp.grab_image()
    window.thermo_panel.field.setCurrentIndex(window.thermo_panel.field.findData("trapped_air"))
    assert vp.field == "trapped_air"
    m = vp.sheet_actor.GetMapper()
    assert m.GetScalarModeAsString() == "UseCellData"
    img = vp.grab_image()
    assert np.abs(img.astype(int) - blank.astype(int)).sum(axis=2).__gt__(30).mean() > 0.01
    # the scan: red (large residual) and blue (small) points, grey where NaN
    vp.set_sheet(None, None, None)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-30, 30, (4000, 3))
    res = np.where(pts[:, 0] > 0, 2.0, 0.0)
    res[:400] = np.nan
    box = np.array([[-5, -5, -5], [5, -5, -5], [5, 5, -5], [-5, 5, -5], [0, 0, 5]], float)
    vp.set_scan(pts, res, (box, np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])))
    assert len(vp.scan_actors) == 3
    img = vp.grab_image().astype(int)
    red = (img[..., 0] > img[..., 2] + 80).mean()
    blue = (img[..., 2] > img[..., 0] + 80).mean()
    assert red > 0.002 and blue > 0.002, (red, blue)
    vp.set_scan(None)
    assert vp.scan_actors == []


def test_vtk_viewport_multi_immersion_regions(qtbot, window):
    """Per-face region colours on the (textured) mold, and back to the texture."""
    from fabsim.app.workbench.project import Placement
    from fabsim.app.gui.viewport import REGION_COLOURS

    window.show()
    qtbot.waitExposed(window)
    assert window.import_model(earth_dome(), None, Placement(scale=30.0))
    vp = window.viewport
    textured = vp.grab_image()
    m = window.project.mold
    c = m.vertices[m.faces].mean(axis=1)
    region = np.where(c[:, 0] > 0, 0, 1)
    vp.set_regions(region)
    assert vp.mold_actor.GetTexture() is None and vp.mold_actor.GetMapper().GetScalarModeAsString() == "UseCellData"
    img = vp.grab_image().astype(int)
    red = np.abs(img - 255 * REGION_COLOURS[0]).sum(axis=2) < 90
    blue = np.abs(img - 255 * REGION_COLOURS[1]).sum(axis=2) < 90
    assert red.mean() > 0.01 and blue.mean() > 0.01, (red.mean(), blue.mean())
    vp.set_regions(None)
    assert vp.mold_actor.GetTexture() is not None
    assert np.abs(vp.grab_image().astype(int) - textured.astype(int)).max() < 40


def test_vtk_viewport_undercut_on_the_mold(qtbot, window, tmp_path):
    """The undercut overlay: an inverted cone's side (it faces down) red, none without it."""
    from manifold3d import Manifold

    from tests import molds

    window.show()
    qtbot.waitExposed(window)
    solid = Manifold.cylinder(25.0, 12.0, 15.0, 48)
    assert window.import_model(str(molds.write_stl(solid, tmp_path / "cone.stl"))), window.messages
    vp = window.viewport
    vp.set_sheet(None, None, None)

    def reddish():
        img = vp.grab_image().astype(int)
        return float(((img[..., 0] > img[..., 1] + 80) & (img[..., 0] > img[..., 2] + 80)).mean())

    before = reddish()
    window.thermo_panel.show_undercut.setChecked(True)
    assert vp.mold_actor.GetMapper().GetScalarModeAsString() == "UseCellData"
    with_undercut = reddish()
    window.thermo_panel.show_undercut.setChecked(False)
    assert with_undercut > before + 0.002, (before, with_undercut)
    assert reddish() == before


def test_vtk_viewport_shows_the_base_cut_plane(window, tmp_path):
    """A ragged scan cut on import: a translucent plane lies in its cap (z = 0)."""
    from fabsim.app.gui.viewport import Viewport
    from fabsim.app.workbench.project import Placement
    from tests.app.gui.test_base_cut_gui import _ragged

    assert isinstance(window.viewport, Viewport)
    assert window.import_model(_ragged(tmp_path / "scan.stl"), None, Placement()), window.messages
    a = window.viewport.cut_actor
    assert a is not None and a.GetProperty().GetOpacity() < 1
    lo, hi = np.reshape(a.GetBounds(), (3, 2)).T
    assert abs(lo[2]) < 1e-9 and abs(hi[2]) < 1e-9 and hi[0] - lo[0] > 60.0
