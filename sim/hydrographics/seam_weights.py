"""Seam weights of multi-immersion (thesis §3.5.3, eq 3.7).

Each dipping direction i colours a region Θ_i of the model (the vertices
whose least-stretch direction is i). Its print weight at vertex j is

    w_ij = 1                      for j in Θ_i
    w_ij = 1 - d_ij / H           for d_ij <= H  (d_ij: geodesic distance from j to Θ_i's boundary)
    w_ij = 0                      otherwise,

then normalised over the directions, w_ij / Σ_i w_ij, so every covered point
receives the ink of one dip in total. A direction whose film never reaches
vertex j prints nothing there (w_ij = 0): the weights of a covered vertex still
sum to 1 (its own region's weight is 1), an uncovered one has all weights 0.
H = 5 mm in the thesis (`--seam-width`). After normalisation the cross-fade
runs from the boundary to H into each neighbouring region (a seam H wide on
either side).

Boundary of Θ_i: the regions are vertex sets, so the boundary is the curve
through the midpoints of the mesh edges whose two vertices lie on different
sides (within each triangle with mixed corners: one straight segment).

Geodesic distance to it: Dijkstra on the Steiner-point graph of the surface
(Lanthier, Maheshwari & Sack 2001): every mesh edge gets k evenly spaced
points, and all vertices and edge points of a triangle are joined by straight
segments inside it, so shortest paths may cross triangles in (nearly) any
direction instead of following the edges; the boundary's own triangles seed
the search with the exact in-plane distance of their points to the segment.
The error falls with k (about as 1/k²; plain edge Dijkstra, k = 0, is 20-40 %
too long here). Measured, k = 4 (the default): on a jittered plane within
10 mm of a wavy boundary ≤ 0.15 mm (median 0.03 mm); on an Ø40 mm icosphere
≤ 0.08 mm against the great-circle distance (tests/sim/hydrographics/test_multi_immersion.py
checks the band width against both).
"""
from __future__ import annotations

import numpy as np

SEAM_WIDTH_MM = 5.0
# Steiner points per mesh edge of the geodesic graph (see the module doc); fewer
# on large meshes, whose edges are short anyway: the graph has (3 + 3k)(2 + 3k)/2
# segments per triangle
STEINER_POINTS = 4
STEINER_SEGMENT_BUDGET = 6_000_000


def steiner_points_for(n_faces: int) -> int:
    """k per edge: STEINER_POINTS, reduced so the graph stays within the segment budget."""
    for k in range(STEINER_POINTS, 0, -1):
        if n_faces * (3 + 3 * k) * (2 + 3 * k) // 2 <= STEINER_SEGMENT_BUDGET:
            return k
    return 1


def boundary_segments(faces: np.ndarray, inside: np.ndarray) -> list:
    """The boundary of a vertex set as segments inside triangles.

    faces (m,3) int, inside (n,) bool. Returns a list of curves for
    MeshFastMarchingDistance, one per triangle with mixed corners: two surface
    points [(face, [b0, b1, b2]), (face, [..])] at the midpoints of its two
    mixed edges (barycentric in that face's corner order).
    """
    f = np.asarray(faces, dtype=np.int64)
    ins = np.asarray(inside, dtype=bool)[f]               # (m,3)
    n_in = ins.sum(axis=1)
    mixed = np.flatnonzero((n_in == 1) | (n_in == 2))
    curves = []
    for t in mixed:
        # the odd corner (the one alone on its side) and its two edges
        odd = int(np.flatnonzero(ins[t] == (n_in[t] == 1))[0])
        pts = []
        for other in ((odd + 1) % 3, (odd + 2) % 3):
            b = [0.0, 0.0, 0.0]
            b[odd], b[other] = 0.5, 0.5
            pts.append((int(t), b))
        curves.append(pts)
    return curves


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p (...,3) to segments [a, b] (broadcast)."""
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


class GeodesicDistance:
    """Geodesic distances on one triangle mesh (Steiner-point Dijkstra, see the module doc).

    vertices (n,3) mm, faces (m,3); steiner_points k per edge (4).
    The graph is built once; every query is one Dijkstra run from a super source.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, steiner_points: int = STEINER_POINTS):
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        k = int(steiner_points)
        self.steiner_points = k
        v, f = self.vertices, self.faces
        nv = len(v)
        side = np.sort(np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1), axis=2)   # (m,3,2)
        edges, eid = np.unique(side.reshape(-1, 2), axis=0, return_inverse=True)
        eid = eid.reshape(-1, 3)
        t = (np.arange(k) + 1.0) / (k + 1.0)
        pts = v[edges[:, 0]][:, None, :] + t[None, :, None] * (v[edges[:, 1]] - v[edges[:, 0]])[:, None, :]
        self.points = np.r_[v, pts.reshape(-1, 3)]                     # graph nodes (N,3)
        # each triangle's nodes: its corners and the k points on each of its sides
        self.face_nodes = np.c_[f, (nv + eid[:, :, None] * k + np.arange(k)[None, None, :]).reshape(len(f), -1)]
        ii, jj = np.triu_indices(self.face_nodes.shape[1], 1)
        a = self.face_nodes[:, ii].ravel()
        b = self.face_nodes[:, jj].ravel()
        n_all = len(self.points)
        key, first = np.unique(np.minimum(a, b) * n_all + np.maximum(a, b), return_index=True)
        a, b = a[first], b[first]        # a side's segments are shared by its two triangles: once
        w = np.linalg.norm(self.points[a] - self.points[b], axis=1)
        self._a, self._b, self._w = a, b, w

    def _solve(self, src_nodes: np.ndarray, src_dist: np.ndarray, limit: float) -> np.ndarray:
        import scipy.sparse as sp
        from scipy.sparse.csgraph import dijkstra

        n_all = len(self.points)
        o = np.lexsort((src_dist, src_nodes))
        src_nodes, src_dist = src_nodes[o], src_dist[o]
        keep = np.r_[True, src_nodes[1:] != src_nodes[:-1]]           # the nearest seed per node
        src_nodes, src_dist = src_nodes[keep], np.maximum(src_dist[keep], 1e-12)  # (a 0 weight is no edge)
        rows = np.r_[self._a, self._b, np.full(len(src_nodes), n_all)]
        cols = np.r_[self._b, self._a, src_nodes]
        g = sp.csr_matrix((np.r_[self._w, self._w, src_dist], (rows, cols)), shape=(n_all + 1, n_all + 1))
        d = dijkstra(g, directed=True, indices=n_all, limit=limit)
        return np.asarray(d[: len(self.vertices)], dtype=np.float64)

    def to_region_boundary(self, inside: np.ndarray, limit: float = np.inf) -> np.ndarray:
        """(n,) mm: distance from every vertex to the boundary of the vertex set `inside`
        (inf beyond `limit`, on components the boundary does not reach, or with no boundary)."""
        curves = boundary_segments(self.faces, inside)
        if not curves:
            return np.full(len(self.vertices), np.inf)
        tf = np.array([c[0][0] for c in curves])
        corners = self.vertices[self.faces[tf]]                                   # (s,3,3)
        m0 = np.einsum("sc,scd->sd", np.array([c[0][1] for c in curves]), corners)
        m1 = np.einsum("sc,scd->sd", np.array([c[1][1] for c in curves]), corners)
        q = self.face_nodes[tf]                                                   # (s, 3+3k)
        dq = _segment_distance(self.points[q], m0[:, None, :], m1[:, None, :])    # exact: the triangle is flat
        return self._solve(q.ravel(), dq.ravel(), limit)

    def to_vertices(self, sources, limit: float = np.inf) -> np.ndarray:
        """(n,) mm: distance from every vertex to the nearest of the vertex ids `sources`."""
        s = np.asarray(sources, dtype=np.int64).reshape(-1)
        return self._solve(s, np.zeros(len(s)), limit)


def seam_weights(vertices: np.ndarray, faces: np.ndarray, region: np.ndarray, covered: np.ndarray,
                 seam_width_mm: float = SEAM_WIDTH_MM, geodesic: GeodesicDistance | None = None):
    """Eq 3.7 weights of every direction at every vertex.

    vertices (n,3) mm, faces (m,3); region (n,) int: the direction (0..k-1)
    whose region holds the vertex, -1 where no direction covers it;
    covered (k,n) bool: direction i's film reaches vertex j.
    Returns (weights (k,n) normalised, raw (k,n) before normalisation,
    distance (k,n) mm to Θ_i's boundary (0 inside Θ_i)).
    """
    region = np.asarray(region, dtype=np.int64)
    covered = np.asarray(covered, dtype=bool)
    k, n = covered.shape
    if not (np.isfinite(seam_width_mm) and seam_width_mm > 0):
        raise ValueError("seam width must be positive")
    geo = geodesic or GeodesicDistance(vertices, faces, steiner_points_for(len(faces)))
    raw = np.zeros((k, n))
    dist = np.full((k, n), np.inf)
    for i in range(k):
        ins = region == i
        if not ins.any():
            continue
        d = geo.to_region_boundary(ins, limit=2.0 * seam_width_mm)
        d[ins] = 0.0
        dist[i] = d
        w = np.clip(1.0 - d / seam_width_mm, 0.0, 1.0)
        w[ins] = 1.0
        raw[i] = np.where(covered[i], w, 0.0)
    s = raw.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        weights = np.where(s > 0, raw / np.where(s > 0, s, 1.0), 0.0)
    return weights, raw, dist
