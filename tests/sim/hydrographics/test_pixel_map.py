"""The pixel map φ (§3.3.6): a tracked lattice interpolated to the printer
pixels against the thesis' one particle per pixel, on the Ø80 mm sphere dipped
north pole first (strong stretch and a seam on its southern half)."""
from __future__ import annotations

import numpy as np
import pytest

from fabsim import _core
from fabsim.resources import model_path
from fabsim.sim.hydrographics.pixel_map import LANDED, Lattice, PixelGrid, stretch_on_grid
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pipeline import hydrograph

# lattice spacing 1.5 mm is 2.4 pixels at 40 dpi: the interpolation is exercised
SPHERE = dict(film_model="stokes", scale=40.0, pose=(180, 0, 0, 0, 0, 0), dpi=40, depth_step_mm=1.0, preview=False)


@pytest.fixture(scope="module")
def maps():
    path = str(model_path("earth", "earth_sphere.obj"))
    per = hydrograph(HydrographInputs(model_path=path, pixel_map="particles", **SPHERE))
    lat = {sp: hydrograph(HydrographInputs(model_path=path, pixel_map="lattice", track_spacing_mm=sp, **SPHERE))
           for sp in (1.5, 0.75)}
    return per, lat


def _diff(lat, per):
    a, b = lat.status == LANDED, per.status == LANDED
    both = a & b
    return (a ^ b).sum(), np.linalg.norm(lat.landed_point[both] - per.landed_point[both], axis=1), both


def test_lattice_map_converges_to_per_pixel_particles(maps):
    per, lat = maps
    n = int((per.status == LANDED).sum())
    assert n > 20000
    px = per.pixel_mm
    d = {}
    for sp, res in lat.items():
        xor, d[sp], _ = _diff(res, per)
        # the same pixels land (at most a few at the film's landing edge differ)
        assert xor <= 0.001 * n
        info = res.report.data["pixel_map"]
        assert 0 < info["pixels_with_own_particle"] < 0.5 * n
    # linear interpolation of a smooth map: the error falls ~4x per halving
    assert np.median(d[1.5]) > 2.5 * np.median(d[0.75])
    assert np.percentile(d[1.5], 99) > 1.8 * np.percentile(d[0.75], 99)
    # and at 0.75 mm (3.4 pixels of 40 dpi) it is far below a pixel everywhere
    assert np.median(d[0.75]) < 0.01 * px
    assert np.percentile(d[0.75], 99) < 0.15 * px
    assert d[0.75].max() < 0.5 * px


def test_lattice_pixels_on_surface_and_pattern_agrees(maps):
    per, lat = maps
    res = lat[0.75]
    a = res.status == LANDED
    bvh = _core.MeshBVH(res.mold.vertices, res.mold.faces)
    assert np.asarray(bvh.closest_points(res.landed_point[a])[0]).max() < 1e-6
    _, _, both = _diff(res, per)
    diff = np.abs(res.pattern_rgb.astype(int) - per.pattern_rgb.astype(int)).max(axis=2)
    assert np.mean(diff[::-1][both] > 16) < 0.01


def test_stretch_of_an_affine_map():
    """Eq 3.6 on a grid: an affine map with known singular values."""
    ny, nx = 5, 6
    sx, sy = 0.5, 0.25
    j, i = np.mgrid[0:ny, 0:nx]
    X = np.stack([i * sx, j * sy], axis=-1)
    J = np.array([[2.0, 0.3], [0.0, 1.0], [0.5, 0.2]])
    pt = X @ J.T
    s = stretch_on_grid(pt, np.ones((ny, nx), bool), sx, sy, max_edge_mm=10.0)
    assert np.allclose(s[:-1, :-1], np.linalg.svd(J, compute_uv=False)[0])
    assert np.all(np.isnan(s[-1])) and np.all(np.isnan(s[:, -1]))
    # a torn triangle (edge longer than max_edge) is left out
    s = stretch_on_grid(pt, np.ones((ny, nx), bool), sx, sy, max_edge_mm=0.5)
    assert np.all(np.isnan(s))


def test_lattice_spans_the_pixel_centres():
    g = PixelGrid(rows=7, cols=9, px=0.3, origin=(-1.35, -1.05))
    lat = Lattice.over(g, 0.7)
    c = g.centres()
    assert lat.x0 == pytest.approx(c[:, 0].min()) and lat.y0 == pytest.approx(c[:, 1].min())
    assert lat.x0 + (lat.nx - 1) * lat.sx == pytest.approx(c[:, 0].max())
    assert lat.y0 + (lat.ny - 1) * lat.sy == pytest.approx(c[:, 1].max())
    assert lat.sx <= 0.7 and lat.sy <= 0.7
