"""Hencky's clamped-membrane inflation: series vs shooting vs an energy (Ritz) solution."""
import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss
from scipy.optimize import minimize

from fabsim.sim.thermoforming import hencky as H
from fabsim.sim.thermoforming.hencky import hencky_apex_deflection, hencky_b0, hencky_center_stress, hencky_coefficient, hencky_profile


def _ritz_coefficient(nu, n_w=4, n_u=6, q=1e-3):
    """K by minimising the Föppl membrane potential energy over polynomial fields.

    Displacement formulation (no stress ODE, no series): a = E = h = 1,
    w = sum a_k (1 - r^(2k+2)), u = sum c_k r^(k+1) (1 - r), both clamped at r = 1.
    """
    x, wq = leggauss(60)
    r, wq = (x + 1) / 2, wq / 2
    k_w, k_u = np.arange(n_w), np.arange(n_u)
    W = 1 - r[:, None] ** (2 * k_w + 2)
    dW = -(2 * k_w + 2) * r[:, None] ** (2 * k_w + 1)
    U = r[:, None] ** (k_u + 1) * (1 - r[:, None])
    dU = (k_u + 1) * r[:, None] ** k_u - (k_u + 2) * r[:, None] ** (k_u + 1)

    def energy(z):
        a, c = z[:n_w], z[n_w:]
        wp, u, up = dW @ a, U @ c, dU @ c
        er, et = up + wp ** 2 / 2, u / r
        strain = np.pi / (1 - nu ** 2) * np.sum(wq * (er ** 2 + et ** 2 + 2 * nu * er * et) * r)
        work = 2 * np.pi * q * np.sum(wq * (W @ a) * r)
        return (strain - work) / q ** (4 / 3)

    z0 = np.r_[0.6 * q ** (1 / 3), np.zeros(n_w - 1 + n_u)]
    res = minimize(energy, z0, method="BFGS", options=dict(gtol=1e-12, maxiter=20000))
    return res.x[:n_w].sum() / q ** (1 / 3)


def test_b0_published_nu_03():
    # Hencky (as corrected by Chien 1948): b0 = 1.724 for nu = 0.3.
    assert hencky_b0(0.3) == pytest.approx(1.724, abs=5e-4)


def test_coefficient_nu_03():
    # Föppl-Hencky value; 0.662 (often quoted) is 1.3 % off and fails here.
    assert round(hencky_coefficient(0.3), 3) == 0.653
    assert abs(hencky_coefficient(0.3) - 0.662) > 5e-3


@pytest.mark.parametrize("nu", [0.0, 0.25, 0.3, 0.4, 0.5])
def test_series_matches_shooting(nu):
    assert hencky_b0(nu) == pytest.approx(hencky_b0(nu, "shooting"), rel=1e-10)
    assert hencky_coefficient(nu) == pytest.approx(hencky_coefficient(nu, "shooting"), rel=1e-10)


@pytest.mark.parametrize("nu", [0.25, 0.3, 0.5])
def test_series_matches_energy_minimisation(nu):
    assert hencky_coefficient(nu) == pytest.approx(_ritz_coefficient(nu), rel=2e-4)


def test_coefficient_decreases_with_nu():
    ks = [hencky_coefficient(nu) for nu in (0.0, 0.25, 0.3, 0.4, 0.5)]
    assert np.all(np.diff(ks) < 0)


def test_profile_shape():
    p, a, E, h, nu = 1e-3, 55.0, 1.0, 1.0, 0.5
    r = np.linspace(0, a, 201)
    w = hencky_profile(p, a, E, h, nu, r)
    assert w.shape == r.shape
    assert w[-1] == pytest.approx(0.0, abs=1e-14)
    assert w[0] == pytest.approx(hencky_apex_deflection(p, a, E, h, nu), rel=1e-12)
    assert np.all(np.diff(w) < 0)
    assert np.all(w[:-1] > 0)
    # Shape against the ODE integrated independently of the series.
    rho = r / a
    q13 = (p * a / (E * h)) ** (1 / 3)
    np.testing.assert_allclose(w / (a * q13), H._shooting_profile(nu, rho), atol=1e-9)


def test_scaling_with_pressure():
    args = (55.0, 1.0, 1.0, 0.5)
    w1 = hencky_apex_deflection(1e-4, *args)
    w8 = hencky_apex_deflection(8e-4, *args)
    assert w8 / w1 == pytest.approx(2.0, rel=1e-12)
    s1, s8 = hencky_center_stress(1e-4, *args), hencky_center_stress(8e-4, *args)
    assert s8 / s1 == pytest.approx(4.0, rel=1e-12)


def test_apex_formula_units():
    # w0 = K a (p a/(E h))^(1/3): 1 kPa on a 55 mm radius, 1 mm thick, E = 1 MPa.
    p, a, E, h, nu = 1e-3, 55.0, 1.0, 1.0, 0.5
    expected = hencky_coefficient(nu) * a * (p * a / (E * h)) ** (1 / 3)
    assert hencky_apex_deflection(p, a, E, h, nu) == pytest.approx(expected, rel=1e-14)
    assert 0.0 == hencky_apex_deflection(0.0, a, E, h, nu)


def test_vertical_equilibrium_at_clamp():
    # Vertical force balance on the whole disc: 2 pi a h sigma_r(a) (-w'(a)) = p pi a^2.
    p, a, E, h, nu = 1e-4, 50.0, 2.0, 0.5, 0.3
    eps = 1e-6 * a
    slope = -hencky_profile(p, a, E, h, nu, [a - eps])[0] / eps
    sigma_a = H.hencky_edge_stress(p, a, E, h, nu)
    assert 2 * np.pi * a * h * sigma_a * -slope == pytest.approx(p * np.pi * a * a, rel=1e-4)


@pytest.mark.parametrize("nu", [-0.1, 0.51, float("nan")])
def test_bad_poisson_ratio(nu):
    with pytest.raises(ValueError):
        hencky_coefficient(nu)
