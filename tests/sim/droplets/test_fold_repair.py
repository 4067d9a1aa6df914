"""The local fold repair (core/drops/fold_repair.cpp) on hand-built meshes: a near-fold
(a free-surface crease past the threshold) opens, and a pleat that moving the folded
triangles' corners cannot untangle is untangled by the repair over a grown region."""
import numpy as np

from fabsim import _core
from fabsim.sim.droplets.shapes import sphere_mesh
from fabsim.sim.droplets.simulation import FOLD_CREASE_DEG


def _max_dihedral_deg(V, F):
    """Largest angle between the unit normals of two edge-adjacent faces, degrees."""
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N /= np.linalg.norm(N, axis=1)[:, None]
    E = np.sort(np.stack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1).reshape(-1, 2), axis=1)
    face = np.repeat(np.arange(len(F)), 3)
    order = np.lexsort((E[:, 1], E[:, 0]))
    E, face = E[order], face[order]
    same = np.nonzero((E[1:] == E[:-1]).all(axis=1))[0]
    dots = (N[face[same]] * N[face[same + 1]]).sum(axis=1)
    return float(np.degrees(np.arccos(np.clip(dots.min(), -1.0, 1.0))))


def _finned_sphere(height=0.15, half_width=0.003):
    """Unit sphere (edge 0.1) with one edge (a, b) made a fin: the two vertices opposite it
    moved to `height` above its midpoint, `half_width` apart — the two faces on the edge
    nearly back to back (a ~178° crease between normals), no face turned over."""
    V, F = sphere_mesh(1.0, 0.1)
    a, b, c = F[0]
    g = next(g for g in range(1, len(F)) if a in F[g] and b in F[g])
    d = next(v for v in F[g] if v not in (a, b))
    mid = 0.5 * (V[a] + V[b])
    n = mid / np.linalg.norm(mid)
    for v in (c, d):
        side = V[v] - mid
        V[v] = mid + height * n + half_width * side / np.linalg.norm(side)
    return V, F


def test_a_free_surface_crease_past_the_threshold_opens():
    V, F = _finned_sphere()
    assert _max_dihedral_deg(V, F) > FOLD_CREASE_DEG
    mesh = _core.DropMesh(V, F)
    assert _core.drop_mesh_health(mesh)["inverted_faces"] == 0
    off = _core.drop_repair_folds(mesh, 20, 180.0)          # the crease test switched off
    assert off == dict(found=0, remaining=0, creases=0, grown=0)
    np.testing.assert_array_equal(np.asarray(mesh.V), V)
    r = _core.drop_repair_folds(mesh, 20, FOLD_CREASE_DEG)
    assert r["found"] == 0 and r["creases"] == 1            # the fin's edge
    assert _max_dihedral_deg(np.asarray(mesh.V), F) < 90.0  # the crease opened
    assert _core.drop_mesh_health(mesh)["inverted_faces"] == 0
    # a lower fin (a crease below the threshold) is left as it is
    V2, F2 = _finned_sphere(height=0.3, half_width=0.01)
    assert _max_dihedral_deg(V2, F2) < FOLD_CREASE_DEG
    mesh2 = _core.DropMesh(V2, F2)
    assert _core.drop_repair_folds(mesh2, 20, FOLD_CREASE_DEG)["creases"] == 0
    np.testing.assert_array_equal(np.asarray(mesh2.V), V2)


def pleated_sphere(theta1=0.4, theta2=1.4, k=0.4):
    """Unit sphere whose polar band [theta1, theta2] is folded into a Z (a pleat): the band's
    middle runs backwards, θ' = θ1 + L(s + k sin 2πs), s = (θ − θ1)/L, reversed where
    1 + 2πk cos 2πs < 0 — a fold several rings wide, like a crumpled fresh seam."""
    V, F = sphere_mesh(1.0, 0.1)
    r = np.linalg.norm(V, axis=1)
    th = np.arccos(np.clip(V[:, 2] / r, -1, 1))
    ph = np.arctan2(V[:, 1], V[:, 0])
    L = theta2 - theta1
    s = (th - theta1) / L
    band = (s > 0) & (s < 1)
    th[band] = theta1 + L * (s[band] + k * np.sin(2 * np.pi * s[band]))
    return np.c_[r * np.sin(th) * np.cos(ph), r * np.sin(th) * np.sin(ph), r * np.cos(th)], F


def test_a_pleat_the_corner_moves_leave_folded_is_untangled_over_a_grown_region():
    V, F = pleated_sphere()
    plain = _core.DropMesh(V, F)
    r0 = _core.drop_repair_folds(plain, 20, FOLD_CREASE_DEG, 0)
    assert r0["remaining"] > 0 and r0["grown"] == 0          # corner moves alone leave folds
    assert _core.drop_mesh_health(plain)["inverted_faces"] == r0["remaining"]
    grown = _core.DropMesh(V, F)
    r3 = _core.drop_repair_folds(grown, 20, FOLD_CREASE_DEG, 3)
    assert r3["grown"] == 1 and r3["remaining"] == 0
    h = _core.drop_mesh_health(grown)
    assert h["inverted_faces"] == 0 and h["degenerate_faces"] == 0 and h["non_manifold_edges"] == 0


def test_the_grown_repair_is_kept_only_when_it_leaves_fewer_folds():
    """Over pleats of several widths the grown repair never ends with more folded triangles
    than the plain one (where it would, the plain result is restored)."""
    for theta2 in (0.9, 1.4, 2.0):
        for k in (0.2, 0.3, 0.4):
            V, F = pleated_sphere(0.4, theta2, k)
            a, b = _core.DropMesh(V, F), _core.DropMesh(V, F)
            r0 = _core.drop_repair_folds(a, 20, FOLD_CREASE_DEG, 0)
            r3 = _core.drop_repair_folds(b, 20, FOLD_CREASE_DEG, 3)
            assert r3["remaining"] <= r0["remaining"]
            if not r3["grown"]:
                np.testing.assert_array_equal(np.asarray(a.V), np.asarray(b.V))
