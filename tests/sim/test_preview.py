"""Headless VTK previews: file exists, has the requested size, shows the mold and the sheet's texture."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from fabsim.sim.model_io import load_mold
from fabsim.sim.preview import render_mesh_preview, render_preview


def _grid(x0, x1, y0, y1, n, zfun):
    x, y = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
    v = np.c_[x.ravel(), y.ravel(), zfun(x.ravel(), y.ravel())]
    i = np.arange(n * n).reshape(n, n)
    f = np.r_[
        np.c_[i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel()],
        np.c_[i[:-1, :-1].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()],
    ]
    uv = np.c_[(x.ravel() - x0) / (x1 - x0), (y.ravel() - y0) / (y1 - y0)]
    return v, f, uv


def _fractions(img):
    a = img.astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    red = (r > 150) & (g < 80) & (b < 80)
    green = (g > 120) & (r < 80) & (b < 80)
    grey = (np.abs(r - g) < 12) & (np.abs(g - b) < 12) & (r > 60) & (r < 235)
    return red.mean(), green.mean(), grey.mean()


@pytest.fixture()
def dome_mold(tmp_path):
    s = trimesh.creation.icosphere(subdivisions=3, radius=25.0)
    s.vertices[:, 2] *= 0.6
    s.export(tmp_path / "dome.stl")
    return load_mold(tmp_path / "dome.stl")


def test_preview_shows_mold_and_textured_sheet(tmp_path, dome_mold):
    # sheet over the left half only, so the grey mold shows on the right
    # dome: ellipsoid of radius 25 mm, 30 mm high, resting on z = 0; the sheet drapes on it
    def z(x, y):
        q = 1 - (x**2 + y**2) / 25.0**2
        return np.where(q > 0, 15.0 + 15.0 * np.sqrt(np.clip(q, 0, 1)), 0.0) + 0.5
    v, f, uv = _grid(-30, 0, -30, 30, 40, z)
    tex = np.zeros((64, 64, 3), np.uint8)
    tex[:, :32] = (230, 20, 20)
    tex[:, 32:] = (20, 200, 20)
    out = tmp_path / "preview.png"
    render_preview(out, dome_mold, v, f, uv, tex)
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (768, 1024, 3)
    assert img.reshape(-1, 3).var(axis=0).sum() > 0
    red, green, grey = _fractions(img)
    assert red > 0.01 and green > 0.01, (red, green)
    assert grey > 0.01, grey
    render_preview(tmp_path / "small.png", dome_mold, v, f, uv, tex, size=(320, 200))
    assert Image.open(tmp_path / "small.png").size == (320, 200)


def test_preview_texture_orientation(tmp_path):
    # flat sheet seen from above: image row 0 (v = 1) must land on +y
    v, f, uv = _grid(-20, 20, -20, 20, 10, lambda x, y: np.zeros_like(x))
    tex = np.zeros((32, 32, 3), np.uint8)
    tex[:16] = (230, 20, 20)   # top rows -> +y
    tex[16:] = (20, 200, 20)   # bottom rows -> -y
    out = tmp_path / "flat.png"
    render_preview(out, None, v, f, uv, tex, size=(400, 400))
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    red = (img[..., 0] > 150) & (img[..., 1] < 80)
    green = (img[..., 1] > 120) & (img[..., 0] < 80)
    rows = np.arange(img.shape[0])[:, None]
    # +y is away from a camera looking from -y side upwards, i.e. higher in the picture
    assert red.sum() > 1000 and green.sum() > 1000
    assert rows[np.broadcast_to(rows, red.shape)[red]].mean() < rows[np.broadcast_to(rows, green.shape)[green]].mean()


def test_mesh_preview_vertex_colours(tmp_path):
    s = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    cols = np.zeros((len(s.vertices), 3))
    cols[:, 2] = 1.0
    out = tmp_path / "mesh.png"
    render_mesh_preview(out, s.vertices, s.faces, cols)
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert img.shape == (384, 512, 3)
    blue = (img[..., 2] > 120) & (img[..., 0] < 60) & (img[..., 1] < 60)
    assert blue.mean() > 0.05
    render_mesh_preview(tmp_path / "grey.png", s.vertices, s.faces)
    g = np.asarray(Image.open(tmp_path / "grey.png").convert("RGB"))
    assert g.reshape(-1, 3).var(axis=0).sum() > 0
