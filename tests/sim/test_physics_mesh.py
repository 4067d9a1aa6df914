"""Big scans simplified for the physics (sim/physics_mesh.py, model_io._for_physics):
the target from the physics' step, the SDF of the simplified mold against the full
one's, the colour of a simplified mold against an analytic colour field, the report
fields, the switch, and the bounded segment casts behind the self-crossing check."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh
from PIL import Image

from fabsim import _core
from fabsim.sim import physics_mesh
from fabsim.sim.bench.big_scans import scan_sphere
from fabsim.sim.hydrographics.film_colours import pattern_colours
from fabsim.sim.hydrographics.pixel_map import LANDED, PixelGrid
from fabsim.sim.model_io import crossing_edges, face_centroids, load_mold, mold_colors_at, move_mold
from fabsim.sim.thermoforming.mold_sdf import mold_bvh, mold_sdf_field

RADIUS = 25.0


def _colour_of(p: np.ndarray) -> np.ndarray:
    """An affine colour field (k,3) in [0,1] of the position (mm): exact under linear
    interpolation, so any surface point's reference colour is known."""
    return np.clip(0.5 + p / (2.5 * RADIUS), 0.0, 1.0)


@pytest.fixture(scope="module")
def fine_sphere(tmp_path_factory) -> str:
    """A closed icosphere of 81920 triangles, 50 mm across, coloured by _colour_of (PLY)."""
    m = trimesh.creation.icosphere(subdivisions=6, radius=RADIUS)
    rgba = np.c_[np.round(255 * _colour_of(m.vertices)), np.full(len(m.vertices), 255)].astype(np.uint8)
    path = tmp_path_factory.mktemp("scan") / "fine.ply"
    trimesh.Trimesh(m.vertices, m.faces, vertex_colors=rgba, process=False).export(str(path))
    return str(path)


def _placement(path: str, mold) -> np.ndarray:
    """(3,) what load_mold added to the file's coordinates (footprint centred, on the bed)."""
    v = trimesh.load(path, process=False).vertices
    return mold.bounds[0] - v.min(axis=0)


def test_target_triangles_cover_the_area_with_half_step_edges():
    # 1000 mm² in equilateral triangles of edge 1 mm (half a 2 mm step): 1000 / (√3/4)
    assert physics_mesh.target_triangles(1000.0, 2.0) == int(np.ceil(1000.0 / (np.sqrt(3) / 4)))
    assert physics_mesh.target_triangles(1.0, 2.0) == 1000  # a small part keeps its shape
    assert not physics_mesh.needs_simplifying(2000, 1000) and physics_mesh.needs_simplifying(2001, 1000)


def test_simplified_mold_sdf_agrees_with_the_full_one_within_a_voxel(fine_sphere):
    voxel = 2.0
    full = load_mold(fine_sphere)
    simple = load_mold(fine_sphere, physics_step_mm=voxel)
    assert full.full is None and simple.full is not None
    assert simple.triangles_in == len(full.faces) == 81920
    assert len(simple.faces) < len(full.faces) / 2
    assert "simplified from 81920" in simple.physics_reason
    lo, hi = full.bounds
    sdf_full = mold_sdf_field(mold_bvh(full.vertices, full.faces), lo, hi, voxel)
    sdf_simple = mold_sdf_field(mold_bvh(simple.vertices, simple.faces), lo, hi, voxel)
    diff = np.abs(sdf_full.values - sdf_simple.values)
    assert diff.max() < voxel
    assert diff.max() < 0.25 * voxel  # in fact far closer: a smooth surface loses nothing at this step


def _every_face_at_its_centroid(mold):
    """(face, bary, points): every face of `mold` at its centroid, as mold_colors_at takes them."""
    face = np.arange(len(mold.faces))
    return face, np.full((len(face), 3), 1.0 / 3.0), face_centroids(mold.vertices, mold.faces)


def test_simplified_mold_takes_its_colour_from_the_full_mesh(fine_sphere):
    simple = load_mold(fine_sphere, physics_step_mm=2.0)
    # points on the simplified surface: the centroids of its faces
    face, bary, points = _every_face_at_its_centroid(simple)
    rgb, has = mold_colors_at(simple, face, bary, points)
    assert has.all()
    # reference: the colour field at the closest point of the full surface
    _, _, _, on_full = (np.asarray(a) for a in _core.MeshBVH(simple.full.vertices, simple.full.faces)
                        .closest_points(points))
    # (vertex colours are stored as uint8: half a step of rounding)
    shift = _placement(fine_sphere, simple)
    # (vertex colours are stored as uint8: half a step of rounding)
    assert np.abs(rgb - _colour_of(on_full - shift)).max() < 1.0 / 255
    # the simplified mesh's own vertex colours are looked up there too
    assert np.abs(simple.vertex_colors / 255.0 - _colour_of(simple.vertices - shift)).max() < 0.02


def test_no_simplify_keeps_the_full_mesh_and_says_why(fine_sphere):
    off = load_mold(fine_sphere, physics_step_mm=None)
    assert off.full is None and len(off.faces) == off.triangles_in == 81920
    assert "off" in off.physics_reason
    coarse_enough = load_mold(fine_sphere, physics_step_mm=0.5)  # the film's finest steps need all of it
    assert coarse_enough.full is None and "within" in coarse_enough.physics_reason


def test_thermoform_report_gives_triangles_in_and_used(fine_sphere):
    from fabsim.sim.report import Report
    from fabsim.sim.thermoforming.thermoform_report import record_mold

    rep = Report("thermoform", {})
    record_mold(rep, load_mold(fine_sphere, physics_step_mm=2.0))
    mesh = rep.data["mesh"]
    assert mesh["triangles_in"] == 81920 and mesh["triangles_physics"] < 40960
    assert "simplified" in mesh["triangles_reason"]


def test_scan_sphere_is_closed_and_near_its_size(tmp_path):
    n = scan_sphere(12 * 20 * 20, tmp_path / "s.ply")
    m = load_mold(tmp_path / "s.ply")
    assert n == len(m.faces) == 4800 and m.genus == 0 and m.vertex_colors is not None
    assert abs(np.ptp(m.vertices, axis=0).max() - 60.0) < 4.0


def test_segment_casts_find_only_crossings_within_the_edge():
    # two closed boxes, one through the other: their edges cross faces; apart they do not
    a = trimesh.creation.box((10, 10, 10))
    b = trimesh.creation.box((4, 4, 20))
    for shift, crossing in ((0.0, True), (30.0, False)):
        v = np.r_[a.vertices, b.vertices + [shift, 0, 0]]
        f = np.r_[a.faces, b.faces + len(a.vertices)]
        edges = np.unique(np.sort(np.r_[f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1), axis=0)
        assert (crossing_edges(v, f, edges) > 0) == crossing


def test_simplified_colour_equals_the_full_runs_lookup_for_fine_stripes(tmp_path):
    # stripes 1.5 mm wide: finer than the simplified mesh's 1 mm edges can carry, not the full mesh's
    m = trimesh.creation.icosphere(subdivisions=6, radius=RADIUS)
    stripe = (np.floor(m.vertices[:, 0] / 1.5) % 2)[:, None] * 255
    rgba = np.c_[stripe, 255 - stripe, np.full((len(stripe), 2), 255)].astype(np.uint8)
    path = tmp_path / "stripes.ply"
    trimesh.Trimesh(m.vertices, m.faces, vertex_colors=rgba, process=False).export(str(path))
    simple, full = load_mold(path, physics_step_mm=2.0), load_mold(path)
    assert simple.full is not None
    face = np.arange(len(simple.faces))
    bary = np.tile([0.2, 0.3, 0.5], (len(face), 1))
    points = np.einsum("kc,kcd->kd", bary, simple.vertices[simple.faces])
    rgb, _ = mold_colors_at(simple, face, bary, points)
    _, ff, fb, _ = (np.asarray(a) for a in _core.MeshBVH(full.vertices, full.faces).closest_points(points))
    ref, _ = mold_colors_at(full, ff, fb, points)
    assert np.abs(rgb - ref).max() < 1e-9
    # the simplified mesh's own vertex colours could not have given it
    own = np.einsum("kc,kcd->kd", bary, simple.vertex_colors[simple.faces].astype(float) / 255)
    assert np.abs(own - ref).max() > 0.3


def test_moving_a_simplified_mold_moves_its_full_mesh(fine_sphere):
    simple = load_mold(fine_sphere, physics_step_mm=2.0)
    face, bary, points = _every_face_at_its_centroid(simple)
    before, _ = mold_colors_at(simple, face, bary, points)
    move_mold(simple, (3.0, -2.0, 40.0))   # (hydrograph's TZ above the water)
    assert np.allclose(simple.full.vertices.min(axis=0), simple.vertices.min(axis=0), atol=0.5)
    after, _ = mold_colors_at(simple, face, bary, points + [3.0, -2.0, 40.0])
    assert np.abs(after - before).max() < 1e-9


def test_film_pattern_of_a_simplified_textured_model_is_the_full_models(tmp_path):
    m = trimesh.creation.icosphere(subdivisions=6, radius=RADIUS)
    uv = 0.5 + m.vertices[:, :2] / (2.2 * RADIUS)  # planar UVs
    tex = np.zeros((64, 64, 3), np.uint8)
    tex[:, ::2] = (255, 0, 0)       # one-texel stripes: only the full mesh's UVs place them right
    tex[::3, :, 2] = 200
    m.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(tex))
    path = tmp_path / "textured.obj"
    m.export(str(path))
    simple, full = load_mold(path, physics_step_mm=2.0), load_mold(path)
    assert simple.full is not None and simple.colour_source == full.colour_source == "uv-texture"
    k = len(simple.faces)
    grid = PixelGrid(1, k, 1.0, (0.0, 0.0))
    bary = np.tile([0.6, 0.3, 0.1], (k, 1))
    points = np.einsum("kc,kcd->kd", bary, simple.vertices[simple.faces])
    res = SimpleNamespace(status=np.full(k, LANDED), face=np.arange(k), bary=bary, point=points)
    _, ff, fb, _ = (np.asarray(a) for a in _core.MeshBVH(full.vertices, full.faces).closest_points(points))
    ref = SimpleNamespace(status=np.full(k, LANDED), face=ff.astype(np.int64), bary=fb, point=points)
    img, has = pattern_colours(simple, res, grid)
    img_full, has_full = pattern_colours(full, ref, grid)
    assert np.array_equal(img, img_full) and np.array_equal(has, has_full)
