"""Water drops (thesis §2.4): remeshing, pinch-off splitting, merging.

References: edge lengths inside the thesis' band [l_min, 3 l_min]; the Delaunay condition
(opposite-angle cotangent sum ≥ 0, Fig 2.4) after the flips; the contact line's edges kept;
the union of two overlapping spheres against the analytic volume 2·(4/3)πr³ − lens; closed
2-manifolds (every edge in two faces, Euler characteristic 2 per drop) after every operation.
"""
import math

import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import droplets
from fabsim.sim.droplets.shapes import cap_mesh, sphere_mesh
from fabsim.sim.droplets.merge import merge_touching, rebuild_mesh
from fabsim.sim.droplets.scenes import sphere_piece


@pytest.fixture(autouse=True)
def one_thread():
    _core.set_num_threads(1)


def edges(F):
    E = np.sort(np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1)
    return np.unique(E, axis=0)


def healthy(m):
    h = _core.drop_mesh_health(m)
    bad = {k: h[k] for k in ("non_manifold_edges", "inconsistent_edges", "inverted_faces", "degenerate_faces",
                             "non_finite_vertices", "unused_vertices") if h[k]}
    return not bad, bad


def euler_per_drop(m):
    F, dv = m.F, m.drop_of_vertex
    out = []
    for d in range(m.n_drops):
        Fd = F[dv[F[:, 0]] == d]
        out.append(int((dv == d).sum()) - len(edges(Fd)) + len(Fd))
    return out


def non_delaunay_edges(V, F):
    """Interior edges whose opposite-angle cotangent sum is negative (Fig 2.4)."""
    cot = {}
    for f in F:
        for k in range(3):
            a, b, c = f[k], f[(k + 1) % 3], f[(k + 2) % 3]
            u, w = V[a] - V[c], V[b] - V[c]
            key = (min(a, b), max(a, b))
            cot[key] = cot.get(key, 0.0) + u @ w / np.linalg.norm(np.cross(u, w))
    return sum(1 for s in cot.values() if s < -1e-9)


def noisy_sphere(edge=0.1, noise=0.2, seed=1):
    V, F = sphere_mesh(1.0, edge)
    rng = np.random.default_rng(seed)
    # tangential jitter of `noise` edge lengths: bad triangles, same surface
    J = rng.standard_normal(V.shape) * noise * edge
    N = V / np.linalg.norm(V, axis=1)[:, None]
    J -= np.einsum("ij,ij->i", J, N)[:, None] * N
    V = V + J
    return V / np.linalg.norm(V, axis=1)[:, None], F


def test_remesh_puts_edges_in_the_band_and_makes_the_mesh_delaunay():
    V, F = noisy_sphere(noise=0.3)
    m = _core.DropMesh(V, F)
    lmin = 0.08
    L0 = np.linalg.norm(np.diff(V[edges(F)], axis=1)[:, 0], axis=1)
    before = non_delaunay_edges(V, F)
    assert np.mean(L0 < lmin) > 0.02 and L0.max() > 3 * lmin and before > 50   # a bad start
    total = dict(collapses=0, splits=0, flips=0)
    for _ in range(2):                      # the remesher runs once per time step
        st = _core.drop_remesh(m, lmin, 3 * lmin)
        for k in total:
            total[k] += st[k]
    L = np.linalg.norm(np.diff(m.V[edges(m.F)], axis=1)[:, 0], axis=1)
    assert all(v > 0 for v in total.values()), total
    assert L.max() <= 3 * lmin + 1e-12
    # short edges left are the refused collapses (they would over-stretch a neighbour edge)
    assert np.mean(L < lmin) < 0.02 and np.sum(L < lmin) <= st["refused_collapses"]
    assert non_delaunay_edges(m.V, m.F) == 0
    ok, bad = healthy(m)
    assert ok, bad
    assert euler_per_drop(m) == [2]
    # still the unit sphere: collapses at midpoints and splits at chords stay within l_max²/8 inside
    r = np.linalg.norm(m.V, axis=1)
    assert np.all(r <= 1 + 1e-12) and np.all(r > 1 - (3 * lmin) ** 2 / 4)
    assert abs(m.volumes()[0] / m.rest_volume[0] - 1) < 0.02


def _sessile_with_contact():
    V, F, _ = cap_mesh(4 / 3 * math.pi, 70.0, 0.1)
    m = _core.DropMesh(V, F)
    s = _core.DropSolids()
    s.add_plane([0, 0, 0], [0, 0, 1])
    _core.drop_solid_contact(m, s, 1e-3)
    return m


def contact_line_edges(m):
    att = m.attached.astype(bool)
    F = m.F
    patch = att[F].all(axis=1)
    E = {}
    for f, t in enumerate(F):
        for k in range(3):
            key = (min(t[k], t[(k + 1) % 3]), max(t[k], t[(k + 1) % 3]))
            E.setdefault(key, []).append(patch[f])
    return {e for e, p in E.items() if len(p) == 2 and p[0] != p[1]}


def test_flips_never_cut_the_contact_line():
    m = _sessile_with_contact()
    line = contact_line_edges(m)
    # jitter the free surface tangentially so that many edges become non-Delaunay
    V = m.V
    free = m.attached == 0
    rng = np.random.default_rng(3)
    V[free, :2] += 0.03 * rng.standard_normal((free.sum(), 2))
    m.V = V
    st = _core.drop_remesh(m, 1e-6, 1e6, 1.0, True, True)      # band so wide only flips act
    assert st["collapses"] == 0 and st["splits"] == 0 and st["flips"] > 20
    assert line and line <= {tuple(e) for e in edges(m.F)}   # every contact-line edge is still there
    assert line == contact_line_edges(m)


def test_contact_patch_is_meshed_coarser_with_a_length_weight():
    def remeshed(weight):
        m = _sessile_with_contact()
        n0 = int(m.attached.sum())
        _core.drop_remesh(m, 0.05, 0.15, weight, True, True)
        att = m.attached.astype(bool)
        E = edges(m.F)
        L = np.linalg.norm(m.V[E[:, 0]] - m.V[E[:, 1]], axis=1)
        in_patch = att[E].all(axis=1) & (m.V[E][:, :, 2].max(axis=1) < 1e-9)
        free = ~att[E].any(axis=1)
        return m, n0, L[in_patch], L[free]
    m1, n0, patch1, free1 = remeshed(1.0)
    m5, _, patch5, free5 = remeshed(0.5)
    # weight 0.5 (Fig 2.10): patch edges count half, so none is left below 2 l_min and the
    # patch keeps about two thirds of its vertices; weight 1 keeps them all
    assert np.mean(patch1 < 0.1) > 0.2 and np.mean(patch5 < 0.1) < 0.02
    assert m1.attached.sum() >= 0.95 * n0 and m5.attached.sum() < 0.75 * n0
    assert abs(free5.mean() / free1.mean() - 1) < 0.05      # the free surface is not touched
    ok, bad = healthy(m5)
    assert ok, bad


def dumbbell(neck_radius):
    import manifold3d as mf
    import trimesh

    def M(t):
        return mf.Manifold(mf.Mesh(vert_properties=np.asarray(t.vertices, np.float32),
                                   tri_verts=np.asarray(t.faces, np.uint32)))
    a = trimesh.creation.icosphere(4, 1.0)
    b = a.copy()
    b.apply_translation([2.0, 0, 0])
    c = trimesh.creation.cylinder(neck_radius, 1.6, sections=8)
    c.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    c.apply_translation([1.0, 0, 0])
    u = (M(a) + M(b) + M(c)).to_mesh()
    return np.asarray(u.vert_properties[:, :3], float), np.asarray(u.tri_verts, np.int32)


def test_thin_neck_pinches_off_into_two_closed_drops_sharing_the_volume():
    V, F = dumbbell(0.04)
    m = _core.DropMesh(V, F)
    rest0 = m.rest_volume[0]
    st = _core.drop_remesh(m, 0.12, 0.36)
    assert st["pinch_offs"] >= 1 and m.n_drops == 2
    ok, bad = healthy(m)
    assert ok, bad
    assert euler_per_drop(m) == [2, 2]
    # the rest volume is shared in proportion to the parts (mirror images: halves)
    assert sum(m.rest_volume) == pytest.approx(rest0, rel=1e-12)
    assert m.rest_volume[0] == pytest.approx(m.rest_volume[1], rel=0.02)
    # a wide neck does not pinch
    m2 = _core.DropMesh(*dumbbell(0.15))
    assert _core.drop_remesh(m2, 0.12, 0.36)["pinch_offs"] == 0 and m2.n_drops == 1


def test_a_drop_shrunk_to_a_tetrahedron_is_removed():
    Vs, Fs = sphere_mesh(1.0, 0.2)
    Vt = np.array([[3, 0, 0], [3.05, 0, 0], [3, 0.05, 0], [3, 0, 0.05]], float)
    Ft = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int32)
    m = _core.DropMesh(np.r_[Vs, Vt], np.r_[Fs, Ft + len(Vs)])
    assert m.n_drops == 2 and min(m.volumes()) > 0
    st = _core.drop_remesh(m, 0.1, 0.3)
    assert st["tetrahedra_removed"] == 1 and m.n_drops == 1
    assert st["volume_removed"] == pytest.approx(0.05 ** 3 / 6, rel=1e-9)
    ok, bad = healthy(m)
    assert ok, bad


def lens_volume(r, d):
    return math.pi * (4 * r + d) * (2 * r - d) ** 2 / 12


def test_overlapping_drops_merge_into_one_closed_manifold_with_the_union_volume():
    r, d = 1.0, 1.8
    a = sphere_piece(r, 0.05, (-d / 2, 0, 0), (5.0, 0, 0))
    b = sphere_piece(r, 0.05, (d / 2, 0.013, 0.007), (-5.0, 0, 0))
    m = rebuild_mesh([a, b], [1.0, 2.0])
    v_mesh = sum(m.volumes())
    assert _core.drop_intersecting_pairs(m) == [(0, 1)]
    merged, n, postponed = merge_touching(m)
    assert n == 1 and postponed == 0 and merged.n_drops == 1
    ok, bad = healthy(merged)
    assert ok, bad
    assert euler_per_drop(merged) == [2]
    assert merged.rest_volume == [3.0]                     # the drops' own rest volumes add up
    exact = 2 * 4 / 3 * math.pi * r ** 3 - lens_volume(r, d)
    meshed = v_mesh - lens_volume(r, d)                     # the inscribed meshes' union, roughly
    assert abs(merged.volumes()[0] / exact - 1) < 0.01
    assert merged.volumes()[0] < v_mesh
    # velocities are carried: the left half moves right, the right half left
    x, vx = merged.V[:, 0], merged.velocity[:, 0]
    assert np.all(vx[x < -0.5] == pytest.approx(5.0)) and np.all(vx[x > 0.5] == pytest.approx(-5.0))
    del meshed


def test_drops_apart_or_only_boxes_overlapping_are_not_merged():
    a = sphere_piece(1.0, 0.1, (0, 0, 0))
    b = sphere_piece(1.0, 0.1, (2.5, 0, 0))
    m = rebuild_mesh([a, b], [1.0, 1.0])
    lo, hi = _core.drop_bounds(m)
    assert lo[1, 0] > hi[0, 0]                             # boxes apart: no face test at all
    assert _core.drop_intersecting_pairs(m) == []
    # diagonal neighbours: boxes overlap, surfaces 0.27 mm apart
    c = sphere_piece(1.0, 0.1, (1.6, 1.6, 0))
    m2 = rebuild_mesh([a, c], [1.0, 1.0])
    lo, hi = _core.drop_bounds(m2)
    assert np.all(lo[1] < hi[0])
    assert _core.drop_intersecting_pairs(m2) == []
    same, n, _ = merge_touching(m2)
    assert n == 0 and same is m2


def test_two_drops_scene_merges_at_first_contact_and_stays_manifold():
    r = droplets(DropletInputs(scene="two-drops", frames=60, edge_length=0.12))
    e = r.report.data["error"]
    assert e["final_drops"] == 1 and r.report.data["topology"]["merges"] == 1
    dt = 1e-3
    assert e["contact_time_reference_s"] <= e["merged_at_s"] <= e["contact_time_reference_s"] + 2 * dt
    assert e["mesh_bad_steps"] == 0 and e["non_manifold_edges"] == 0 and e["inverted_triangles"] == 0
    assert e["volume_relative_drift_final"] < 1e-3
    assert r.report.data["operators"]["used"]["merging"].startswith("§2.4.3")


def test_faucet_jet_pinches_off_into_separate_closed_drops():
    r = droplets(DropletInputs(scene="faucet", frames=120))
    e = r.report.data["error"]
    t = r.report.data["topology"]
    assert r.history["drops"][0] == 1 and e["final_drops"] >= 3 and e["main_drops"] >= 3
    assert t["pinch_offs"] > t["tetrahedra_removed"]          # real cuts, not only corner removals
    assert e["non_manifold_edges"] == 0
    ok, bad = healthy(_core.DropMesh(r.V, r.F))
    assert ok, bad
    assert euler_per_drop(_core.DropMesh(r.V, r.F)) == [2] * e["final_drops"]
    assert e["volume_relative_drift_final"] < 1e-2
    assert e["drop_spacing_median_mm"] is not None           # reported against 9.01 r (not asserted)
