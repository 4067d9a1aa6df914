"""undercut.png and web.png (sim/thermoforming/map_images.py): the map's
colour shows where the map says, and nowhere on a mold or sheet without it."""
from __future__ import annotations

import numpy as np
from manifold3d import Manifold
from PIL import Image

from tests import molds
from tests.sheet_grids import two_layers
from fabsim.sim.thermoforming.map_images import render_undercut_png, render_web_png
from fabsim.sim.thermoforming.undercut import undercut_map
from fabsim.sim.thermoforming.webs import web_map


def red_fraction(img: np.ndarray) -> float:
    a = img.astype(int)
    return float(((a[..., 0] > 150) & (a[..., 1] < 90) & (a[..., 2] < 90)).mean())


def warm_fraction(img: np.ndarray) -> float:
    """yellow to red: much more red than blue"""
    a = img.astype(int)
    return float(((a[..., 0] > 150) & (a[..., 2] < 90)).mean())


def mesh(solid):
    tm = molds.to_trimesh(solid)
    v = np.asarray(tm.vertices, float)
    v[:, 2] -= v[:, 2].min()
    return v, np.asarray(tm.faces, np.int32)


def test_undercut_png_is_red_under_a_mushroom_cap_and_not_on_a_dome(tmp_path):
    v, f = mesh(Manifold.cylinder(16.0, 6.0, 6.0, 48) + Manifold.cylinder(8.0, 15.0, 15.0, 48).translate((0, 0, 15)))
    render_undercut_png(tmp_path / "u.png", v, f, undercut_map(v, f))
    img = np.asarray(Image.open(tmp_path / "u.png").convert("RGB"))
    w = img.shape[1]
    # the right panel looks from below: the cap's underside and the stem fill much of it
    assert red_fraction(img[:, w // 2:]) > 0.02
    v, f = mesh(molds.hemisphere_solid())
    render_undercut_png(tmp_path / "d.png", v, f, undercut_map(v, f))
    assert red_fraction(np.asarray(Image.open(tmp_path / "d.png").convert("RGB"))) == 0.0


def test_web_png_shows_the_web_and_nothing_without_one(tmp_path):
    x, rest, f, _ = two_layers(1.0, h=0.5)
    none = np.zeros(len(x), bool)
    render_web_png(tmp_path / "w.png", None, None, x, f, none, web_map(x, rest, f, none, 1.0))
    assert warm_fraction(np.asarray(Image.open(tmp_path / "w.png").convert("RGB"))) > 0.01
    far, rest, f, _ = two_layers(3.0, h=0.5)
    render_web_png(tmp_path / "n.png", None, None, far, f, none, web_map(far, rest, f, none, 1.0))
    assert warm_fraction(np.asarray(Image.open(tmp_path / "n.png").convert("RGB"))) == 0.0
