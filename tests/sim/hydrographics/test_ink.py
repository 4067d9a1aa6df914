"""Ink thickness (thesis §3.3.4): Δh = 0.05·t mm from the pattern's CMYK, the
second (viscous) pass, and its effect: inked film is thicker, so stiffer, so it
stretches less and the computed pattern comes out larger (Fig 3.9: without the
ink the pattern is too small)."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from fabsim.resources import model_path
from fabsim.sim.hydrographics.pixel_map import LANDED, PixelGrid
from fabsim.sim.hydrographics.film_colours import ink_thickness_field
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pipeline import hydrograph


def test_delta_h_from_cmyk():
    g = PixelGrid(rows=1, cols=4, px=1.0, origin=(0.0, 0.0))
    # white, black (K=1), cyan (C=1), 50 % grey (K=0.5): t = 0, 1, 1, 0.5
    img = np.array([[[255, 255, 255], [0, 0, 0], [0, 255, 255], [128, 128, 128]]], dtype=np.uint8)
    h0_at, stats = ink_thickness_field(img, g, 0.5)
    h = h0_at(np.array([[0.5, 0.5], [1.5, 0.5], [2.5, 0.5], [3.5, 0.5], [-3.0, 0.5]]))
    assert np.allclose(h, [0.5, 0.55, 0.55, 0.5 + 0.05 * (1 - 128 / 255), 0.5])
    assert stats["delta_h_max_mm"] == pytest.approx(0.05) and not stats["blank"]


def _polar(res):
    c = 0.5 * (res.mold.bounds[0] + res.mold.bounds[1])
    v = res.landed_point - c
    with np.errstate(invalid="ignore"):
        return np.degrees(np.arccos(np.clip(-v[..., 2] / np.linalg.norm(v, axis=-1), -1, 1)))


def _film_radius_at(res, polar_deg):
    """Film x (along the centre row) whose particle lands at the given polar angle."""
    row = res.shape[0] // 2
    pl = _polar(res)[row]
    x = res.origin_xy[0] + (np.arange(res.shape[1]) + 0.5) * res.pixel_mm
    sel = (res.status[row] == LANDED) & (x > 0) & (pl < 100)
    return float(np.interp(polar_deg, pl[sel], x[sel]))


def test_ink_pass_makes_the_pattern_larger(tmp_path):
    tex = np.full((64, 128, 3), 255, np.uint8)
    tex[:32] = 0  # northern hemisphere black: the film's centre carries full K
    Image.fromarray(tex).save(tmp_path / "half.png")
    common = dict(model_path=str(model_path("earth", "earth_sphere.obj")), texture_path=str(tmp_path / "half.png"),
                  scale=40.0, pose=(180, 0, 0, 0, 0, 0), dpi=10, depth_step_mm=2.0, contour_edge_mm=2.0,
                  film_model="viscous", preview=False)
    ink = hydrograph(HydrographInputs(**common))
    plain = hydrograph(HydrographInputs(ink_thickness=False, **common))
    rep = ink.report.data
    assert rep["film_model"]["passes"] == ["stokes", "viscous"]
    assert "ink_thickness" in rep["operators"]["used"] and rep["ink"]["delta_h_max_mm"] == pytest.approx(0.05)
    assert "ink_thickness" in plain.report.data["operators"]["left_out"]
    assert plain.report.data["film_model"]["passes"] == ["viscous"]
    # no Stokes pass: one part, the whole dip, nothing measured against the Stokes limit
    (part,) = plain.report.data["film_model"]["parts"]
    assert part["model"] == "viscous" and part["stokes_stretch_rate_max"] is None and part["depth_mm"][0] == 0.0
    # the stiffer inked centre stretches less: a latitude reaches farther out on the film
    for lat in (60.0, 85.0):
        assert _film_radius_at(ink, lat) > _film_radius_at(plain, lat) + 0.02
    both = (ink.status == LANDED) & (plain.status == LANDED)
    d = np.linalg.norm(ink.landed_point[both] - plain.landed_point[both], axis=1)
    assert 0.02 < np.median(d) < 2.0


def test_no_ink_pass_on_a_blank_pattern(tmp_path):
    import trimesh

    p = tmp_path / "box.stl"
    trimesh.creation.box((40.0, 30.0, 20.0)).export(p)
    r = hydrograph(HydrographInputs(model_path=str(p), film_model="viscous", dpi=10, depth_step_mm=2.0,
                                    contour_edge_mm=2.0, preview=False))
    rep = r.report.data
    assert rep["film_model"]["passes"] == ["viscous"]
    assert "blank" in rep["operators"]["left_out"]["ink_thickness"]
