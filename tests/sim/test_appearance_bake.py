"""The predicted appearance baked per texel (sim/appearance_bake.py), CIEDE2000
(sim/colour_difference.py) and the side-by-side image (sim/appearance_images.py),
against constructed references and Sharma, Wu & Dalal's published test data."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from fabsim.sim.appearance_bake import (UV_SOURCE_ATLAS, UV_SOURCE_MODEL, bake_appearance, face_atlas_uv,
                                        texel_map)
from fabsim.sim.appearance_images import write_appearance_images
from fabsim.sim.colour_difference import ciede2000, delta_e_srgb, delta_e_stats
from fabsim.sim.model_io import MoldMesh

# Sharma, Wu & Dalal (2005), "The CIEDE2000 color-difference formula: implementation
# notes, supplementary test data and mathematical observations", Table 1: L1 a1 b1, L2 a2 b2, ΔE00
SHARMA = [
    (50.0, 2.6772, -79.7751, 50.0, 0.0, -82.7485, 2.0425),
    (50.0, 3.1571, -77.2803, 50.0, 0.0, -82.7485, 2.8615),
    (50.0, 2.8361, -74.0200, 50.0, 0.0, -82.7485, 3.4412),
    (50.0, -1.3802, -84.2814, 50.0, 0.0, -82.7485, 1.0000),
    (50.0, -1.1848, -84.8006, 50.0, 0.0, -82.7485, 1.0000),
    (50.0, -0.9009, -85.5211, 50.0, 0.0, -82.7485, 1.0000),
    (50.0, 0.0, 0.0, 50.0, -1.0, 2.0, 2.3669),
    (50.0, -1.0, 2.0, 50.0, 0.0, 0.0, 2.3669),
    (50.0, 2.4900, -0.0010, 50.0, -2.4900, 0.0009, 7.1792),
    (50.0, 2.4900, -0.0010, 50.0, -2.4900, 0.0010, 7.1792),
    (50.0, 2.4900, -0.0010, 50.0, -2.4900, 0.0011, 7.2195),
    (50.0, 2.4900, -0.0010, 50.0, -2.4900, 0.0012, 7.2195),
    (50.0, -0.0010, 2.4900, 50.0, 0.0009, -2.4900, 4.8045),
    (50.0, -0.0010, 2.4900, 50.0, 0.0010, -2.4900, 4.8045),
    (50.0, -0.0010, 2.4900, 50.0, 0.0011, -2.4900, 4.7461),
    (50.0, 2.5, 0.0, 50.0, 0.0, -2.5, 4.3065),
    (50.0, 2.5, 0.0, 73.0, 25.0, -18.0, 27.1492),
    (50.0, 2.5, 0.0, 61.0, -5.0, 29.0, 22.8977),
    (50.0, 2.5, 0.0, 56.0, -27.0, -3.0, 31.9030),
    (50.0, 2.5, 0.0, 58.0, 24.0, 15.0, 19.4535),
    (50.0, 2.5, 0.0, 50.0, 3.1736, 0.5854, 1.0000),
    (50.0, 2.5, 0.0, 50.0, 3.2972, 0.0, 1.0000),
    (50.0, 2.5, 0.0, 50.0, 1.8634, 0.5757, 1.0000),
    (50.0, 2.5, 0.0, 50.0, 3.2592, 0.3350, 1.0000),
    (60.2574, -34.0099, 36.2677, 60.4626, -34.1751, 39.4387, 1.2644),
    (63.0109, -31.0961, -5.8663, 62.8187, -29.7946, -4.0864, 1.2630),
    (61.2901, 3.7196, -5.3901, 61.4292, 2.2480, -4.9620, 1.8731),
    (35.0831, -44.1164, 3.7933, 35.0232, -40.0716, 1.5901, 1.8645),
    (22.7233, 20.0904, -46.6940, 23.0331, 14.9730, -42.5619, 2.0373),
    (36.4612, 47.8580, 18.3852, 36.2715, 50.5065, 21.2231, 1.4146),
    (90.8027, -2.0831, 1.4410, 91.1528, -1.6435, 0.0447, 1.4441),
    (90.9257, -0.5406, -0.9208, 88.6381, -0.8985, -0.7239, 1.5381),
    (6.7747, -0.2908, -2.4247, 5.8714, -0.0985, -2.2286, 0.6377),
    (2.0776, 0.0795, -1.1350, 0.9033, -0.0636, -0.5514, 0.9082),
]


def test_ciede2000_matches_sharmas_published_pairs():
    t = np.array(SHARMA)
    got = ciede2000(t[:, 0:3], t[:, 3:6])
    assert np.max(np.abs(got - t[:, 6])) < 1e-4, np.c_[got, t[:, 6]]


def test_delta_e_of_equal_colours_is_zero_and_white_black_is_100():
    rgb = np.random.default_rng(1).random((50, 3))
    assert np.max(delta_e_srgb(rgb, rgb)) < 1e-9
    assert delta_e_srgb(np.ones(3), np.zeros(3)) == pytest.approx(100.0, abs=1e-3)  # L* 100 vs 0, neutral


def test_stats_count_the_shares_above_2_and_5_on_a_constructed_difference():
    # 1000 samples: 600 at 1, 250 at 3, 150 at 8, and NaN (not compared) left out
    de = np.r_[np.full(600, 1.0), np.full(250, 3.0), np.full(150, 8.0), np.full(77, np.nan)]
    s = delta_e_stats(de.reshape(-1, 1))
    assert s["samples"] == 1000
    assert s["share_above_2"] == pytest.approx(0.40) and s["share_above_5"] == pytest.approx(0.15)
    assert s["mean"] == pytest.approx(0.6 + 0.75 + 1.2) and s["max"] == 8.0 and s["median"] == 1.0
    edges, counts = s["histogram"]["edges"], s["histogram"]["counts"]
    assert sum(counts) == 1000 and edges[-1] is None            # the last bin is open
    assert counts[edges.index(1.0)] == 600 and counts[edges.index(3.0)] == 250 and counts[edges.index(5.0)] == 150
    assert delta_e_stats(np.full(3, np.nan))["mean"] is None


def _plane(texture=None, vertex_colors=None, size_mm=10.0):
    """A flat square (z = 0) of two triangles, UV = xy / size (identity texture map)."""
    v = np.array([[0, 0, 0], [size_mm, 0, 0], [size_mm, size_mm, 0], [0, size_mm, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    uv = None if texture is None else np.ascontiguousarray(v[f][:, :, :2] / size_mm)
    return MoldMesh(vertices=v, faces=f, corner_uv=uv, texture=texture, vertex_colors=vertex_colors,
                    projection=None, source="plane", open_base_loops=0, capped_faces=np.zeros(2, bool), genus=0,
                    colour_source="uv-texture" if texture is not None else "vertex-colors")


def _stripes(h=48, w=64):
    img = np.zeros((h, w, 3), np.uint8)
    img[:, :, 0] = (np.arange(w) * 4)[None, :]
    img[:, :, 1] = (np.arange(h) * 5)[:, None]
    img[::6, :, 2] = 255
    return img


def test_identity_mapping_on_a_plane_gives_delta_e_zero_at_texture_resolution():
    tex = _stripes()
    mold = _plane(tex)
    tm = texel_map(mold)
    assert tm.face.shape == tex.shape[:2] and tm.uv_source == UV_SOURCE_MODEL and np.all(tm.face >= 0)
    # texel (row j, col i) lies at x = (i+0.5)/W·10, y = (1-(j+0.5)/H)·10 mm (row 0 = v = 1)
    j, i = 5, 7
    assert np.allclose(tm.point[j, i], [(i + 0.5) / 64 * 10, (1 - (j + 0.5) / 48) * 10, 0.0])
    # colour carried by a sheet that lies flat on it: each texel's own colour at its point
    pts = tm.point.reshape(-1, 3)
    bake = bake_appearance(mold, pts, tex.reshape(-1, 3) / 255.0)
    assert np.array_equal(bake.target, tex) and np.array_equal(bake.predicted, tex)
    assert bake.stats["reached_fraction"] == 1.0 and bake.stats["delta_e"]["max"] < 1e-6
    assert bake.stats["bake_texels"] == [64, 48]


def test_a_known_fade_and_an_unreached_half_show_in_the_stats():
    tex = np.full((32, 32, 3), (200, 40, 40), np.uint8)
    mold = _plane(tex)
    pts = texel_map(mold).point.reshape(-1, 3)
    left = pts[:, 0] < 5.0                      # only the left half gets colour
    faded = np.array([220, 140, 140]) / 255.0  # a lighter red everywhere it arrived
    bake = bake_appearance(mold, pts[left], np.tile(faded, (int(left.sum()), 1)), reach_mm=0.1)
    expect = float(delta_e_srgb(tex[0, 0] / 255.0, faded))
    s = bake.stats
    assert s["reached_fraction"] == pytest.approx(0.5)
    assert s["delta_e"]["mean"] == pytest.approx(expect, rel=1e-9) and expect > 5
    assert s["delta_e"]["share_above_5"] == 1.0
    assert np.all(bake.predicted[:, 16:] == (89, 89, 97))   # the bare object where nothing arrived


def test_a_vertex_coloured_model_is_baked_into_a_face_atlas():
    vc = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]], np.uint8)
    mold = _plane(vertex_colors=vc)
    tm = texel_map(mold)
    assert tm.uv_source == UV_SOURCE_ATLAS
    # both faces have texels, each texel's point lies in its face, barycentrics sum to 1
    assert set(np.unique(tm.face)) >= {0, 1}
    on = tm.face >= 0
    assert np.allclose(tm.bary[on].sum(axis=1), 1.0) and np.all(tm.bary[on] >= -1e-9)
    bake = bake_appearance(mold, tm.point[on], np.einsum("kc,kcd->kd", tm.bary[on], vc[mold.faces[tm.face[on]]] / 255.0))
    assert bake.stats["delta_e"]["max"] < 1e-6


def test_face_atlas_gives_every_face_its_own_cell_half():
    uv, side = face_atlas_uv(7, max_side=64)
    assert uv.shape == (7, 3, 2) and side % 4 == 0 and uv.min() >= 0 and uv.max() <= 1
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    areas = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert np.allclose(areas, areas[0]) and areas.sum() <= 1.0


def test_side_by_side_image_has_three_panels_and_the_predicted_texture(tmp_path):
    tex = _stripes()
    mold = _plane(tex)
    pts = texel_map(mold).point.reshape(-1, 3)
    bake = bake_appearance(mold, pts, tex.reshape(-1, 3) / 255.0)
    names = write_appearance_images(tmp_path, bake, "plane")
    assert names == ["side_by_side.png", "predicted_texture.png"]
    with Image.open(tmp_path / "side_by_side.png") as im:
        assert im.width > 3 * 64 and im.height > 48
    with Image.open(tmp_path / "predicted_texture.png") as im:
        assert im.size == (64, 48)


def test_a_thermoforming_run_bakes_its_appearance_into_the_molds_texture_space(tmp_path):
    """The earth dome (UV texture): the report's `appearance` and side_by_side.png; the
    dome's top, where the sheet barely stretches, is printed close to the target."""
    import json

    from fabsim.resources import model_path
    from fabsim.sim.thermoforming.inputs import ThermoformInputs
    from fabsim.sim.thermoforming.pipeline import run_thermoform

    inputs = ThermoformInputs(mold_path=str(model_path("earth", "earth_north_dome.obj")), scale=30.0,
                              max_area_mm2=16.0, pressure_steps=4, hold_steps=2, dpi=50, preview=False)
    run_thermoform(inputs, tmp_path / "out")
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    app = rep["appearance"]
    assert {"side_by_side.png", "predicted_texture.png"} <= set(rep["files"])
    assert app["uv_source"] == UV_SOURCE_MODEL and app["reached_fraction"] > 0.5
    de = app["delta_e"]
    assert de["samples"] == app["texels_reached"] and sum(de["histogram"]["counts"]) == de["samples"]
    assert 0 <= de["share_above_5"] <= de["share_above_2"] <= 1 and de["median"] < de["p95"] <= de["max"]
    with Image.open(tmp_path / "out" / "predicted_texture.png") as im:
        assert list(im.size) == app["bake_texels"]
