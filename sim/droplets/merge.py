"""Merging of touching drops (thesis §2.4.3) and rebuilding the scene's drop mesh.

Detection is the core's (`_core.drop_intersecting_pairs`: per-drop bounding boxes, then
edge–face tests on the faces inside the overlap box). The Boolean union — cut along the
intersection curves, classify pieces inside/outside, keep the outside, stitch — is
manifold3d's exact, robust union, with each vertex's velocity carried as a vertex property
(interpolated on the new vertices of the cut). If the union fails (e.g. a self-intersecting
input, which the thesis does not test for in real time), the merge is postponed to a later
step, as §2.4.3 says. The volume lost in the cut is restored by the global correction
against the summed rest volume.
"""
from __future__ import annotations

import numpy as np

from fabsim import _core


def _drop_arrays(mesh, drop: int):
    """(V, F, vel) of one drop, F re-indexed to its own vertices."""
    dv = mesh.drop_of_vertex
    F = mesh.F
    keep_f = dv[F[:, 0]] == drop
    idx = np.flatnonzero(dv == drop)
    remap = np.full(len(dv), -1, np.int64)
    remap[idx] = np.arange(len(idx))
    return mesh.V[idx], remap[F[keep_f]], mesh.velocity[idx]


def union_of_drops(mesh, a: int, b: int):
    """Boolean union of drops a and b: (V, F, vel) of one closed manifold, or None when the
    union failed or did not join them into a single piece (the merge is then postponed)."""
    import manifold3d as mf

    parts = []
    for d in (a, b):
        V, F, vel = _drop_arrays(mesh, d)
        P = np.ascontiguousarray(np.c_[V, vel], dtype=np.float64)
        m = mf.Manifold(mf.Mesh64(vert_properties=P, tri_verts=np.ascontiguousarray(F, dtype=np.uint64)))
        if m.status() != mf.Error.NoError or m.is_empty():
            return None
        parts.append(m)
    u = parts[0] + parts[1]
    if u.status() != mf.Error.NoError or u.is_empty() or len(u.decompose()) != 1:
        return None
    out = u.to_mesh64()
    P = np.asarray(out.vert_properties, dtype=np.float64)
    T = np.asarray(out.tri_verts, dtype=np.int64)
    # Vertices duplicated along property seams (each side of the cut keeps its own
    # velocity) are welded back through manifold's merge vectors; velocities averaged.
    n = len(P)
    to = np.arange(n)
    mf_from = np.asarray(out.merge_from_vert, dtype=np.int64)
    mf_to = np.asarray(out.merge_to_vert, dtype=np.int64)
    if len(mf_from):
        to[mf_from] = mf_to
    used, inv = np.unique(to, return_inverse=True)
    Fn = inv[T]
    Vn = P[used, :3]
    vel = np.zeros((len(used), 3))
    cnt = np.zeros(len(used))
    np.add.at(vel, inv, P[:, 3:6])
    np.add.at(cnt, inv, 1.0)
    vel /= cnt[:, None]
    keep = (Fn[:, 0] != Fn[:, 1]) & (Fn[:, 1] != Fn[:, 2]) & (Fn[:, 0] != Fn[:, 2])
    Fn = Fn[keep].astype(np.int32)
    originals = np.concatenate([_drop_arrays(mesh, d)[0] for d in (a, b)])
    Vn = smooth_seam(Vn, Fn, originals)
    return Vn, Fn, vel


SEAM_RINGS = 2
SEAM_ITERATIONS = 5


def smooth_seam(V, F, originals, rings=SEAM_RINGS, iterations=SEAM_ITERATIONS, lam=0.5):
    """Fill in the knife-sharp crease along the intersection curve of a fresh union.

    Two drops are united a step after they first cross, when their surfaces meet at a
    crease of a few tens of degrees; the faces on its two sides look at each other and the
    first steps of the opening bridge fold them back to back. The thesis leaves the crease to
    the surface tension (§2.4.3); here the vertices the cut created (not at an original
    position) and `rings` rings around them are Laplacian-smoothed `iterations` times in
    3D, which rounds the crease at the mesh scale. The volume this adds is removed by the
    global correction against the summed rest volume."""
    from scipy import sparse

    key = lambda P: np.round(P, 9).view([("x", float), ("y", float), ("z", float)]).ravel()
    new = ~np.isin(key(np.ascontiguousarray(V)), key(np.ascontiguousarray(originals)))
    if not new.any():
        return V
    n = len(V)
    i = np.r_[F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0]]
    j = np.r_[F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2]]
    A = sparse.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    A.data[:] = 1.0
    region = new.copy()
    for _ in range(rings):
        region |= (A @ region.astype(float)) > 0
    deg = np.asarray(A.sum(axis=1)).ravel()
    V = V.copy()
    for _ in range(iterations):
        c = (A @ V) / np.maximum(deg, 1)[:, None]
        V[region] += lam * (c[region] - V[region])
    return V


def rebuild_mesh(pieces, rest_volumes):
    """A new DropMesh from pieces [(V, F, vel)], each one drop (or several, with the
    matching rest volumes in order of first vertex); rest volumes set per drop."""
    Vs, Fs, vs, origin = [], [], [], []
    off = 0
    for k, (V, F, vel) in enumerate(pieces):
        Vs.append(V)
        Fs.append(np.asarray(F, np.int64) + off)
        vs.append(vel)
        origin.append(np.full(len(V), k))
        off += len(V)
    V = np.concatenate(Vs) if Vs else np.zeros((0, 3))
    F = np.concatenate(Fs).astype(np.int32) if Fs else np.zeros((0, 3), np.int32)
    m = _core.DropMesh(V, F)
    m.velocity = np.concatenate(vs) if vs else np.zeros((0, 3))
    origin = np.concatenate(origin) if origin else np.zeros(0, int)
    dv = m.drop_of_vertex
    rest = np.zeros(m.n_drops)
    for d in range(m.n_drops):
        rest[d] = rest_volumes[int(origin[np.flatnonzero(dv == d)[0]])]
    m.rest_volume = [float(x) for x in rest]
    return m


def split_into_drops(mesh):
    """[(V, F, vel)] per drop and their rest volumes, in drop order."""
    return [_drop_arrays(mesh, d) for d in range(mesh.n_drops)], list(mesh.rest_volume)


def merge_touching(mesh, cull_boxes: bool = True):
    """§2.4.3 on the whole scene: every pair of drops that touch is united (a drop touching
    several merges with one of them this step, the others next step). Returns
    (mesh, merged pairs, postponed pairs); the same mesh object when nothing merged.
    cull_boxes=False tests every pair on all faces (--all-operators)."""
    pairs = _core.drop_intersecting_pairs(mesh, cull_boxes)
    if not pairs:
        return mesh, 0, 0
    pieces, rest = split_into_drops(mesh)
    taken: set[int] = set()
    merged = postponed = 0
    new_pieces, new_rest = [], []
    for a, b in pairs:
        if a in taken or b in taken:
            continue
        u = union_of_drops(mesh, a, b)
        if u is None:
            postponed += 1
            continue
        taken.update((a, b))
        new_pieces.append(u)
        new_rest.append(rest[a] + rest[b])
        merged += 1
    if not merged:
        return mesh, 0, postponed
    for d in range(mesh.n_drops):
        if d not in taken:
            new_pieces.append(pieces[d])
            new_rest.append(rest[d])
    return rebuild_mesh(new_pieces, new_rest), merged, postponed
