"""The sheet's self-contact barrier (core/sheet/sheet_self_contact.h):

- distances against closed forms (a point above a triangle, two crossed edges);
- b(d) = -κ (d - d̂)² ln(d/d̂) at one pair, zero beyond d̂, infinite at d = 0;
- the gradient against central differences of the energy on a folded strip
  with point-triangle and edge-edge pairs active;
- the Gauss-Newton Hessian: symmetric, PSD, and along a pure separation of a
  point from a triangle (where ∇²d vanishes) equal to the derivative of the
  gradient;
- the edge-edge mollifier: nearly parallel edges (within ~1.8°) fade out of
  the barrier, C1 in the angle, its derivative in the gradient;
- the motion check (additive CCD): a point pushed through a triangle is
  stopped on its own side, a sliding move parallel to it is not.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from fabsim import _core

NO_FIXED = np.zeros(0, bool)


def _barrier(d, dhat, kappa):
    return -kappa * (d - dhat) ** 2 * np.log(d / dhat) if d < dhat else 0.0


def _point_over_triangle(h):
    """A vertex at height h over the interior of a separate triangle, the
    vertex's own triangle standing upright: the only pair within 1 mm."""
    x = np.array([[0, 0, 0], [6, 0, 0], [0, 6, 0], [2, 2, h], [2, 2, h + 3], [3, 2, h + 3]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]], np.int32)
    return x, f


def _folded_strip(gap):
    """A strip of 2 x 6 quads folded over a hinge line at x = 0: the upper
    layer lies `gap` mm above the lower, shifted so that both vertex-over-face
    and edge-over-edge pairs are within reach."""
    nx, ny, hx = 6, 3, 1.0
    xs = np.arange(nx + 1) * hx
    lower = np.array([[x, y, 0.0] for y in range(ny) for x in xs])
    upper = np.array([[x + 0.37, y + 0.29, gap] for y in range(ny) for x in xs])
    v = np.vstack([lower, upper])
    faces = []
    for layer in (0, 1):
        off = layer * len(lower)
        for j in range(ny - 1):
            for i in range(nx):
                a = off + j * (nx + 1) + i
                b, c, d = a + 1, a + nx + 1, a + nx + 2
                faces += [[a, b, d], [a, d, c]]
    return v, np.array(faces, np.int32)


def test_distance_point_over_triangle_and_crossed_edges():
    x, f = _point_over_triangle(0.4)
    d, count = _core.self_contact_min_distance(x, f, 1.0)
    assert d == pytest.approx(0.4, rel=1e-12) and count >= 1
    # two edges crossing at right angles, 0.3 apart, each in its own triangle
    x = np.array([[-1, 0, 0], [1, 0, 0], [0, -5, 0], [0, -1, 0.3], [0, 1, 0.3], [5, 0, 0.3]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]], np.int32)
    d, _ = _core.self_contact_min_distance(x, f, 1.0)
    assert d == pytest.approx(0.3, rel=1e-12)


def test_barrier_value_of_one_pair():
    dhat, kappa = 1.0, 2.5
    for h in (0.2, 0.5, 0.9):
        x, f = _point_over_triangle(h)
        e, _, _, _, _, active = _core.self_contact_barrier(x, f, NO_FIXED, dhat, kappa)
        assert active == 1
        assert e == pytest.approx(_barrier(h, dhat, kappa), rel=1e-12)
    x, f = _point_over_triangle(1.2)
    assert _core.self_contact_barrier(x, f, NO_FIXED, dhat, kappa)[0] == 0.0
    x, f = _point_over_triangle(0.0)
    assert _core.self_contact_barrier(x, f, NO_FIXED, dhat, kappa)[0] == np.inf


def _energy(x, f, dhat, kappa):
    return _core.self_contact_barrier(x, f, NO_FIXED, dhat, kappa)[0]


def _energy_gradient_fd(x, f, dhat, kappa, eps):
    """Central differences of the barrier energy, (n,3)."""
    fd = np.zeros_like(x)
    for i in range(len(x)):
        for r in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, r] += eps
            xm[i, r] -= eps
            fd[i, r] = (_energy(xp, f, dhat, kappa) - _energy(xm, f, dhat, kappa)) / (2 * eps)
    return fd


def test_gradient_matches_finite_differences_on_a_folded_strip():
    x, f = _folded_strip(0.45)
    dhat, kappa = 0.8, 1.7
    e, g, _, _, _, active = _core.self_contact_barrier(x, f, NO_FIXED, dhat, kappa)
    assert active > 20 and e > 0
    rng = np.random.default_rng(3)
    x = x + 0.02 * rng.standard_normal(x.shape)  # off the symmetric configuration
    _, g, _, _, _, _ = _core.self_contact_barrier(x, f, NO_FIXED, dhat, kappa)
    eps = 1e-6
    fd = _energy_gradient_fd(x, f, dhat, kappa, eps)
    assert np.abs(g).max() > 0.1
    assert np.abs(g - fd).max() <= 1e-6 * np.abs(g).max() + 1e-8


def _hessian(x, f, fixed, dhat, kappa):
    _, _, rows, cols, vals, _ = _core.self_contact_barrier(x, f, fixed, dhat, kappa)
    n3 = 3 * len(x)
    return sp.coo_matrix((vals, (rows, cols)), shape=(n3, n3)).toarray()


def test_hessian_is_symmetric_psd():
    x, f = _folded_strip(0.45)
    x = x + 0.02 * np.random.default_rng(4).standard_normal(x.shape)
    H = _hessian(x, f, NO_FIXED, 0.8, 1.7)
    assert np.abs(H).max() > 0
    assert np.abs(H - H.T).max() <= 1e-12 * np.abs(H).max()
    assert np.linalg.eigvalsh(H).min() >= -1e-10 * np.abs(H).max()


def test_hessian_matches_gradient_along_a_separation():
    """The triangle held fixed, the point moved along the normal: d grows
    linearly, so the exact second derivative is b''(d), which Gauss-Newton keeps."""
    dhat, kappa, eps = 1.0, 2.0, 1e-6
    x, f = _point_over_triangle(0.35)
    fixed = np.array([True, True, True, False, True, True])
    H = _hessian(x, f, fixed, dhat, kappa)
    delta = np.zeros_like(x)
    delta[3, 2] = 1.0
    gp = _core.self_contact_barrier(x + eps * delta, f, fixed, dhat, kappa)[1]
    gm = _core.self_contact_barrier(x - eps * delta, f, fixed, dhat, kappa)[1]
    fd = ((gp - gm) / (2 * eps)).reshape(-1) @ delta.reshape(-1)
    quad = delta.reshape(-1) @ H @ delta.reshape(-1)
    assert quad > 0
    assert quad == pytest.approx(fd, rel=1e-6)


def test_motion_check_stops_a_point_before_it_passes_a_triangle():
    x, f = _point_over_triangle(0.5)
    through = x.copy()
    through[3, 2] = -0.5  # the point would pass through the triangle
    t, blocked = _core.self_contact_motion_bound(x, through, f, NO_FIXED, 0.3)
    assert 0.0 < t < 1.0
    assert blocked[3] and not blocked[:3].any()
    stopped = x + t * (through - x)
    assert stopped[3, 2] > 0.0  # still above the triangle
    # sliding the point (and its triangle) parallel to the lower triangle, within
    # the barrier's reach, is safe
    x, f = _point_over_triangle(0.2)
    slide = x.copy()
    slide[3:, 0] += 0.8
    t, blocked = _core.self_contact_motion_bound(x, slide, f, NO_FIXED, 0.3)
    assert t == 1.0 and not blocked.any()


def _turned(x, n_lower, degrees):
    """The upper layer of a folded strip turned about the vertical through its centre."""
    t = np.radians(degrees)
    rot = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    out = x.copy()
    c = out[n_lower:].mean(axis=0)
    out[n_lower:] = (out[n_lower:] - c) @ rot.T + c
    return out


@pytest.mark.parametrize("degrees", [0.6, 1.2])
def test_gradient_of_nearly_parallel_edges_includes_the_mollifier(degrees):
    # edges within ~1.8° of parallel: the edge-edge barrier is scaled by m(sin²θ),
    # whose own derivative is part of the gradient
    x, f = _folded_strip(0.45)
    x = _turned(x, len(x) // 2, degrees)
    dhat, kappa, eps = 0.8, 1.7, 1e-6
    _, g, _, _, _, active = _core.self_contact_barrier(x, f, NO_FIXED, dhat, kappa)
    assert active > 20
    fd = _energy_gradient_fd(x, f, dhat, kappa, eps)
    assert np.abs(g - fd).max() <= 1e-6 * np.abs(g).max() + 1e-8


def test_parallel_edges_carry_no_barrier_and_turning_them_brings_it_back_smoothly():
    # layers pressed flat onto each other: the barrier of their parallel edge
    # pairs fades out (the point-triangle pairs keep the layers apart); the energy
    # is continuous in the angle and rises as the edges turn out of parallel
    x, f = _folded_strip(0.45)
    n = len(x) // 2
    dhat, kappa = 0.8, 1.7
    angles = [0.0, 0.5, 1.0, 1.5, 1.8, 2.0, 3.0]
    e = [_energy(_turned(x, n, a), f, dhat, kappa) for a in angles]
    assert e[0] > 0  # the point-triangle pairs
    assert e[-1] > 1.1 * e[0]  # the edge-edge pairs' full barrier once they are no longer parallel
    assert all(b > a for a, b in zip(e, e[1:]))
    # C1 at the mollifier's end (sin²θ = 1e-3, θ = 1.81°): no jump between 1.8° and 2°
    e_lo, e_hi = (_energy(_turned(x, n, a), f, dhat, kappa) for a in (1.80, 1.82))
    assert abs(e_hi - e_lo) < 0.01 * e[-1]
