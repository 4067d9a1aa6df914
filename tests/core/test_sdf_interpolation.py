"""SDF interpolation orders of SdfGridView (core/geometry/signed_distance_grid.h), through sdf_eval:
trilinear (order 1, the thesis) and Catmull-Rom tricubic (order 3)."""
import numpy as np
import pytest

from fabsim import _core


def _grid(fn, h=1.0, n=(8, 9, 10)):
    origin = np.array([-3.0, -4.0, -5.0])
    i, j, k = np.meshgrid(np.arange(n[0]), np.arange(n[1]), np.arange(n[2]), indexing="ij")
    pts = origin + h * np.stack([i, j, k], axis=-1)
    vals = fn(pts)  # (nx, ny, nz)
    return np.ascontiguousarray(np.transpose(vals, (2, 1, 0))), origin, h


def _linear(p):
    return 0.3 * p[..., 0] - 0.7 * p[..., 1] + 0.2 * p[..., 2] + 1.5


def _quadratic(p):
    return 0.1 * p[..., 0] ** 2 + 0.05 * p[..., 1] * p[..., 2] - 0.2 * p[..., 2] ** 2


@pytest.mark.parametrize("order", [1, 3])
def test_linear_field_reproduced_with_exact_gradient(order):
    vals, org, h = _grid(_linear)
    rng = np.random.default_rng(0)
    P = org + 1.0 + rng.random((500, 3)) * 5.0
    d, g = _core.sdf_eval(vals, org, h, P, order)
    assert np.allclose(d, _linear(P), atol=1e-12)
    assert np.allclose(g, [0.3, -0.7, 0.2], atol=1e-12)


@pytest.mark.parametrize("order", [1, 3])
def test_gradient_is_the_derivative_of_the_value(order):
    vals, org, h = _grid(_quadratic)
    rng = np.random.default_rng(1)
    P = org + 1.2 + rng.random((200, 3)) * 4.5
    _, g = _core.sdf_eval(vals, org, h, P, order)
    eps = 1e-6
    for a in range(3):
        e = np.zeros(3)
        e[a] = eps
        fd = (_core.sdf_eval(vals, org, h, P + e, order)[0] - _core.sdf_eval(vals, org, h, P - e, order)[0]) / (2 * eps)
        assert np.allclose(g[:, a], fd, atol=1e-6)


def test_tricubic_is_c1_across_voxel_faces_and_trilinear_is_not():
    vals, org, h = _grid(_quadratic)
    face_x = org[0] + 3 * h  # a grid plane
    P = np.array([[face_x - 1e-9, -1.3, -1.1], [face_x + 1e-9, -1.3, -1.1]])
    _, g1 = _core.sdf_eval(vals, org, h, P, 1)
    _, g3 = _core.sdf_eval(vals, org, h, P, 3)
    assert abs(g3[0, 0] - g3[1, 0]) < 1e-6
    assert abs(g1[0, 0] - g1[1, 0]) > 1e-3


def test_both_orders_interpolate_the_samples():
    vals, org, h = _grid(_quadratic)
    node = org + h * np.array([[3, 4, 5], [2, 2, 2]])
    for order in (1, 3):
        d, _ = _core.sdf_eval(vals, org, h, node, order)
        assert np.allclose(d, _quadratic(node), atol=1e-12)
