"""Mold loading: shared test models, format round trips, placement, every bad input.

References are independent of the loader: OBJ files parsed by hand here,
cv2.remap for texture sampling, analytic volumes and map projections.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from fabsim.sim.errors import InputError
from fabsim.sim.model_io import MoldMesh, load_mold, mold_colors_at
from fabsim.sim.ply_io import read_ply_fields, write_ply


def _models_dir() -> Path:
    from fabsim.resources import MODELS_DIR

    for cand in (os.environ.get("FABSIM_MODELS"), MODELS_DIR):
        if cand and (Path(cand) / "INDEX.txt").is_file():
            return Path(cand)
    pytest.skip("shared test models not found (set FABSIM_MODELS)")


def _parse_obj(path: Path):
    """Hand parser: v, vt and triangular f lines -> (V, UV, face_v, face_vt), 0-based."""
    V, T, FV, FT = [], [], [], []
    for ln in path.read_text().splitlines():
        t = ln.split()
        if not t:
            continue
        if t[0] == "v":
            V.append([float(x) for x in t[1:4]])
        elif t[0] == "vt":
            T.append([float(x) for x in t[1:3]])
        elif t[0] == "f":
            parts = [x.split("/") for x in t[1:4]]
            FV.append([int(p[0]) - 1 for p in parts])
            FT.append([int(p[1]) - 1 if len(p) > 1 and p[1] else -1 for p in parts])
    return np.array(V), np.array(T), np.array(FV), np.array(FT)


def _remap(image_rgb: np.ndarray, u: np.ndarray, v: np.ndarray, border) -> np.ndarray:
    """Reference bilinear lookup with OpenCV (pixel centres at (i+0.5)/W, v=1 at row 0)."""
    import cv2

    h, w = image_rgb.shape[:2]
    mx = (u * w - 0.5).astype(np.float32).reshape(1, -1)
    my = ((1 - v) * h - 0.5).astype(np.float32).reshape(1, -1)
    out = cv2.remap(image_rgb.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=border)
    return out.reshape(-1, 3) / 255.0


def _closed_checks(m: MoldMesh):
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight, "mesh must be closed"
    assert tm.is_winding_consistent, "faces must be consistently oriented"
    assert tm.volume > 0, "normals must point outwards"
    return tm


def _placed(m: MoldMesh, offset=(0.0, 0.0)):
    lo, hi = m.vertices.min(axis=0), m.vertices.max(axis=0)
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, offset, atol=1e-9)
    assert abs(lo[2]) < 1e-9


# ----------------------------------------------------------------- shared models


def test_spot_uv_texture_colour_matches_reference():
    d = _models_dir() / "spot"
    obj = d / "spot_triangulated.obj"
    m = load_mold(obj, texture=d / "spot_texture.png", units="cm")
    V, T, FV, FT = _parse_obj(obj)
    assert m.colour_source == "uv-texture" and m.projection is None
    # vertices welded across UV seams: one per OBJ position
    assert len(m.vertices) == len(np.unique(V, axis=0))
    assert len(m.faces) == len(FV) and m.open_base_loops == 0 and m.genus == 0
    _closed_checks(m)
    _placed(m)
    # same faces, corners and UVs as the file (modulo the constant placement shift)
    shift = m.vertices[m.faces].reshape(-1, 3) - 10.0 * V[FV].reshape(-1, 3)
    np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=1e-9)
    np.testing.assert_allclose(m.corner_uv, T[FT])
    # colour at face centroids == reference bilinear sample at the interpolated UV
    from PIL import Image

    tex = np.asarray(Image.open(d / "spot_texture.png").convert("RGB"))
    np.testing.assert_array_equal(m.texture, tex)
    rng = np.random.default_rng(1)
    faces = rng.choice(len(m.faces), 300, replace=False)
    bary = np.full((300, 3), 1 / 3)
    pts = m.vertices[m.faces[faces]].mean(axis=1)
    rgb, has = mold_colors_at(m, faces, bary, pts)
    uv = T[FT[faces]].mean(axis=1)
    import cv2

    ref = _remap(tex, uv[:, 0], uv[:, 1], cv2.BORDER_WRAP)
    assert has.all()
    np.testing.assert_allclose(rgb, ref, atol=1.5 / 255)
    # and at the corners: exactly the texel colour around that UV (random bary too)
    bary = rng.dirichlet([1, 1, 1], 300)
    rgb2, _ = mold_colors_at(m, faces, bary, pts)
    uv2 = np.einsum("kc,kcd->kd", bary, T[FT[faces]])
    np.testing.assert_allclose(rgb2, _remap(tex, uv2[:, 0], uv2[:, 1], cv2.BORDER_WRAP), atol=1.5 / 255)


def test_bob_material_texture_and_genus_one():
    d = _models_dir() / "bob"
    m = load_mold(d / "bob_tri.obj", units="cm")
    assert m.colour_source == "uv-texture"
    assert m.texture is not None and m.texture.shape == (2048, 2048, 3)
    assert m.genus == 1
    _closed_checks(m)


def test_cat_without_uvs_has_no_colour_then_top_projection(tmp_path):
    obj = _models_dir() / "cat" / "cat-low-resolution.obj"
    m = load_mold(obj, units="cm")
    assert m.corner_uv is None and m.texture is None and m.projection is None
    assert m.genus == 0 and m.colour_source == "none"
    tm = _closed_checks(m)
    # cat is watertight in the file: volume must equal trimesh's own on the raw file
    raw = trimesh.load(obj, force="mesh")
    assert tm.volume == pytest.approx(abs(raw.volume) * 1000.0, rel=1e-9)
    rgb, has = mold_colors_at(m, np.arange(10), np.full((10, 3), 1 / 3), m.vertices[m.faces[:10]].mean(axis=1))
    assert not has.any()

    # a 4-quadrant texture projected from the top: image top-right = +x,+y corner
    img = np.zeros((40, 60, 3), np.uint8)
    img[:20, 30:] = (255, 0, 0)  # top right
    img[:20, :30] = (0, 255, 0)  # top left
    img[20:, :30] = (0, 0, 255)  # bottom left
    img[20:, 30:] = (255, 255, 0)  # bottom right
    from PIL import Image

    Image.fromarray(img).save(tmp_path / "quad.png")
    mp = load_mold(obj, units="cm", texture=tmp_path / "quad.png")
    assert mp.projection == "top" and mp.colour_source == "top-projection"
    cen = mp.vertices[mp.faces].mean(axis=1)
    lo, hi = mp.vertices[:, :2].min(axis=0), mp.vertices[:, :2].max(axis=0)
    rel = (cen[:, :2] - lo) / (hi - lo)
    far = np.all(np.abs(rel - 0.5) > 0.1, axis=1)  # keep away from the quadrant borders
    f = np.flatnonzero(far)
    rgb, has = mold_colors_at(mp, f, np.full((len(f), 3), 1 / 3), cen[f])
    expect = np.where(
        (rel[f, 0] > 0.5)[:, None],
        np.where((rel[f, 1] > 0.5)[:, None], [1, 0, 0], [1, 1, 0]),
        np.where((rel[f, 1] > 0.5)[:, None], [0, 1, 0], [0, 0, 1]),
    )
    assert has.all()
    np.testing.assert_allclose(rgb, expect, atol=1e-9)


def test_earth_sphere_matches_equirectangular_projection():
    import cv2
    from PIL import Image

    d = _models_dir() / "earth"
    m = load_mold(d / "earth_sphere.obj", units="cm")  # radius 10 mm
    assert m.colour_source == "uv-texture" and m.genus == 0
    assert len(m.vertices) == 64 * 31 + 2  # seam and pole copies welded
    _closed_checks(m)
    centre = np.array([0.0, 0.0, 10.0])
    cen = m.vertices[m.faces].mean(axis=1)
    dirs = (cen - centre) / np.linalg.norm(cen - centre, axis=1, keepdims=True)
    lat = np.arcsin(dirs[:, 2])
    lon = np.arctan2(dirs[:, 1], dirs[:, 0])
    f = np.flatnonzero(np.abs(lat) < np.radians(80))
    rgb, has = mold_colors_at(m, f, np.full((len(f), 3), 1 / 3), cen[f])
    tex = np.asarray(Image.open(d / "bmng_2048x1024.jpg").convert("RGB"))
    ref = _remap(tex, (lon[f] + np.pi) / (2 * np.pi), (lat[f] + np.pi / 2) / np.pi, cv2.BORDER_WRAP)
    err = np.abs(rgb - ref).max(axis=1)
    assert has.all()
    assert np.mean(err < 0.06) > 0.9, f"median error {np.median(err):.3f}"


# ----------------------------------------------------------------- round trips


@pytest.fixture(scope="module")
def spot_mm():
    d = _models_dir() / "spot"
    raw = trimesh.load(d / "spot_triangulated.obj", force="mesh", process=False)
    raw.apply_scale(10.0)
    from PIL import Image

    raw.visual.material = trimesh.visual.material.SimpleMaterial(image=Image.open(d / "spot_texture.png"))
    ref = load_mold(d / "spot_triangulated.obj", texture=d / "spot_texture.png", units="cm")
    return raw, ref


@pytest.mark.parametrize("ext", ["stl", "ply", "off", "glb"])
def test_round_trip_formats(tmp_path, spot_mm, ext):
    raw, ref = spot_mm
    p = tmp_path / f"spot.{ext}"
    raw.export(p)
    m = load_mold(p)
    assert len(m.vertices) == len(ref.vertices) and len(m.faces) == len(ref.faces)
    tm = _closed_checks(m)
    ref_volume = trimesh.Trimesh(ref.vertices, ref.faces).volume
    assert tm.volume == pytest.approx(ref_volume, rel=1e-5)
    _placed(m)
    if ext == "glb":
        # glTF is Y-up (Spot's OBJ is too): the GLB stands up by default, as the OBJ with --up y
        assert m.up == "y"
        d = _models_dir() / "spot"
        ref = load_mold(d / "spot_triangulated.obj", texture=d / "spot_texture.png", units="cm", up="y")
        # texture and UVs survive: same colour at the same surface points
        assert m.colour_source == "uv-texture"
        from scipy.spatial import cKDTree

        cen_ref = ref.vertices[ref.faces].mean(axis=1)
        cen = m.vertices[m.faces].mean(axis=1)
        dist, idx = cKDTree(cen).query(cen_ref)
        assert dist.max() < 1e-4
        k = np.arange(0, len(ref.faces), 7)
        b = np.full((len(k), 3), 1 / 3)
        c_ref, _ = mold_colors_at(ref, k, b, cen_ref[k])
        c_glb, _ = mold_colors_at(m, idx[k], b, cen[idx[k]])
        np.testing.assert_allclose(c_glb, c_ref, atol=2 / 255)
    elif ext == "stl":
        assert m.corner_uv is None and m.colour_source == "none"


def test_ply_vertex_colours(tmp_path):
    box = trimesh.creation.box(extents=[20, 30, 10])
    rng = np.random.default_rng(3)
    cols = rng.integers(0, 256, (len(box.vertices), 3)).astype(np.uint8)
    box.visual = trimesh.visual.ColorVisuals(box, vertex_colors=np.c_[cols, np.full(len(cols), 255)])
    box.export(tmp_path / "box.ply")
    m = load_mold(tmp_path / "box.ply")
    assert m.colour_source == "vertex-colors"
    # each mold vertex keeps the colour of the file vertex at that position
    placed_file = box.vertices - box.vertices.min(axis=0) - [10, 15, 0]
    for j in range(3):
        f = np.arange(len(m.faces))
        b = np.zeros((len(f), 3))
        b[:, j] = 1
        rgb, has = mold_colors_at(m, f, b, m.vertices[m.faces[:, j]])
        src = np.argmin(np.linalg.norm(placed_file[None] - m.vertices[m.faces[:, j]][:, None], axis=2), axis=1)
        np.testing.assert_allclose(rgb, cols[src] / 255.0, atol=1e-12)


def test_ply_writer_round_trip(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=5.0)
    n = len(sphere.vertices)
    fields = {"thickness_mm": np.linspace(0.2, 1.0, n), "area_stretch": np.full(n, 2.5), "attached": np.arange(n) % 2 == 0}
    p = tmp_path / "sheet.ply"
    write_ply(p, sphere.vertices, sphere.faces, fields)
    assert p.read_bytes().startswith(b"ply\nformat binary_little_endian 1.0\n")
    back = trimesh.load(p, process=False)
    np.testing.assert_allclose(back.vertices, sphere.vertices, atol=1e-5)
    np.testing.assert_array_equal(back.faces, sphere.faces)
    v, f, got = read_ply_fields(p)
    np.testing.assert_allclose(v, sphere.vertices, atol=1e-5)
    np.testing.assert_array_equal(f, sphere.faces)
    assert set(got) == set(fields)
    np.testing.assert_allclose(got["thickness_mm"], fields["thickness_mm"], rtol=1e-6)
    np.testing.assert_array_equal(got["attached"], fields["attached"].astype(float))
    # fields must also be what trimesh sees as vertex attributes
    attrs = back.metadata.get("_ply_raw", {}).get("vertex", {}).get("data")
    if attrs is not None:
        np.testing.assert_allclose(attrs["area_stretch"], 2.5)
    with pytest.raises(ValueError):
        write_ply(p, sphere.vertices, sphere.faces, {"bad name": np.zeros(n)})
    with pytest.raises(ValueError):
        write_ply(p, sphere.vertices, sphere.faces, {"short": np.zeros(n - 1)})


# ----------------------------------------------------------------- placement


def test_placement_rotation_order_offset_and_units(tmp_path):
    box = trimesh.creation.box(extents=[1.0, 2.0, 3.0])  # in cm
    box.apply_translation([7, -3, 5])
    box.export(tmp_path / "box.stl")
    m = load_mold(tmp_path / "box.stl", units="cm", rotate_deg=(90, 90, 0), offset_mm=(5, -4))
    ext = np.ptp(m.vertices, axis=0)
    # about x first: (10,20,30) -> (10,30,20); then about y: -> (20,30,10)
    # (the other order would give (30,10,20))
    np.testing.assert_allclose(ext, [20, 30, 10], atol=1e-9)
    _placed(m, (5, -4))
    assert m.genus == 0
    tm = _closed_checks(m)
    assert tm.volume == pytest.approx(6000.0, rel=1e-9)
    inch = load_mold(tmp_path / "box.stl", units="in")
    np.testing.assert_allclose(np.ptp(inch.vertices, axis=0), [25.4, 50.8, 76.2], atol=1e-9)


def test_inconsistent_and_inverted_faces_are_reoriented(tmp_path):
    cat = trimesh.load(_models_dir() / "cat" / "cat-low-resolution.obj", force="mesh", process=False)
    faces = cat.faces.copy()
    rng = np.random.default_rng(0)
    flip = rng.random(len(faces)) < 0.5
    faces[flip] = faces[flip][:, ::-1]
    trimesh.Trimesh(cat.vertices, faces, process=False).export(tmp_path / "scrambled.ply")
    m = load_mold(tmp_path / "scrambled.ply", units="cm")
    tm = _closed_checks(m)
    assert tm.volume == pytest.approx(abs(cat.volume) * 1000, rel=1e-6)  # PLY stores float32


# ----------------------------------------------------------------- open bases


def _cylinder(tmp_path, name, drop, r=20.0, h=30.0):
    c = trimesh.creation.cylinder(radius=r, height=h, sections=128)
    n = c.face_normals[:, 2]
    keep = ~(n < -0.99) if drop == "bottom" else ~(n > 0.99)
    p = tmp_path / name
    trimesh.Trimesh(c.vertices, c.faces[keep], process=False).export(p)
    return p


def test_open_base_is_capped(tmp_path):
    r, h = 20.0, 30.0
    m = load_mold(_cylinder(tmp_path, "scan.stl", "bottom", r, h))
    assert m.open_base_loops == 1
    assert m.capped_faces.sum() > 0 and m.capped_faces.shape == (len(m.faces),)
    tm = _closed_checks(m)
    assert tm.volume == pytest.approx(np.pi * r * r * h, rel=0.01)
    # the caps lie on the bed and face down
    cap_n = tm.face_normals[m.capped_faces]
    assert np.allclose(m.vertices[m.faces[m.capped_faces]][..., 2], 0.0)
    assert np.all(cap_n[:, 2] < -0.999)
    # cap faces have no colour
    f = np.flatnonzero(m.capped_faces)[:5]
    _, has = mold_colors_at(m, f, np.full((5, 3), 1 / 3), m.vertices[m.faces[f]].mean(axis=1))
    assert not has.any()


def test_open_annular_base_is_capped_as_annulus(tmp_path):
    a = trimesh.creation.annulus(r_min=10.0, r_max=20.0, height=15.0, sections=96)
    keep = a.face_normals[:, 2] > -0.99
    p = tmp_path / "ring.obj"
    trimesh.Trimesh(a.vertices, a.faces[keep], process=False).export(p)
    m = load_mold(p)
    assert m.open_base_loops == 2 and m.genus == 1
    tm = _closed_checks(m)
    assert tm.volume == pytest.approx(np.pi * (400 - 100) * 15, rel=0.01)


# ----------------------------------------------------------------- bad input


def test_bad_inputs(tmp_path):
    def err(p, *words, name=None, **kw):
        with pytest.raises(InputError) as ei:
            load_mold(p, **kw)
        msg = str(ei.value)
        assert (name or Path(p).name) in msg, msg
        for w in words:
            assert w.lower() in msg.lower(), msg
        return msg

    err(tmp_path / "missing.obj", "not found")
    (tmp_path / "empty.obj").write_bytes(b"")
    err(tmp_path / "empty.obj", "empty")
    (tmp_path / "garbage.obj").write_text("hello\nthis is not a mesh at all\n")
    err(tmp_path / "garbage.obj", "no triangles")
    (tmp_path / "garbage.glb").write_bytes(b"glTF" + os.urandom(64))
    err(tmp_path / "garbage.glb")
    (tmp_path / "points.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n0 0 0\n1 0 0\n0 1 0\n"
    )
    err(tmp_path / "points.ply", "no triangles")
    (tmp_path / "nan.obj").write_text(
        "v 0 0 0\nv 10 0 0\nv 0 10 0\nv nan 0 10\nf 1 2 3\nf 1 2 4\nf 2 3 4\nf 1 3 4\n"
    )
    err(tmp_path / "nan.obj", "nan")
    (tmp_path / "inf.obj").write_text(
        "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 inf 10\nf 1 2 3\nf 1 2 4\nf 2 3 4\nf 1 3 4\n"
    )
    err(tmp_path / "inf.obj", "infinite")
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 10 0 0\nv 20 0 0\nf 1 2 3\n")
    err(tmp_path / "flat.obj", "degenerate")

    cup = _cylinder(tmp_path, "cup.stl", "top")
    err(cup, "1 hole", "z 30.0..30.0")

    box_m = trimesh.creation.box(extents=[0.05, 0.04, 0.03])
    box_m.export(tmp_path / "metres.stl")
    err(tmp_path / "metres.stl", "metres", "--units m")

    trimesh.creation.box(extents=[150, 40, 30]).export(tmp_path / "big.stl")
    err(tmp_path / "big.stl", "150.0", "108", "110")
    trimesh.creation.box(extents=[20, 20, 20]).export(tmp_path / "box.stl")
    err(tmp_path / "box.stl", "work square", offset_mm=(50, 0))
    err(tmp_path / "box.stl", "units", units="furlong")

    err(tmp_path / "box.stl", "texture", "not found", name="nope.png", texture=tmp_path / "nope.png")
    (tmp_path / "bad.png").write_text("not an image")
    err(tmp_path / "box.stl", "texture", name="bad.png", texture=tmp_path / "bad.png")

    bx = trimesh.creation.box(extents=[20, 20, 20])
    e = bx.edges_unique[0]
    fin_v = np.vstack([bx.vertices, [[15.0, 15.0, 15.0]]])
    fin_f = np.vstack([bx.faces, [[e[0], e[1], 8]]])
    trimesh.Trimesh(fin_v, fin_f, process=False).export(tmp_path / "fin.ply")
    err(tmp_path / "fin.ply", "non-manifold")

    (tmp_path / "folder.obj").mkdir()
    err(tmp_path / "folder.obj", "not a file")
    (tmp_path / "model.xyz").write_text("1 2 3\n")
    err(tmp_path / "model.xyz", "unsupported")


def test_degenerate_faces_removed_with_count(tmp_path):
    box = trimesh.creation.box(extents=[20, 20, 20])
    v = box.vertices
    f = np.vstack([box.faces, [[0, 0, 1]], [[2, 2, 2]]])  # two zero-area faces
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "deg.ply")
    m = load_mold(tmp_path / "deg.ply")
    assert m.degenerate_faces_removed == 2
    assert len(m.faces) == 12
    assert any("2 degenerate" in n for n in m.notes)
    _closed_checks(m)


def test_multi_part_scene_each_part_outward(tmp_path):
    a = trimesh.creation.box(extents=[10, 10, 10])
    b = trimesh.creation.icosphere(subdivisions=2, radius=6.0)
    b.apply_translation([25, 0, 0])
    b.invert()  # inside-out part: must come back outward
    scene = trimesh.Scene([a, b])
    scene.export(tmp_path / "parts.glb")
    m = load_mold(tmp_path / "parts.glb")
    tm = _closed_checks(m)
    parts = tm.split(only_watertight=False)
    assert len(parts) == 2 and all(p.volume > 0 for p in parts)
    assert tm.volume == pytest.approx(1000.0 + abs(b.volume), rel=1e-5)
    assert np.ptp(m.vertices[:, 0]) == pytest.approx(10 / 2 + 25 + 6.0 * 1.0, abs=0.5)
