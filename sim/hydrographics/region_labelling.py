"""Multi-immersion segmentation as a labelling of the model's triangles (thesis
§3.5.1, issue 21): which dip prints each triangle, so that the regions are few
and large and their seams short.

Energy of a labelling L (one dip index per triangle):

    E(L) = Σ_f a_f (σ1_f,L(f) − 1)  +  λ Σ_(f,g) ℓ_fg c_fg [L(f) ≠ L(g)]

    a_f      triangle area (mm²); σ1_f,i the fast Stokes stretch of dip i on f
             (eq 3.6); the data term is infinite where dip i's film does not
             land on f (it cannot print there)
    ℓ_fg     length (mm) of the edge triangles f and g share
    c_fg     1 on flat and convex edges, falling linearly to CREASE_FLOOR at a
             concave crease of CREASE_ANGLE_DEG or more: a seam hides best in a
             valley, where the film meets it last and the eye sees it least
    λ        `--seam-cost` (mm): how much stretch-area one mm of seam is worth

The per-triangle least-stretch rule of §3.5.1 is λ = 0. E is a Potts energy,
so alpha-expansion (Boykov, Veksler & Zabih 2001) finds a labelling within a
factor 2·max(c)/min(c) of the optimum; each expansion move is one minimum s-t
cut (Kolmogorov & Zabih 2004), solved by scipy's maximum_flow (Dinic; BSD, a
dependency already). Capacities are integers: the energy is quantised to
QUANTUM of its total, far below the stretch differences that matter.

Triangles no dip reaches keep label -1 and take no part (their edges cost
nothing: the seam there is the unreached border, reported on its own).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, maximum_flow

from fabsim.sim import model_io

SEAM_COST_MM = 1.0
MIN_REGION_AREA_MM2 = 80.0
CREASE_ANGLE_DEG = 60.0
CREASE_FLOOR = 0.25
EXPANSION_CYCLES = 8
# integer capacities: the largest finite energy maps to 1/QUANTUM units (int32 flow)
QUANTUM = 1e-7


def face_adjacency(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangle pairs sharing an edge of a (closed, manifold) mesh.

    vertices (V,3) mm, faces (F,3). Returns pairs (E,2) face ids, length (E,) mm
    of the shared edge, concave (E,) radians: the dihedral bend of a valley edge
    (0 on convex and flat edges). Edges with other than two triangles are left out.
    """
    f = np.asarray(faces, dtype=np.int64)
    v = np.asarray(vertices, dtype=np.float64)
    side = np.sort(np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1), axis=2).reshape(-1, 2)
    owner = np.repeat(np.arange(len(f)), 3)
    key = side[:, 0] * (len(v) + 1) + side[:, 1]
    o = np.argsort(key, kind="stable")
    key, owner, side = key[o], owner[o], side[o]
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    count = np.diff(np.r_[start, len(key)])
    two = start[count == 2]
    pairs = np.c_[owner[two], owner[two + 1]]
    ends = side[two]
    length = np.linalg.norm(v[ends[:, 1]] - v[ends[:, 0]], axis=1)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    centroid = model_io.face_centroids(v, f)
    cosang = np.clip(np.einsum("ij,ij->i", n[pairs[:, 0]], n[pairs[:, 1]]), -1.0, 1.0)
    # a valley: g's centre lies above f's plane (outward normals); coplanar pairs are no crease
    valley = np.einsum("ij,ij->i", centroid[pairs[:, 1]] - centroid[pairs[:, 0]], n[pairs[:, 0]]) > 1e-9 * length
    concave = np.where(valley, np.arccos(cosang), 0.0)
    return pairs, length, concave


def seam_costs(length: np.ndarray, concave: np.ndarray, seam_cost_mm: float = SEAM_COST_MM) -> np.ndarray:
    """(E,) energy (mm²) of a seam along each shared edge: λ ℓ c (module doc)."""
    t = np.clip(np.asarray(concave) / np.radians(CREASE_ANGLE_DEG), 0.0, 1.0)
    return seam_cost_mm * np.asarray(length) * (1.0 - (1.0 - CREASE_FLOOR) * t)


def data_costs(face_stretch: np.ndarray, face_area: np.ndarray) -> np.ndarray:
    """(k,F) energy (mm²) of dip i printing triangle f: a_f (σ1 − 1), inf where not reached.

    face_stretch (k,F) σ1 (NaN where the dip's film does not land), face_area (F,) mm²."""
    s = np.asarray(face_stretch, dtype=np.float64)
    return np.where(np.isfinite(s), np.asarray(face_area)[None, :] * np.maximum(s - 1.0, 0.0), np.inf)


def labelling_energy(labels: np.ndarray, data: np.ndarray, pairs: np.ndarray, seam: np.ndarray) -> float:
    """E(L) of the module doc (labels (F,), -1 = not reached and free of cost)."""
    got = labels >= 0
    e = float(data[labels[got], np.flatnonzero(got)].sum())
    a, b = labels[pairs[:, 0]], labels[pairs[:, 1]]
    return e + float(seam[(a != b) & (a >= 0) & (b >= 0)].sum())


def _source_side(n: int, s_cap: np.ndarray, t_cap: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                 caps: np.ndarray) -> np.ndarray:
    """Minimum s-t cut of n nodes (node n = source, n+1 = sink): s->i capacity s_cap,
    i->t t_cap, i->j caps (int). Returns (n,) bool: on the source side."""
    idx = np.arange(n)
    r = np.r_[np.full(n, n), idx, rows]
    c = np.r_[idx, np.full(n, n + 1), cols]
    w = np.r_[s_cap, t_cap, caps].astype(np.int64)
    keep = w > 0
    g = sp.csr_matrix((w[keep].astype(np.int32), (r[keep], c[keep])), shape=(n + 2, n + 2))
    g.sum_duplicates()
    flow = maximum_flow(g, n, n + 1).flow
    # residual: capacity left forwards, and the flow itself backwards (flow is antisymmetric)
    res = (g - flow).tocsr()
    res.data = np.where(res.data > 0, 1, 0).astype(np.int32)
    res.eliminate_zeros()
    reach = breadth_first_order(res, n, directed=True, return_predecessors=False)
    side = np.zeros(n + 2, dtype=bool)
    side[reach] = True
    return side[:n]


def _expansion_move(alpha: int, labels: np.ndarray, data: np.ndarray, pairs: np.ndarray, seam: np.ndarray,
                    unit: float) -> np.ndarray:
    """One alpha-expansion move: the labelling within one expansion of `labels` towards
    `alpha` of least energy (binary x_f = 1: f takes alpha; sink side = 1)."""
    live = np.flatnonzero((labels >= 0) & (labels != alpha) & np.isfinite(data[alpha]))
    if len(live) == 0:
        return labels
    node = np.full(len(labels), -1)
    node[live] = np.arange(len(live))
    big = np.int64(2**30) // 4
    e1 = data[alpha, live]                                 # x = 1
    e0 = data[labels[live], live]                          # x = 0
    a, b = pairs[:, 0], pairs[:, 1]
    la, lb = labels[a], labels[b]
    free_a, free_b = node[a] >= 0, node[b] >= 0
    # an edge to a fixed triangle (alpha already, or not movable) is a unary term of the free one
    for f_side, g_lab, g_free in ((a, lb, free_b), (b, la, free_a)):
        one = (node[f_side] >= 0) & ~g_free & (g_lab >= 0)
        i = node[f_side[one]]
        np.add.at(e1, i, np.where(g_lab[one] != alpha, seam[one], 0.0))
        np.add.at(e0, i, np.where(g_lab[one] != labels[f_side[one]], seam[one], 0.0))
    both = free_a & free_b
    p, q, w = node[a[both]], node[b[both]], seam[both]
    A = np.where(la[both] != lb[both], w, 0.0)             # E(0,0); E(0,1) = E(1,0) = w, E(1,1) = 0
    # E = A + (C−A) x_p + (D−C) x_q + (B+C−A−D)(1−x_p) x_q with B = C = w, D = 0
    np.add.at(e1, p, w - A)
    np.add.at(e1, q, -w)
    pair_cap = 2 * w - A
    lo = np.minimum(e0, e1)
    e0, e1 = e0 - lo, e1 - lo
    q_int = lambda x: np.minimum(np.round(x / unit), big).astype(np.int64)   # noqa: E731
    s_cap = np.where(np.isfinite(e1), q_int(np.where(np.isfinite(e1), e1, 0.0)), big)
    t_cap = np.where(np.isfinite(e0), q_int(np.where(np.isfinite(e0), e0, 0.0)), big)
    src = _source_side(len(live), s_cap, t_cap, p, q, q_int(pair_cap))
    out = labels.copy()
    out[live[~src]] = alpha
    return out


def alpha_expansion(data: np.ndarray, pairs: np.ndarray, seam: np.ndarray, init: np.ndarray | None = None,
                    cycles: int = EXPANSION_CYCLES) -> tuple[np.ndarray, dict]:
    """Minimise E (module doc) by alpha-expansion.

    data (k,F) mm² (inf: not reachable), pairs (E,2) face ids, seam (E,) mm².
    init (F,) start labelling (default: least data cost). Returns labels (F,)
    (-1 where no label is finite) and an account {cycles, moves, energy_start,
    energy}. Stops when a whole cycle over the labels lowers E no more."""
    k = len(data)
    reach = np.isfinite(data).any(axis=0)
    labels = np.where(reach, np.argmin(data, axis=0), -1) if init is None else np.asarray(init).copy()
    finite = data[np.isfinite(data)]
    scale = float(finite.sum() + seam.sum()) if finite.size else 1.0
    unit = max(scale * QUANTUM, 1e-300)
    e_start = e = labelling_energy(labels, data, pairs, seam)
    moves = n_cycles = 0
    for n_cycles in range(1, cycles + 1):
        improved = False
        for alpha in range(k):
            cand = _expansion_move(alpha, labels, data, pairs, seam, unit)
            e_c = labelling_energy(cand, data, pairs, seam)
            if e_c < e - 1e-9 * max(abs(e), 1.0):
                labels, e, improved = cand, e_c, True
                moves += 1
        if not improved:
            break
    return labels, {"cycles": n_cycles, "moves": moves, "energy_start_mm2": e_start, "energy_mm2": e}
