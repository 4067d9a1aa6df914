"""Shared geometry kernels of the core: MeshBVH, SDF grid, per-pixel pattern map.

Every check compares against an independent reference (brute force in numpy,
analytic distance functions, exact pixel-centre geometry), never against
numbers the kernels produced before.
"""
import numpy as np
import pytest
import trimesh

from fabsim import _core


# ---------------------------------------------------------------- references

def brute_closest(P, V, F):
    """Unsigned distance from each P to the triangle soup (V, F), brute force.

    Independent of Ericson's region test: project onto each triangle's plane;
    if the projection is inside, that is the closest point, else the closest
    point is on one of the three edges.
    """
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]  # (m,3)
    N = np.cross(B - A, C - A)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    d = P[:, None, :] - A[None]  # (k,m,3)
    h = np.einsum("kmi,mi->km", d, N)
    proj = P[:, None, :] - h[..., None] * N[None]

    def inside(X):
        c0 = np.einsum("kmi,mi->km", np.cross(B - A, X - A), N)
        c1 = np.einsum("kmi,mi->km", np.cross(C - B, X - B), N)
        c2 = np.einsum("kmi,mi->km", np.cross(A - C, X - C), N)
        return (c0 >= 0) & (c1 >= 0) & (c2 >= 0)

    def seg(X, U, W):
        e = W - U
        t = np.clip(np.einsum("kmi,mi->km", X - U, e) / np.einsum("mi,mi->m", e, e), 0, 1)
        Q = U + t[..., None] * e
        return np.linalg.norm(X - Q, axis=-1)

    Pk = np.broadcast_to(P[:, None, :], d.shape)
    dist = np.minimum(np.minimum(seg(Pk, A, B), seg(Pk, B, C)), seg(Pk, C, A))
    dist = np.where(inside(proj), np.abs(h), dist)
    return dist.min(axis=1)


def box_sdf(P, half):
    """Exact signed distance of an axis-aligned box centred at the origin."""
    q = np.abs(P) - half
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = np.minimum(q.max(axis=1), 0)
    return outside + inside


def as_mesh(m):
    return np.ascontiguousarray(m.vertices, dtype=np.float64), np.ascontiguousarray(m.faces, dtype=np.int32)


@pytest.fixture
def threads():
    """Restore the thread count after a test changes it."""
    n = _core.get_num_threads()
    yield
    _core.set_num_threads(n)


# ---------------------------------------------------------------- MeshBVH

def test_closest_points_match_brute_force():
    rng = np.random.default_rng(1)
    m = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    V, F = as_mesh(m)
    V = V * (1 + 0.15 * rng.standard_normal((len(V), 1)))  # bumpy, not a sphere
    bvh = _core.MeshBVH(V, F)
    assert bvh.n_vertices == len(V) and bvh.n_faces == len(F)
    # Far, near and on-surface queries (the near ones hit edges and vertices).
    P = np.vstack([rng.uniform(-20, 20, (150, 3)),
                   V[rng.integers(0, len(V), 50)] + 0.3 * rng.standard_normal((50, 3)),
                   V[F[:40]].mean(axis=1)])
    dist, face, bary, point = bvh.closest_points(P)
    assert dist.dtype == np.float64 and face.dtype == np.int32
    assert bary.shape == (len(P), 3) and point.shape == (len(P), 3)
    ref = brute_closest(P, V, F)
    np.testing.assert_allclose(dist, ref, rtol=0, atol=1e-10)
    # The reported point is on the reported face, at the reported distance.
    np.testing.assert_allclose(np.einsum("ki,kij->kj", bary, V[F[face]]), point, atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(point - P, axis=1), dist, atol=1e-10)
    assert (bary >= -1e-12).all() and np.allclose(bary.sum(axis=1), 1)
    np.testing.assert_allclose(dist[-40:], 0, atol=1e-10)


def test_closest_points_random_triangle_soup():
    rng = np.random.default_rng(2)
    V = rng.uniform(-5, 5, (300, 3))
    F = rng.integers(0, 300, (100, 3)).astype(np.int32)
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    P = rng.uniform(-7, 7, (300, 3))
    dist, face, bary, point = _core.MeshBVH(V, F).closest_points(P)
    np.testing.assert_allclose(dist, brute_closest(P, V, F), atol=1e-10)
    np.testing.assert_allclose(np.einsum("ki,kij->kj", bary, V[F[face]]), point, atol=1e-10)


def brute_first_hits(O, D, V, F, t_min=0.0):
    """Plane crossing of every ray with every triangle, kept when inside it (barycentric)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    t_out = np.full(len(O), np.inf)
    for i, (o, d) in enumerate(zip(O, D)):
        den = n @ d
        ok = np.abs(den) > 1e-12
        t = np.where(ok, np.einsum("ij,ij->i", n, a - o) / np.where(ok, den, 1.0), np.inf)
        p = o + t[:, None] * d
        area2 = np.einsum("ij,ij->i", n, n)
        w0 = np.einsum("ij,ij->i", np.cross(b - p, c - p), n) / area2
        w1 = np.einsum("ij,ij->i", np.cross(c - p, a - p), n) / area2
        inside = ok & (w0 >= 0) & (w1 >= 0) & (1 - w0 - w1 >= 0) & (t > t_min)
        if inside.any():
            t_out[i] = t[inside].min()
    return t_out


def test_first_ray_hits_match_brute_force():
    rng = np.random.default_rng(5)
    V = rng.uniform(-5, 5, (300, 3))
    F = rng.integers(0, 300, (120, 3)).astype(np.int32)
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    O = rng.uniform(-7, 7, (300, 3))
    D = rng.standard_normal((300, 3))
    t, face = _core.MeshBVH(V, F).first_ray_hits(O, D, 1e-9)
    ref = brute_first_hits(O, D, V, F, 1e-9)
    assert face.dtype == np.int32 and np.isfinite(ref).sum() > 50
    np.testing.assert_array_equal(np.isfinite(t), np.isfinite(ref))
    np.testing.assert_allclose(t[np.isfinite(t)], ref[np.isfinite(ref)], rtol=1e-9, atol=1e-9)
    assert np.all(face[~np.isfinite(t)] == -1) and np.all(face[np.isfinite(t)] >= 0)


def test_first_ray_hits_sphere_from_inside_and_outside():
    m = trimesh.creation.icosphere(subdivisions=4, radius=10.0)
    V, F = as_mesh(m)
    rng = np.random.default_rng(6)
    D = rng.standard_normal((200, 3))
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    bvh = _core.MeshBVH(V, F)
    t_in, _ = bvh.first_ray_hits(np.zeros((200, 3)), D)
    # from the centre every ray leaves through the inscribed polyhedron: between its in-radius and 10
    assert np.all((t_in > 9.9) & (t_in <= 10.0 + 1e-9))
    # from outside, aimed at the centre: the near side, at 20 - (about) 10; aimed away: nothing
    t_to, _ = bvh.first_ray_hits(20.0 * D, -D)
    t_away, f_away = bvh.first_ray_hits(20.0 * D, D)
    assert np.all((t_to >= 10.0 - 1e-9) & (t_to < 10.1))
    assert np.all(np.isinf(t_away)) and np.all(f_away == -1)


def test_signed_distance_sphere_vs_analytic():
    R = 15.0
    m = trimesh.creation.icosphere(subdivisions=4, radius=R)
    V, F = as_mesh(m)
    bvh = _core.MeshBVH(V, F)
    # The polyhedron lies between the inscribed radius of its faces and R.
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    r_in = np.abs(np.einsum("mi,mi->m", V[F[:, 0]], N / np.linalg.norm(N, axis=1, keepdims=True))).min()
    tol = R - r_in + 1e-9
    rng = np.random.default_rng(3)
    dirs = rng.standard_normal((2000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = rng.uniform(0.1 * R, 2.0 * R, 2000)
    P = dirs * r[:, None]
    sd = bvh.signed_distance(P)
    np.testing.assert_allclose(sd, r - R, atol=tol)
    away = np.abs(r - R) > tol
    assert np.array_equal(np.sign(sd[away]), np.sign(r[away] - R))
    # Points just inside / outside the polyhedron near vertices and edges.
    E = m.edges_unique
    Pe = (V[E[:, 0]] + V[E[:, 1]]) / 2
    for base in (V, Pe):
        nrm = base / np.linalg.norm(base, axis=1, keepdims=True)
        assert (bvh.signed_distance(base + 1e-3 * nrm) > 0).all()
        assert (bvh.signed_distance(base - 1e-3 * nrm) < 0).all()


def test_signed_distance_box_exact():
    ext = np.array([20.0, 12.0, 6.0])
    V, F = as_mesh(trimesh.creation.box(extents=ext))
    bvh = _core.MeshBVH(V, F)
    rng = np.random.default_rng(4)
    P = rng.uniform(-1.5, 1.5, (5000, 3)) * ext
    # Near corners and edges (vertex/edge pseudonormals decide the sign there).
    corners = V[rng.integers(0, len(V), 500)]
    P = np.vstack([P, corners + rng.normal(0, 0.5, (500, 3))])
    np.testing.assert_allclose(bvh.signed_distance(P), box_sdf(P, ext / 2), atol=1e-10)


def winding_number(P, V, F):
    """Generalised winding number (solid angles, Van Oosterom & Strackee):
    1 inside and 0 outside a closed outward-oriented mesh. An independent
    inside test: no closest point or normal involved."""
    w = np.zeros(len(P))
    for chunk in np.array_split(np.arange(len(P)), max(1, len(P) // 200)):
        a = V[F[:, 0]][None] - P[chunk, None]
        b = V[F[:, 1]][None] - P[chunk, None]
        c = V[F[:, 2]][None] - P[chunk, None]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = np.einsum("kmi,kmi->km", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("kmi,kmi->km", a, b) * lc + np.einsum("kmi,kmi->km", a, c) * lb \
            + np.einsum("kmi,kmi->km", b, c) * la
        w[chunk] = 2 * np.arctan2(num, den).sum(axis=1) / (4 * np.pi)
    return w


def star_mesh(seed):
    """Closed, outward-oriented, strongly non-convex mesh: an icosphere with
    large random radial bumps (star-shaped, so it cannot self-intersect).
    It has reflex edges and sharp spikes, where only the correct
    (edge/vertex) pseudonormal gives the right sign."""
    rng = np.random.default_rng(seed)
    m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    V, F = as_mesh(m)
    return V * rng.uniform(5.0, 12.0, (len(V), 1)), F


@pytest.mark.parametrize("case", ["star", "cone", "annulus"])
def test_signed_distance_sign_vs_winding_number(case):
    if case == "star":
        V, F = star_mesh(11)
    elif case == "cone":  # flat cone: rim edges with a ~20 degree dihedral
        V, F = as_mesh(trimesh.creation.cone(radius=10.0, height=2.0, sections=24))
    else:  # concave inner wall
        V, F = as_mesh(trimesh.creation.annulus(r_min=3.0, r_max=8.0, height=2.0, sections=24))
    assert winding_number(np.zeros((1, 3)) + V.mean(axis=0) + 100.0, V, F)[0] < 1e-6
    rng = np.random.default_rng(12)
    E = np.unique(np.sort(np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1), axis=0)
    t = rng.uniform(0, 1, (len(E), 1))
    feats = np.r_[V, V[E[:, 0]] * t + V[E[:, 1]] * (1 - t)]  # on vertices and edges
    scale = 0.02 * np.ptp(V, axis=0).max()
    P = np.r_[np.repeat(feats, 6, axis=0) + rng.normal(0, scale, (6 * len(feats), 3)),
              rng.uniform(V.min(0) - 1, V.max(0) + 1, (2000, 3))]
    bvh = _core.MeshBVH(V, F)
    sd = bvh.signed_distance(P)
    np.testing.assert_allclose(np.abs(sd), brute_closest(P, V, F), atol=1e-10)
    w = winding_number(P, V, F)
    assert np.all((np.abs(w) < 1e-6) | (np.abs(w - 1) < 1e-6))  # closed mesh, P off the surface
    clear = np.abs(sd) > 1e-9
    inside = w > 0.5
    bad = clear & ((sd < 0) != inside)
    assert not bad.any(), f"{bad.sum()} wrong signs of {clear.sum()}"


def test_bvh_input_checks():
    V, F = as_mesh(trimesh.creation.box())
    bad = F.copy()
    bad[3, 1] = len(V)
    with pytest.raises(ValueError):
        _core.MeshBVH(V, bad)
    # int64 faces from numpy/trimesh are converted, not rejected.
    bvh = _core.MeshBVH(V, F.astype(np.int64))
    assert bvh.n_faces == 12
    d, face, _, _ = bvh.closest_points(np.array([[np.nan, 0, 0], [0, 0, 0]]))
    assert face[0] == -1 and np.isinf(d[0]) and face[1] >= 0
    assert np.isnan(bvh.signed_distance(np.array([[np.nan, 0.0, 0.0]])))[0]


def test_bvh_thread_independence(threads):
    rng = np.random.default_rng(5)
    V, F = as_mesh(trimesh.creation.icosphere(subdivisions=4, radius=10.0))
    bvh = _core.MeshBVH(V, F)
    # Grid points: many exact ties (equidistant faces) to exercise the tie rule.
    g = np.linspace(-12, 12, 25)
    P = np.vstack([np.stack(np.meshgrid(g, g, g), -1).reshape(-1, 3), rng.uniform(-12, 12, (20000, 3))])
    out = {}
    for n in (1, 2):
        _core.set_num_threads(n)
        out[n] = bvh.closest_points(P) + (bvh.signed_distance(P),)
    for a, b in zip(out[1], out[2]):
        assert np.array_equal(a, b)


# ---------------------------------------------------------------- SDF grid

def test_build_sdf_grid_layout_box():
    ext = np.array([20.0, 12.0, 6.0])
    bvh = _core.MeshBVH(*as_mesh(trimesh.creation.box(extents=ext)))
    origin = np.array([-13.0, -8.5, -5.0])
    h, nx, ny, nz = 0.75, 37, 24, 15
    vals = _core.build_sdf_grid(bvh, origin, h, (nx, ny, nz))
    assert vals.shape == (nz, ny, nx) and vals.dtype == np.float64
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    X = origin + h * np.stack([i, j, k], -1).reshape(-1, 3)
    np.testing.assert_allclose(vals.reshape(-1), box_sdf(X, ext / 2), atol=1e-10)
    # At grid nodes trilinear interpolation returns the samples.
    d, _ = _core.sdf_eval(vals, origin, h, X)
    np.testing.assert_allclose(d, vals.reshape(-1), atol=1e-12)


def _sphere_grid(bvh, R, h):
    lo = -1.7 * R
    n = int(np.ceil(3.4 * R / h)) + 1
    origin = np.full(3, lo)
    return origin, _core.build_sdf_grid(bvh, origin, h, (n, n, n))


def test_sdf_grid_trilinear_convergence_and_gradient():
    R = 20.0
    bvh = _core.MeshBVH(*as_mesh(trimesh.creation.icosphere(subdivisions=6, radius=R)))
    rng = np.random.default_rng(6)
    dirs = rng.standard_normal((4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = rng.uniform(0.5 * R, 1.5 * R, 4000)
    P = dirs * r[:, None]
    exact = r - R
    errs = []
    for h in (2.0, 1.0):
        origin, vals = _sphere_grid(bvh, R, h)
        d, grad = _core.sdf_eval(vals, origin, h, P)
        errs.append(np.abs(d - exact).mean())
    assert errs[0] / errs[1] >= 2.5, errs
    # Far from the surface (and from the centre) the gradient is the unit normal.
    far = r > 1.25 * R
    gn = grad[far] / np.linalg.norm(grad[far], axis=1, keepdims=True)
    assert (np.einsum("ki,ki->k", gn, dirs[far]) > 0.999).all()
    np.testing.assert_allclose(np.linalg.norm(grad[far], axis=1), 1, atol=0.02)


def test_sdf_eval_gradient_is_derivative_and_outside():
    rng = np.random.default_rng(7)
    vals = rng.standard_normal((5, 6, 7))
    origin, h = np.array([1.0, -2.0, 0.5]), 0.8
    P = origin + rng.uniform(0.01, 0.99, (200, 3)) * h * np.array([6, 5, 4])
    d, g = _core.sdf_eval(vals, origin, h, P)
    eps = 1e-6
    for a in range(3):
        dp, _ = _core.sdf_eval(vals, origin, h, P + eps * np.eye(3)[a])
        dm, _ = _core.sdf_eval(vals, origin, h, P - eps * np.eye(3)[a])
        np.testing.assert_allclose(g[:, a], (dp - dm) / (2 * eps), atol=1e-6)
    # Reference trilinear interpolation (scipy) at the same points.
    from scipy.interpolate import RegularGridInterpolator
    axes = [origin[a] + h * np.arange(n) for a, n in enumerate((7, 6, 5))]
    ref = RegularGridInterpolator(axes, vals.transpose(2, 1, 0))(P)
    np.testing.assert_allclose(d, ref, atol=1e-12)
    # Outside the box: value at the clamped point plus the distance to the box.
    top = origin + h * np.array([6, 5, 4])
    Q = np.array([[top[0] + 3.0, origin[1] + 1.0, origin[2] + 1.0]])
    Qc = np.array([[top[0], origin[1] + 1.0, origin[2] + 1.0]])
    np.testing.assert_allclose(_core.sdf_eval(vals, origin, h, Q)[0], _core.sdf_eval(vals, origin, h, Qc)[0] + 3.0)
    assert np.isnan(_core.sdf_eval(vals, origin, h, np.array([[np.nan, 0, 0]]))[0]).all()


def test_sdf_grid_thread_independence(threads):
    bvh = _core.MeshBVH(*as_mesh(trimesh.creation.icosphere(subdivisions=4, radius=10.0)))
    out = []
    for n in (1, 2):
        _core.set_num_threads(n)
        out.append(_core.build_sdf_grid(bvh, np.array([-12.0, -12, -12]), 0.5, (49, 48, 47)))
    assert np.array_equal(out[0], out[1])


# ---------------------------------------------------------------- pattern map

def pixel_centres(origin, pm, width, height):
    c, r = np.meshgrid(np.arange(width), np.arange(height))
    return np.stack([origin[0] + (c + 0.5) * pm, origin[1] + (r + 0.5) * pm], -1)  # (h,w,2)


def check_location(V2, F, tri, bary, C):
    """Every located pixel lies in its triangle and the barycentrics give it back."""
    hit = tri >= 0
    X = np.einsum("ni,nij->nj", bary[hit], V2[F[tri[hit]]])
    np.testing.assert_allclose(X, C[hit], rtol=0, atol=1e-9)
    assert (bary[hit] >= -1e-9).all()
    np.testing.assert_allclose(bary[hit].sum(axis=1), 1, atol=1e-12)


def test_locate_pixels_random_square():
    from scipy.spatial import Delaunay
    rng = np.random.default_rng(8)
    L = 30.0
    pts = np.vstack([[[0, 0], [L, 0], [L, L], [0, L]], rng.uniform(0, L, (400, 2)),
                     np.c_[rng.uniform(0, L, 40), np.zeros(40)], np.c_[np.full(40, L), rng.uniform(0, L, 40)]])
    V2 = np.ascontiguousarray(pts, dtype=np.float64)
    F = Delaunay(V2).simplices.astype(np.int32)
    origin, pm, W, H = np.array([-2.13, -1.77]), 0.173, 200, 190
    tri, bary = _core.locate_pixels(V2, F, origin, pm, W, H)
    assert tri.shape == (H, W) and tri.dtype == np.int32 and bary.shape == (H, W, 3)
    C = pixel_centres(origin, pm, W, H)
    inside = (C[..., 0] > 0) & (C[..., 0] < L) & (C[..., 1] > 0) & (C[..., 1] < L)
    outside = (C[..., 0] < 0) | (C[..., 0] > L) | (C[..., 1] < 0) | (C[..., 1] > L)
    assert inside.sum() > 20000
    assert (tri[inside] >= 0).all()
    assert (tri[outside] == -1).all()
    assert (bary[tri < 0] == 0).all()
    check_location(V2, F, tri, bary, C)


def test_locate_pixels_edges_through_pixel_centres(threads):
    """Vertices on pixel centres: edges (axis-aligned and diagonal) and vertices
    pass exactly through centres; every centre of the closed square is claimed."""
    origin, pm = np.array([3.0, -4.0]), 0.25
    W = H = 64
    C = pixel_centres(origin, pm, W, H)
    idx = np.arange(4, 61, 8)  # vertex lattice on centres 4, 12, ..., 60
    gx, gy = np.meshgrid(idx, idx)
    n = len(idx)
    V2 = np.stack([origin[0] + (gx + 0.5) * pm, origin[1] + (gy + 0.5) * pm], -1).reshape(-1, 2)
    F = []
    for j in range(n - 1):
        for i in range(n - 1):
            a, b, c, d = j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i
            # Alternate the diagonal so both diagonal directions are covered.
            F += [[a, b, c], [a, c, d]] if (i + j) % 2 else [[a, b, d], [b, c, d]]
    F = np.array(F, dtype=np.int32)
    res = {}
    for nt in (1, 2):
        _core.set_num_threads(nt)
        res[nt] = _core.locate_pixels(V2, F, origin, pm, W, H)
    assert np.array_equal(res[1][0], res[2][0]) and np.array_equal(res[1][1], res[2][1])
    tri, bary = res[1]
    closed = np.zeros((H, W), bool)
    closed[4:61, 4:61] = True
    assert (tri[closed] >= 0).all(), "gap on an edge"
    assert (tri[~closed] == -1).all()
    check_location(V2, F, tri, bary, C)
    # Shared-edge centres go to the smallest containing triangle index.
    r, c = 12, 9  # row 12 is a lattice line shared by the triangles below and above
    cand = [f for f in range(len(F)) if _contains(V2[F[f]], C[r, c])]
    assert len(cand) >= 2 and tri[r, c] == min(cand)


def _contains(T, p, tol=1e-9):
    a, b, c = T
    M = np.array([b - a, c - a]).T
    l1, l2 = np.linalg.solve(M, p - a)
    return min(1 - l1 - l2, l1, l2) >= -tol


def test_locate_pixels_fan_and_orientation():
    # A fan of 8 triangles around a centre vertex on a pixel centre, mixed
    # orientation (some clockwise): all pixels of the octagon's hull covered.
    origin, pm, W, H = np.array([0.0, 0.0]), 1.0, 21, 21
    ctr = np.array([10.5, 10.5])
    ang = np.arange(8) * np.pi / 4
    ring = ctr + 8 * np.c_[np.cos(ang), np.sin(ang)]
    V2 = np.vstack([ctr, ring])
    F = np.array([[0, 1 + k, 1 + (k + 1) % 8] if k % 2 else [0, 1 + (k + 1) % 8, 1 + k] for k in range(8)],
                 dtype=np.int32)
    tri, bary = _core.locate_pixels(V2, F, origin, pm, W, H)
    C = pixel_centres(origin, pm, W, H)
    covered = np.array([[any(_contains(V2[f], C[r, c], tol=-1e-9) for f in F) for c in range(W)] for r in range(H)])
    assert (tri[covered] >= 0).all()
    assert tri[10, 10] == 0  # the shared centre vertex: smallest index
    check_location(V2, F, tri, bary, C)


def test_locate_pixels_thread_independence_random(threads):
    from scipy.spatial import Delaunay
    rng = np.random.default_rng(9)
    V2 = rng.uniform(0, 50, (3000, 2))
    F = Delaunay(V2).simplices.astype(np.int32)
    out = []
    for n in (1, 2):
        _core.set_num_threads(n)
        out.append(_core.locate_pixels(V2, F, np.array([0.0, 0.0]), 0.1, 500, 500))
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])


def test_interpolate_on_triangles():
    rng = np.random.default_rng(10)
    from scipy.spatial import Delaunay
    V2 = rng.uniform(0, 10, (200, 2))
    F = Delaunay(V2).simplices.astype(np.int32)
    tri, bary = _core.locate_pixels(V2, F, np.array([-1.0, -1.0]), 0.1, 120, 120)
    # An affine per-vertex field is reproduced exactly by barycentric interpolation.
    A = np.array([[1.0, 2.0, -1.0], [0.5, -3.0, 2.0]])
    X = V2 @ A + np.array([4.0, 5.0, 6.0])
    out = _core.interpolate_on_triangles(X, F, tri, bary)
    assert out.shape == (120, 120, 3)
    C = pixel_centres(np.array([-1.0, -1.0]), 0.1, 120, 120)
    hit = tri >= 0
    np.testing.assert_allclose(out[hit], C[hit] @ A + np.array([4.0, 5.0, 6.0]), atol=1e-9)
    assert np.isnan(out[~hit]).all()
    flat = _core.interpolate_on_triangles(X, F, tri.reshape(-1), bary.reshape(-1, 3))
    np.testing.assert_array_equal(flat.reshape(out.shape), out)
    with pytest.raises(ValueError):
        _core.interpolate_on_triangles(X, F, np.array([len(F)], np.int32), np.zeros((1, 3)))
    with pytest.raises(ValueError):
        _core.interpolate_on_triangles(X, F, tri, bary[..., :2].copy())


def test_pattern_chain_flat_to_formed_to_mold():
    """§4.3.3 chain on a case with a known answer: a flat sheet 'formed' by a
    rigid lift onto the top face of a box mold maps each pixel to the point
    straight below it."""
    ext = np.array([20.0, 20.0, 10.0])
    bvh = _core.MeshBVH(*as_mesh(trimesh.creation.box(extents=ext)))
    V2 = np.array([[-8.0, -8], [8, -8], [8, 8], [-8, 8]])
    F = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    formed = np.c_[V2, np.full(4, ext[2] / 2 + 0.5)]
    tri, bary = _core.locate_pixels(V2, F, np.array([-10.0, -10.0]), 0.5, 40, 40)
    X = _core.interpolate_on_triangles(formed, F, tri.reshape(-1), bary.reshape(-1, 3))
    ok = tri.reshape(-1) >= 0
    dist, face, _, point = bvh.closest_points(np.ascontiguousarray(X[ok]))
    np.testing.assert_allclose(dist, 0.5, atol=1e-12)
    np.testing.assert_allclose(point[:, :2], X[ok, :2], atol=1e-12)
