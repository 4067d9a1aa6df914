"""The object's cross-section with the water plane and the contact-line
velocity of the film on it (thesis §3.3.1, eq 3.1, Fig 3.7).

The object is a closed, outward-oriented triangle mesh fixed in its own frame;
the water plane rises through it at height h (the object is lowered, §3.3).
`MeshSlicer.section(h)` returns the contact line Γs as closed polygons,
resampled to the thesis' 1 mm edge, each point with the boundary velocity

    u = v_d n (1 - cos θ) / sin θ                         (eq 3.1)

n the unit normal of the film boundary pointing out of the film (into the
object's cross-section), θ the angle between the object's tangent plane and
the water plane, measured so that θ = 0 where the surface faces straight down
(the first point to touch the water) and θ = 180° where it faces straight up
(the last one): cos θ = -n3_z for the outward surface normal n3. At θ → 180°
eq 3.1 is singular (the last point of a sphere, §3.6.1.3); the factor is
bounded at tan(θ_max/2) and every bounded point is counted.

Units: mm, mm/s. Loops are oriented with the object on their left (counter-
clockwise around a solid cross-section, clockwise around a hole in it).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Dihedral angle above which a mesh edge is a crease: the surface normal is not
# averaged across it (a plate's rim keeps its flat faces' exact normals).
CREASE_DEG = 30.0
# A contour corner sharper than this (turning angle, plan view) is kept as a
# polygon vertex when the contour is resampled.
CORNER_DEG = 20.0


@dataclass
class Section:
    """The contact line at one water height.

    loops     list of (k,2) float64 polygons [mm], closed implicitly, object on the left
    normal3   list of (k,3) unit outward surface normals at the polygon points
    normal2   list of (k,2) unit film-boundary normals (out of the film, into the object)
    theta     list of (k,) radians, eq 3.1's angle at each point
    factor    list of (k,) (1 - cos θ)/sin θ after the bound
    bounded   list of (k,) bool, True where θ exceeded θ_max and the factor was capped
    dropped_loops  loops shorter than the minimum perimeter (left out of Γs)
    """

    height: float
    loops: list[np.ndarray] = field(default_factory=list)
    normal3: list[np.ndarray] = field(default_factory=list)
    normal2: list[np.ndarray] = field(default_factory=list)
    theta: list[np.ndarray] = field(default_factory=list)
    factor: list[np.ndarray] = field(default_factory=list)
    bounded: list[np.ndarray] = field(default_factory=list)
    dropped_loops: int = 0

    @property
    def n_points(self) -> int:
        return int(sum(len(p) for p in self.loops))

    def velocity(self, dip_speed_mm_s: float) -> list[np.ndarray]:
        """Eq 3.1 per loop: (k,2) mm/s, u = v_d n (1-cos θ)/sin θ."""
        return [dip_speed_mm_s * f[:, None] * n for f, n in zip(self.factor, self.normal2)]


def boundary_factor(theta: np.ndarray, theta_max: float) -> tuple[np.ndarray, np.ndarray]:
    """(1 - cos θ)/sin θ = tan(θ/2) of eq 3.1, bounded at θ_max (radians).

    Returns (factor, bounded): bounded is True where θ > θ_max. tan(θ/2) is the
    same expression without the 0/0 at θ = 0.
    """
    theta = np.asarray(theta, dtype=np.float64)
    bounded = theta > theta_max
    return np.tan(0.5 * np.minimum(theta, theta_max)), bounded


def theta_from_normal(n3: np.ndarray) -> np.ndarray:
    """θ of eq 3.1 from unit outward surface normals (k,3): cos θ = -n_z (radians)."""
    return np.arccos(np.clip(-np.asarray(n3)[..., 2], -1.0, 1.0))


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


class MeshSlicer:
    """Cross-sections of a closed, outward-oriented triangle mesh with z = h.

    V (n,3) mm, F (m,3) int (counter-clockwise seen from outside).
    Per-mesh tables (edges, face normals, crease flags) are built once.
    """

    def __init__(self, V: np.ndarray, F: np.ndarray):
        self.V = np.ascontiguousarray(V, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        m = len(self.F)
        fn = np.cross(self.V[self.F[:, 1]] - self.V[self.F[:, 0]], self.V[self.F[:, 2]] - self.V[self.F[:, 0]])
        self.face_normal = _unit(fn)
        directed = np.stack([self.F, np.roll(self.F, -1, axis=1)], axis=2).reshape(-1, 2)  # face-edge 3f+j
        und = np.sort(directed, axis=1)
        self.edges, edge_id = np.unique(und, axis=0, return_inverse=True)
        self.face_edge = edge_id.reshape(m, 3)  # face-edge j runs from corner j to j+1
        ne = len(self.edges)
        # the two faces of each edge (closed manifold mesh)
        order = np.argsort(edge_id, kind="stable")
        faces_of = np.repeat(np.arange(m), 3)[order].reshape(-1, 2) if len(order) == 2 * ne else None
        if faces_of is None:
            raise ValueError("MeshSlicer needs a closed manifold mesh (every edge in exactly two faces)")
        self.edge_faces = faces_of
        n_sum = self.face_normal[faces_of[:, 0]] + self.face_normal[faces_of[:, 1]]
        cos_dihedral = np.einsum("ij,ij->i", self.face_normal[faces_of[:, 0]], self.face_normal[faces_of[:, 1]])
        self.edge_crease = cos_dihedral < np.cos(np.radians(CREASE_DEG))
        self.edge_normal = _unit(n_sum)
        self.zmin = float(self.V[:, 2].min())
        self.zmax = float(self.V[:, 2].max())
        self._start_of = np.full(ne, -1, dtype=np.int64)
        self.z_sorted = np.sort(self.V[:, 2])

    # ------------------------------------------------------------------ raw contour

    def raw_loops(self, h: float):
        """Exact cross-section polygons (crossing points on mesh edges) at z = h.

        Returns a list of (points (k,2), seg_n_start (k,3), seg_n_end (k,3)):
        segment i runs from point i to point i+1 inside one face; its surface
        normal varies linearly from seg_n_start[i] to seg_n_end[i] (the face
        normal at crease crossings, the edge-averaged normal elsewhere).
        A plane through a vertex is moved up by ~1e-9 of the mesh height.
        """
        V, F = self.V, self.F
        # A vertex on the plane gives zero-length segments of ambiguous
        # direction: move the plane off vertex heights (by ~1e-9 of the size).
        tol = 1e-9 * max(self.zmax - self.zmin, 1.0)
        zs = self.z_sorted
        for _ in range(8):
            j = np.searchsorted(zs, h)
            near = [zs[i] for i in (j - 1, j) if 0 <= i < len(zs) and abs(zs[i] - h) <= tol]
            if not near:
                break
            h = max(near) + 2 * tol
        above = V[:, 2] >= h
        fa = above[F]
        cnt = fa.sum(axis=1)
        faces = np.flatnonzero((cnt == 1) | (cnt == 2))
        if len(faces) == 0:
            return []
        fa = fa[faces]
        # the two crossing face-edges of each face (corner j to j+1)
        crosses = fa != np.roll(fa, -1, axis=1)  # (s,3), two True per row
        loc = np.argsort(~crosses, axis=1, kind="stable")[:, :2]
        e_ids = np.take_along_axis(self.face_edge[faces], loc, axis=1)  # (s,2)
        a, b = self.edges[e_ids, 0], self.edges[e_ids, 1]
        za, zb = V[a, 2], V[b, 2]
        t = (h - za) / (zb - za)
        pts = V[a] + t[..., None] * (V[b] - V[a])  # (s,2,3)
        # orient every segment along z × n_face: the object then lies on its left
        nf = self.face_normal[faces]
        tangent = np.stack([-nf[:, 1], nf[:, 0]], axis=1)
        d = pts[:, 1, :2] - pts[:, 0, :2]
        swap = np.einsum("ij,ij->i", d, tangent) < 0
        e_ids[swap] = e_ids[swap][:, ::-1]
        pts[swap] = pts[swap][:, ::-1]
        # walk the segments: the one starting on the edge where this one ends
        start_of = self._start_of
        start_of[e_ids[:, 0]] = np.arange(len(faces))
        loops = []
        visited = np.zeros(len(faces), dtype=bool)
        p_start = pts[:, 0, :2]
        for s0 in range(len(faces)):
            if visited[s0]:
                continue
            seq = []
            s = s0
            while not visited[s]:
                visited[s] = True
                seq.append(s)
                s = start_of[e_ids[s, 1]]
                if s < 0:  # open contour: the mesh is not closed here
                    break
            seq = np.asarray(seq, dtype=np.int64)
            f = faces[seq]
            e0, e1 = e_ids[seq, 0], e_ids[seq, 1]
            n_face = self.face_normal[f]
            n0 = np.where(self.edge_crease[e0][:, None], n_face, self.edge_normal[e0])
            n1 = np.where(self.edge_crease[e1][:, None], n_face, self.edge_normal[e1])
            loops.append((p_start[seq].copy(), n0, n1))
        start_of[e_ids[:, 0]] = -1
        return loops

    # ------------------------------------------------------------------ resampled Γs

    def section(self, h: float, edge_mm: float = 1.0, theta_max: float = np.radians(170.0),
                min_perimeter_mm: float | None = None) -> Section:
        """Γs at water height h, resampled to edges of at most `edge_mm`, with eq 3.1.

        Corners sharper than CORNER_DEG stay polygon vertices; between them the
        points are spaced uniformly by arc length. Loops shorter than
        `min_perimeter_mm` (default edge_mm/4) are dropped and counted.
        """
        if min_perimeter_mm is None:
            min_perimeter_mm = 0.25 * edge_mm
        sec = Section(height=float(h))
        for pts, n0, n1 in self.raw_loops(h):
            seg = np.roll(pts, -1, axis=0) - pts
            seg_len = np.linalg.norm(seg, axis=1)
            perim = float(seg_len.sum())
            if perim < min_perimeter_mm or len(pts) < 3:
                sec.dropped_loops += 1
                continue
            keep = seg_len > 1e-9 * max(perim, 1.0)
            pts, n0, n1, seg, seg_len = pts[keep], n0[keep], n1[keep], seg[keep], seg_len[keep]
            if len(pts) < 3:
                sec.dropped_loops += 1
                continue
            q, n3 = _resample_loop(pts, n0, n1, seg, seg_len, edge_mm)
            n3 = _unit(n3)
            # film-boundary normal: left of the loop direction (into the object),
            # averaged over the two polygon edges at each point
            d = np.roll(q, -1, axis=0) - q
            left = _unit(np.stack([-d[:, 1], d[:, 0]], axis=1))
            n2 = _unit(left + np.roll(left, 1, axis=0))
            theta = theta_from_normal(n3)
            factor, bounded = boundary_factor(theta, theta_max)
            sec.loops.append(q)
            sec.normal3.append(n3)
            sec.normal2.append(n2)
            sec.theta.append(theta)
            sec.factor.append(factor)
            sec.bounded.append(bounded)
        return sec


def _resample_loop(pts, n0, n1, seg, seg_len, edge_mm):
    """Resample a closed polygon to edges <= edge_mm, keeping sharp corners.

    pts (k,2); segment i from pts[i] to pts[i+1] with normals n0[i] -> n1[i].
    Returns (q (r,2), n3 (r,3) un-normalised normals at q).
    """
    k = len(pts)
    d_in = np.roll(seg, 1, axis=0)
    cos_turn = np.einsum("ij,ij->i", seg, d_in) / np.maximum(seg_len * np.roll(seg_len, 1), 1e-300)
    corner = cos_turn < np.cos(np.radians(CORNER_DEG))
    s_cum = np.r_[0.0, np.cumsum(seg_len)]  # arc length at pts[i], s_cum[k] = perimeter
    perim = s_cum[-1]
    anchors = np.flatnonzero(corner)
    if len(anchors) == 0:
        anchors = np.array([0])
    # arc-length stations: uniform between consecutive anchors
    stations = []
    for j, a in enumerate(anchors):
        s_a = s_cum[a]
        s_b = s_cum[anchors[(j + 1) % len(anchors)]] if j + 1 < len(anchors) else s_cum[anchors[0]] + perim
        length = s_b - s_a
        nseg = max(1, int(np.ceil(length / edge_mm - 1e-9)))
        stations.append(s_a + length * np.arange(nseg) / nseg)
    s = np.concatenate(stations)
    # at least 6 points so a tiny loop is still a fair polygon
    if len(s) < 6:
        s = s_cum[anchors[0]] + perim * np.arange(6) / 6.0
    s = np.mod(s, perim)
    i = np.clip(np.searchsorted(s_cum, s, side="right") - 1, 0, k - 1)
    t = (s - s_cum[i]) / np.maximum(seg_len[i], 1e-300)
    t = np.clip(t, 0.0, 1.0)
    q = pts[i] + t[:, None] * seg[i]
    n3 = (1 - t)[:, None] * n0[i] + t[:, None] * n1[i]
    # at a kept corner (t == 0) the incoming segment's end normal counts too
    at_corner = (t <= 1e-12) & corner[i]
    if np.any(at_corner):
        prev = (i[at_corner] - 1) % k
        n3[at_corner] = _unit(n3[at_corner]) + _unit(n1[prev])
    return q, n3
