"""The air-pressure load of the sheet (eq 4.10) as a potential (core/sheet/quasistatic_forming_step.cpp).

f = -p A n per triangle, split over its vertices, written as p times the volume each
triangle sweeps from the solve's start. Checked against geometry, not against
numbers the code printed:

- with every triangle loaded and the rim fixed, the force on each interior vertex
  is exactly the sum of -p A n / 3 of its triangles, and an energy difference is p
  times the change of the volume under the sheet;
- with some triangles unloaded (a fold, w_t = 0), the gradient is still the
  derivative of the energy (finite differences), so the line search stays valid.
"""
from __future__ import annotations

import numpy as np
import pytest

from fabsim import _core
from tests.sheet_grids import flat_grid

P_MPA = 0.08  # 80 kPa


def rest_data(x, faces):
    e1 = x[faces[:, 1], :2] - x[faces[:, 0], :2]
    e2 = x[faces[:, 2], :2] - x[faces[:, 0], :2]
    Dm = np.stack([e1, e2], axis=2)            # columns are the edges
    area0 = 0.5 * np.abs(np.linalg.det(Dm))
    return np.ascontiguousarray(np.linalg.inv(Dm)), area0


def energy(x, x_start, faces, fixed, pressure, weight=None):
    B, area0 = rest_data(x_start_flat, faces)
    s = _core.NewtonSettings()
    s.pressure = pressure
    w = np.zeros(0) if weight is None else np.ascontiguousarray(weight, dtype=np.float64)
    e, g = _core.sheet_energy(
        np.ascontiguousarray(x), faces, B, area0, fixed, 1.0, 0.3, np.full(len(x), 1.0), np.zeros((0, 0, 0)),
        np.zeros(3), 1.0, np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 4), np.int32), np.zeros(0),
        w, s, np.ascontiguousarray(x_start))
    return e, np.asarray(g)


x_start_flat, FACES, RIM = flat_grid(9, 20.0)  # flat square sheet in z = 0, rim fixed


def pressure_energy(x, x_start, weight=None):
    """The pressure part alone: total minus the same call at p = 0."""
    e1, g1 = energy(x, x_start, FACES, RIM, P_MPA, weight)
    e0, g0 = energy(x, x_start, FACES, RIM, 0.0, weight)
    return e1 - e0, g1 - g0


def bulged(seed: int, amp: float = 3.0):
    rng = np.random.default_rng(seed)
    x = x_start_flat.copy()
    r2 = (x[:, 0] ** 2 + x[:, 1] ** 2) / 100.0
    x[~RIM, 2] -= amp * np.clip(1 - r2[~RIM], 0, None)
    x[~RIM] += rng.normal(scale=0.4, size=(int((~RIM).sum()), 3))
    return x


def volume_under(x):
    """Signed volume between the sheet and the plane z = 0 (the rim lies in it)."""
    a, b, c = x[FACES[:, 0]], x[FACES[:, 1]], x[FACES[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_force_is_minus_p_A_n_split_over_vertices():
    x = bulged(1)
    x_start = bulged(2)       # any start: with all triangles loaded the walls cancel
    _, g = pressure_energy(x, x_start)
    a, b, c = x[FACES[:, 0]], x[FACES[:, 1]], x[FACES[:, 2]]
    an = np.cross(b - a, c - a) / 2.0                 # A n per triangle
    f = np.zeros_like(x)
    for k in range(3):
        np.add.at(f, FACES[:, k], -P_MPA * an / 3.0)
    free = ~RIM
    np.testing.assert_allclose(-g[free], f[free], rtol=1e-10, atol=1e-12 * np.abs(f).max())


def test_energy_difference_is_p_times_volume_change():
    x1, x2, xs = bulged(3), bulged(4, amp=5.0), bulged(5)
    e1, _ = pressure_energy(x1, xs)
    e2, _ = pressure_energy(x2, xs)
    dv = volume_under(x2) - volume_under(x1)
    assert abs(dv) > 10.0
    assert e2 - e1 == pytest.approx(P_MPA * dv, rel=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_unloaded_folds_keep_the_load_a_potential(seed):
    rng = np.random.default_rng(10 + seed)
    weight = (rng.random(len(FACES)) > 0.3).astype(float)
    xs = bulged(20 + seed)
    x = xs + rng.normal(scale=0.5, size=xs.shape) * (~RIM)[:, None]
    e, g = pressure_energy(x, xs, weight)
    d = rng.normal(size=x.shape) * (~RIM)[:, None]
    h = 1e-5
    ep, _ = pressure_energy(x + h * d, xs, weight)
    em, _ = pressure_energy(x - h * d, xs, weight)
    fd = (ep - em) / (2 * h)
    assert fd == pytest.approx(float((g * d).sum()), rel=1e-6)
    # an unloaded triangle exerts nothing: with all weights 0 the load vanishes
    e0, g0 = pressure_energy(x, xs, np.zeros(len(FACES)))
    assert e0 == 0.0 and np.abs(g0).max() == 0.0
