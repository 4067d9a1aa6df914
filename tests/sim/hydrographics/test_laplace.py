"""The Stokes film solver (eq 3.2, P1 FEM in the core) against exact solutions.

1. Scalar Laplace on an annulus a < r < b with u(a) = 1, u(b) = 0: the exact
   solution is u = A + B ln r; the L2 error must fall at second order and the
   H1 semi-norm error at first order as the mesh is refined.
2. The film's velocity around a vertical cylinder of radius a (θ = 90°, eq 3.1
   gives |u| = v_d pointing into the cylinder) in a circular frame of radius b:
   each component solves Laplace, so u = (A r + B/r) e_r with A a + B/a = -v_d,
   A b + B/b = 0. This runs the real pipeline pieces: the cylinder mesh is cut by
   the water plane (hydro_section), Ω is triangulated (hydro_film) and solved.
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fabsim import _core
from fabsim.sim.hydrographics.film import FilmFrame, boundary_values, mesh_film_domain, stokes_velocity
from fabsim.sim.hydrographics.section import MeshSlicer

# 6-point Gauss rule on the reference triangle (degree 4): barycentrics, weights (sum 1)
_G6_A, _G6_B = 0.445948490915965, 0.091576213509771
_G6_W1, _G6_W2 = 0.223381589678011, 0.109951743655322
GAUSS6 = np.array([[_G6_A, _G6_A, 1 - 2 * _G6_A], [_G6_A, 1 - 2 * _G6_A, _G6_A], [1 - 2 * _G6_A, _G6_A, _G6_A],
                   [_G6_B, _G6_B, 1 - 2 * _G6_B], [_G6_B, 1 - 2 * _G6_B, _G6_B], [1 - 2 * _G6_B, _G6_B, _G6_B]])
GAUSS6_W = np.array([_G6_W1] * 3 + [_G6_W2] * 3)


def circle(r: float, n: int) -> np.ndarray:
    a = 2 * np.pi * np.arange(n) / n
    return r * np.stack([np.cos(a), np.sin(a)], axis=1)


def l2_error(V2, F, Uh, exact) -> float:
    """sqrt(∫ |u_h - u|²) over the mesh, 6-point Gauss per triangle; exact(xy (q,2)) -> (q,d)."""
    tri = V2[F]
    d1, d2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    total = 0.0
    for b, w in zip(GAUSS6, GAUSS6_W):
        x = np.einsum("k,mkd->md", b, tri)
        uh = np.einsum("k,mkd->md", b, Uh[F])
        total += np.sum(w * area * np.sum((uh - exact(x)) ** 2, axis=1))
    return float(np.sqrt(total))


def h1_semi_error(V2, F, Uh, grad_exact) -> float:
    """sqrt(∫ |∇u_h - ∇u|²) for a scalar u_h (n,), 6-point Gauss."""
    tri = V2[F]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    u = Uh[F]
    # ∇u_h from u0 + [e1 e2]^T g = [u1-u0, u2-u0]
    du1, du2 = u[:, 1] - u[:, 0], u[:, 2] - u[:, 0]
    gx = (du1 * e2[:, 1] - du2 * e1[:, 1]) / det
    gy = (-du1 * e2[:, 0] + du2 * e1[:, 0]) / det
    area = 0.5 * np.abs(det)
    total = 0.0
    for b, w in zip(GAUSS6, GAUSS6_W):
        x = np.einsum("k,mkd->md", b, tri)
        g = grad_exact(x)
        total += np.sum(w * area * ((gx - g[:, 0]) ** 2 + (gy - g[:, 1]) ** 2))
    return float(np.sqrt(total))


def annulus_errors(h: float, a: float = 10.0, b: float = 50.0):
    """Solve u = 1 on r = a, 0 on r = b on a mesh of edge ~h; return (h, L2, H1 errors, residual)."""
    outer = circle(b, int(np.ceil(2 * np.pi * b / h)))
    inner = circle(a, int(np.ceil(2 * np.pi * a / h)))[::-1]  # either orientation works
    mesh = mesh_film_domain(outer, [inner], max_area_mm2=0.5 * h * h, min_angle_deg=30.0)
    r = np.hypot(mesh.V2[:, 0], mesh.V2[:, 1])
    fixed = np.flatnonzero(mesh.marker > 0).astype(np.int32)
    # boundary data at the actual vertex radius (Triangle may add points on chords)
    B = -1.0 / np.log(b / a)
    A = -B * np.log(b)
    exact = lambda x: (A + B * np.log(np.hypot(x[:, 0], x[:, 1])))[:, None]  # noqa: E731
    grad = lambda x: B * x / np.sum(x * x, axis=1)[:, None]  # noqa: E731
    vals = exact(mesh.V2[fixed])
    U, res, n_free = _core.laplace_p1_dirichlet(mesh.V2, mesh.F, fixed, vals)
    U = np.asarray(U)
    assert n_free > 0 and np.all(r >= a * 0.99) and np.all(r <= b * 1.0001)
    return h, l2_error(mesh.V2, mesh.F, U, exact), h1_semi_error(mesh.V2, mesh.F, U[:, 0], grad), res


def rates(hs, errs):
    return np.diff(np.log(errs)) / np.diff(np.log(hs))


def test_annulus_ln_r_converges_at_fem_rates():
    hs = [4.0, 2.0, 1.0, 0.5]
    out = [annulus_errors(h) for h in hs]
    l2 = np.array([o[1] for o in out])
    h1 = np.array([o[2] for o in out])
    r_l2, r_h1 = rates(hs, l2), rates(hs, h1)
    print("L2", l2, "rates", r_l2, "H1", h1, "rates", r_h1)
    assert np.all(np.array([o[3] for o in out]) < 1e-10)
    assert np.all(r_l2 > 1.8), r_l2
    assert np.all(r_h1 > 0.85), r_h1
    assert l2[-1] < 3e-3  # of a unit-amplitude field on ~7500 mm²


def test_stiffness_is_the_cotangent_laplacian():
    V = np.array([[0, 0], [1, 0], [0, 1], [1, 1.0]])
    F = np.array([[0, 1, 2], [1, 3, 2]], dtype=np.int32)
    K = _core.laplace_p1_stiffness(V, F).toarray()
    assert np.allclose(K, [[1, -0.5, -0.5, 0], [-0.5, 1, 0, -0.5], [-0.5, 0, 1, -0.5], [0, -0.5, -0.5, 1]])
    assert np.allclose(K.sum(axis=1), 0)


def test_linear_field_is_reproduced_exactly():
    """P1 FEM reproduces any linear boundary data exactly (patch test)."""
    outer = FilmFrame("rect", 60, 40).outline(5.0)
    hole = circle(8.0, 50) + [5.0, 2.0]
    mesh = mesh_film_domain(outer, [hole], max_area_mm2=8.0)
    fixed = np.flatnonzero(mesh.marker > 0).astype(np.int32)
    lin = lambda x: np.stack([1 + 2 * x[:, 0] - x[:, 1], 0.5 * x[:, 1]], axis=1)  # noqa: E731
    U, res, _ = _core.laplace_p1_dirichlet(mesh.V2, mesh.F, fixed, lin(mesh.V2[fixed]))
    assert np.allclose(U, lin(mesh.V2), atol=1e-10)


def test_bad_triangle_and_values_are_refused():
    V = np.array([[0, 0], [1, 0], [2, 0.0]])
    with pytest.raises(ValueError, match="zero area"):
        _core.laplace_p1_dirichlet(V, np.array([[0, 1, 2]], np.int32), np.array([0], np.int32), np.zeros((1, 1)))
    V = np.array([[0, 0], [1, 0], [0, 1.0]])
    with pytest.raises(ValueError, match="non-finite"):
        _core.laplace_p1_dirichlet(V, np.array([[0, 1, 2]], np.int32), np.array([0], np.int32),
                                   np.array([[np.nan]]))


def cylinder_velocity_error(edge: float, a: float = 15.0, b: float = 60.0, v_d: float = 5.0):
    cyl = trimesh.creation.cylinder(radius=a, height=40.0, sections=2048)
    V = np.asarray(cyl.vertices) + [0, 0, 20.0]
    sl = MeshSlicer(V, np.asarray(cyl.faces))
    sec = sl.section(20.0, edge_mm=edge)
    frame = FilmFrame("circle", 2 * b, 2 * b, b)
    outline = frame.outline(spacing_mm=edge)
    mesh = mesh_film_domain(outline, sec.loops, max_area_mm2=0.5 * edge * edge)
    fixed, vals = boundary_values(mesh, len(outline), sec.loops, sec.velocity(v_d))
    U, res = stokes_velocity(mesh, fixed, vals)
    M = np.array([[a, 1 / a], [b, 1 / b]])
    A, B = np.linalg.solve(M, [-v_d, 0.0])

    def exact(x):
        r = np.hypot(x[:, 0], x[:, 1])
        return ((A * r + B / r) / r)[:, None] * x

    return l2_error(mesh.V2, mesh.F, U, exact), sec, res


def test_cylinder_in_circular_frame_second_order():
    edges = [4.0, 2.0, 1.0]
    errs = []
    for e in edges:
        err, sec, res = cylinder_velocity_error(e)
        errs.append(err)
        assert res < 1e-10
        # θ = 90° on a vertical wall: eq 3.1 factor 1, pointing to the axis
        assert np.allclose(np.degrees(sec.theta[0]), 90.0, atol=1e-6)
        assert np.allclose(sec.factor[0], 1.0, atol=1e-9)
        inward = -sec.loops[0] / np.linalg.norm(sec.loops[0], axis=1)[:, None]
        assert np.all(np.einsum("ij,ij->i", sec.normal2[0], inward) > 0.999)
    r = rates(edges, errs)
    print("cylinder L2", errs, "rates", r)
    assert np.all(r > 1.7), r
