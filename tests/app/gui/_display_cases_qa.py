"""VTK viewport cases from the walk-through (Xvfb): run by test_display_qa.py in a
child pytest on an X display, not collected directly (no test_ prefix)."""
from __future__ import annotations

import numpy as np


def test_direction_arrows_point_at_the_model_from_outside_in_their_dip_colour(qtbot, window):
    from fabsim.app.workbench.project import Placement
    from fabsim.app.gui.viewport import REGION_COLOURS, Viewport
    from fabsim.resources import model_path

    assert isinstance(window.viewport, Viewport), "the VTK viewport must be used on an X display"
    window.show()
    qtbot.waitExposed(window)
    assert window.import_model(str(model_path("earth", "earth_sphere.obj")), None, Placement(scale=30.0))
    dirs = [np.array([1.0, 0.0, -0.2]), np.array([-1.0, 0.0, -0.2]), np.array([0.0, 0.0, -1.0])]
    for d in dirs:
        window.add_direction(d)
    vp = window.viewport
    v = window.project.mold.vertices
    c = np.asarray(window.project.mold.bounds).mean(axis=0)
    radius = np.linalg.norm(v - c, axis=1).max()
    assert len(vp.dir_actors) == 3
    for k, (a, d) in enumerate(zip(vp.dir_actors, dirs)):
        d = d / np.linalg.norm(d)
        m = a.GetMatrix()
        tip = np.array(m.MultiplyPoint((1.0, 0.0, 0.0, 1.0))[:3])   # vtkArrowSource's tip
        tail = np.array(m.MultiplyPoint((0.0, 0.0, 0.0, 1.0))[:3])
        # the head is outside the model, on the side the model moves away from, and points along d
        assert np.linalg.norm(tip - c) > radius, (k, np.linalg.norm(tip - c), radius)
        assert (tip - c) @ d < 0 and np.allclose((tip - tail) / np.linalg.norm(tip - tail), d, atol=1e-6)
        assert np.allclose(a.GetProperty().GetColor(), REGION_COLOURS[k])
    # the arrows are drawn: the first dip's colour is on screen
    img = vp.grab_image().astype(int)
    assert (np.abs(img - 255 * REGION_COLOURS[0]).sum(axis=2) < 60).mean() > 0.002


def test_colour_bar_labels_are_legible(qtbot, window):
    window.show()
    qtbot.waitExposed(window)
    vp = window.viewport
    g = np.linspace(-50, 50, 11)
    X, Y = np.meshgrid(g, g)
    x = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    idx = np.arange(X.size).reshape(11, 11)
    f = np.r_[np.c_[idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()],
              np.c_[idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]]
    vp.set_sheet(x, f, {"area_stretch": 1.0 + 1e-7 * np.arange(len(x))})
    bar = vp.bar
    assert bar.GetUnconstrainedFontSize() and bar.GetTitleTextProperty().GetFontSize() >= 12
    lo, hi = bar.GetLookupTable().GetRange()
    assert hi - lo >= 0.01   # a flat sheet: one colour, not its rounding noise


def test_a_machined_mold_is_shaded_with_sharp_edges(qtbot, window, tmp_path):
    """Normals averaged across the dish's 90° rim smeared its shading into streaks; split
    at sharp edges the flat top is one even shade."""
    from tests.molds import dish

    window.show()
    qtbot.waitExposed(window)
    assert window.import_model(str(dish(tmp_path / "dish.stl")))
    vp = window.viewport
    poly = vp.mold_actor.GetMapper().GetInput()
    assert poly.GetNumberOfPoints() > len(window.project.mold.vertices)   # rim vertices split
    # the flat top between the cavity and the rim: an even shade
    m = window.project.mold
    img = vp.grab_image().astype(int)
    h = img.shape[0]
    vals = []
    for ang in np.linspace(0, 2 * np.pi, 24, endpoint=False):
        x, y = vp.world_to_display((21.0 * np.cos(ang), 21.0 * np.sin(ang), float(m.vertices[:, 2].max())))
        vals.append(img[int(round(h - 1 - y)), int(round(x))].mean())
    assert np.ptp(vals) < 25, vals
