"""The per-direction stretch of multi-immersion (thesis §3.5.1, eq 3.6): the
direction convention, the mount pose, the model-frame indexing, and σ1 = 1 where
the film lands undeformed (a flat face dipped flat)."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from fabsim.sim.hydrographics.dip_stretch import dip_pose, dip_stretch, load_reference, model_vertices
from fabsim.sim.hydrographics.inputs import parse_direction
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.placement import pose_model, read_pose_file

from tests.molds import hemisphere_shell_open_base

COARSE = {"dpi": 50, "depth_step_mm": 1.0, "contour_edge_mm": 1.0}


def _box(path, size=(40.0, 30.0, 20.0), edge=3.0, rotation=None):
    m = trimesh.creation.box(size)
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=edge)
    if rotation is not None:
        v = v @ np.asarray(rotation).T
    trimesh.Trimesh(v, f, process=False).export(path)
    return path


def _rx(deg):
    a = np.radians(deg)
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


@pytest.mark.parametrize("bad, words", [((0, 0, 0), "zero vector"), ((0, 0, 1), "points up"),
                                        ((1, 0, 0), "points up"), ((0.2, 0, 0.5), "points up"),
                                        ((1, 2), "3 finite numbers"), ((0, np.nan, -1), "3 finite numbers"),
                                        ("x", "3 numbers")])
def test_bad_directions_are_one_clear_error(bad, words):
    with pytest.raises(InputError) as e:
        parse_direction(bad)
    assert words in str(e.value)
    assert "\n" not in str(e.value)


def test_direction_is_normalised():
    d = parse_direction((3, 0, -4))
    assert np.allclose(d, [0.6, 0, -0.8])


@pytest.mark.parametrize("d", [(0, 0, -1), (1, 0, -1), (0.3, -0.8, -0.1), (-1, 2, -0.5)])
def test_pose_turns_the_direction_down_and_is_a_pose_file(tmp_path, d):
    v = np.random.default_rng(1).uniform(-30, 30, size=(200, 3))
    pose = dip_pose(v, d)
    m = np.asarray(pose["matrix"])
    r, t = m[:3, :3], m[:3, 3]
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-12) and np.linalg.det(r) > 0
    assert np.allclose(r @ parse_direction(d), [0, 0, -1], atol=1e-12)
    p = v @ r.T + t
    assert p[:, 2].min() == pytest.approx(1.0, abs=1e-9)          # START_GAP_MM above the water
    assert np.allclose(0.5 * (p[:, :2].min(0) + p[:, :2].max(0)), 0, atol=1e-9)
    f = tmp_path / "pose.json"
    f.write_text(json.dumps(pose))
    assert np.allclose(read_pose_file(str(f))["matrix"], m)


def test_pose_matrix_and_pose_tuple_place_the_model_alike(tmp_path):
    path = _box(tmp_path / "box.stl", rotation=_rx(10))
    trimesh.load(path).apply_translation((5, -7, 30)).export(path)   # off the origin: the matrix maps file coordinates
    ref = load_reference(str(path))
    raw = model_vertices(str(path))
    pose = dip_pose(raw, (1, -0.5, -1))
    f = tmp_path / "pose.json"
    f.write_text(json.dumps(pose))
    inp_t = HydrographInputs(model_path=str(path), pose=tuple(pose["pose"]))
    inp_m = HydrographInputs(model_path=str(path), pose_file=str(f))
    mt, _ = pose_model(inp_t, inp_t.frame())
    mm, _ = pose_model(inp_m, inp_m.frame())
    assert np.allclose(mt.vertices, mm.vertices, atol=1e-9)
    expect = raw @ np.asarray(pose["matrix"])[:3, :3].T + np.asarray(pose["t_mm"])
    assert np.allclose(expect.min(0), mt.vertices.min(0), atol=1e-9)
    assert np.allclose(expect.max(0), mt.vertices.max(0), atol=1e-9)
    # the same rigid motion: every posed vertex is R·v + t of a file vertex
    d = np.linalg.norm(mt.vertices[:, None, :] - expect[None, ::7, :], axis=2).min(axis=1)
    assert np.count_nonzero(d < 1e-9) >= len(expect[::7]) // 2
    assert np.array_equal(np.sort(mt.faces, axis=1), np.sort(ref.faces, axis=1))


def test_flat_bottom_dipped_flat_lands_unstretched(tmp_path):
    """The whole bottom of a box meets the water at once: the film lands on it
    undeformed, σ1 = 1 on every triangle away from the rim (eq 3.6)."""
    path = _box(tmp_path / "box.stl")
    r = dip_stretch(str(path), (0, 0, -1), **COARSE)
    ref = load_reference(str(path))
    assert r.face_stretch.shape == (len(ref.faces),) and r.vertex_stretch.shape == (len(ref.vertices),)
    c = ref.vertices[ref.faces]
    bottom = np.all(np.abs(c[:, :, 2] - c[:, :, 2].min()) < 1e-9, axis=1)
    inner = bottom & np.all(np.abs(c[:, :, 0]) < 20 - 4, axis=1) & np.all(np.abs(c[:, :, 1]) < 15 - 4, axis=1)
    assert inner.sum() > 20
    assert r.face_covered[bottom].all()
    assert np.allclose(r.face_stretch[inner], 1.0, atol=1e-6)
    # the sides and the top are stretched (the film climbs them from the rim)
    side = ~bottom & r.face_covered
    assert np.nanmedian(r.face_stretch[side]) > 1.2
    # the fast runs are Stokes: ok only while it stays within its stretch limit (§3.3.5.2)
    rep = r.report
    assert rep["ok"] is (rep["stretch"]["max_rate"] <= rep["film_model"]["stokes_stretch_limit"]) and r.runtime_s > 0


def test_direction_equals_turning_the_model(tmp_path):
    """Dipping a box towards d = Rx(30°)ᵀ(−z) is dipping the box turned by
    Rx(30°) straight down: the same stretch on the same triangles."""
    a = _box(tmp_path / "a.stl")
    b = _box(tmp_path / "b.stl", rotation=_rx(30))
    d = _rx(30).T @ np.array([0.0, 0.0, -1.0])
    ra = dip_stretch(str(a), d, **COARSE)
    rb = dip_stretch(str(b), (0, 0, -1), **COARSE)
    ma, mb = np.asarray(ra.pose["matrix"])[:3, :3], np.asarray(rb.pose["matrix"])[:3, :3]
    assert np.allclose(ma, mb @ _rx(30), atol=1e-12)      # both rolled alike about the vertical
    assert np.array_equal(ra.face_covered, rb.face_covered)
    # the two set-ups differ by round-off only (Euler angles, the mesh welded in
    # another vertex order), but Triangle's film meshes and the particles near the
    # seams follow it chaotically: equal in the median, close almost everywhere
    f = np.isfinite(ra.face_stretch)
    assert np.array_equal(f, np.isfinite(rb.face_stretch))
    rel = np.abs(ra.face_stretch[f] - rb.face_stretch[f]) / rb.face_stretch[f]
    assert np.median(rel) < 0.01 and np.percentile(rel, 90) < 0.06


def test_open_base_only_straight_down(tmp_path):
    path = hemisphere_shell_open_base(tmp_path / "shell.stl")
    with pytest.raises(InputError, match="open base"):
        dip_stretch(str(path), (1, 0, -1), **COARSE)


def test_unknown_override_is_an_input_error(tmp_path):
    path = _box(tmp_path / "box.stl")
    with pytest.raises(InputError, match="unknown hydrograph setting"):
        dip_stretch(str(path), (0, 0, -1), dip_angle=3)
    with pytest.raises(InputError, match="sets 'pose'"):
        dip_stretch(str(path), (0, 0, -1), pose=(0, 0, 0, 0, 0, 0))
