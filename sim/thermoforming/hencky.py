r"""Hencky's solution: free inflation of a clamped circular elastic membrane.

Reference result for the sheet simulation (no simulation code is used here):
an initially flat, stress-free circular membrane of radius a, thickness h,
Young's modulus E and Poisson ratio nu, clamped at r = a (u = w = 0), under a
uniform lateral pressure p. Hencky (1915), corrected by Chien (1948); see also
Campbell (1956) and Fichter (1997, NASA TP-3658).

Theory (Föppl membrane, axisymmetric, small strain, moderate rotation,
no bending stiffness, pressure taken vertical):

    vertical equilibrium     h sigma_r dw/dr = -p r / 2
    radial equilibrium       d(r sigma_r)/dr = sigma_t
    strains                  eps_r = du/dr + (dw/dr)^2 / 2,   eps_t = u / r
    Hooke (plane stress)     E eps_r = sigma_r - nu sigma_t,  E eps_t = sigma_t - nu sigma_r

Eliminating u gives the compatibility r d(sigma_r + sigma_t)/dr = -(E/2) (dw/dr)^2,
hence one ODE for the radial stress,

    sigma_r'' + 3 sigma_r' / r + E p^2 / (8 h^2 sigma_r^2) = 0,

with sigma_r regular at r = 0 and, from u(a) = 0 (eps_t = 0),
sigma_t = nu sigma_r at r = a, i.e. (1 - nu) sigma_r(a) + a sigma_r'(a) = 0.

With q = p a / (E h), rho = r / a and sigma_r = (E q^(2/3) / 4) S(rho), the
problem is parameter-free apart from nu:

    S'' + 3 S' / rho + 8 / S^2 = 0,   S'(0) = 0,   (1 - nu) S(1) + S'(1) = 0,
    w(r) = a q^(1/3) * integral_rho^1 (2 s / S(s)) ds.

So w0 = K(nu) a q^(1/3) and sigma_r(0) = (b0 / 4) E q^(2/3), b0 = S(0):
the deflection scales as p^(1/3) and the stress as p^(2/3).

Two independent solutions are implemented:
- Hencky's power series S = sum_n b_n rho^(2n). Substituting gives
  S^2 * sum_m 4 (m+1)(m+2) b_(m+1) rho^(2m) = -8, a recursion for b_(n+1) from
  b_0..b_n; 1/S = sum d_n rho^(2n) gives w = a q^(1/3) sum d_n/(n+1) (1 - rho^(2n+2)).
  b0 is the root of the boundary condition sum_n b_n (1 - nu + 2n) = 0.
- A shooting method: integrate the ODE from rho ~ 0 (series start) with
  scipy's solve_ivp and find b0 by brentq on the same boundary condition.
The series is the default; the shooting solution exists to cross-check it.

Validity: small strains and moderate slopes, i.e. small p a / (E h) (w0/a well
below ~0.3); beyond that the Föppl approximations (slope^2 << 1, pressure
vertical rather than normal to the surface) no longer hold.

Numbers (this module, series and shooting agree to ~1e-13; a displacement
Ritz solution with 6+8 polynomial terms agrees to ~1e-5):
nu = 0.3: b0 = 1.7244, K = 0.6534, sigma_r(0) = 0.4311 E q^(2/3).
The often-quoted K = 0.662 for nu = 0.3 is NOT the Föppl-Hencky value: b0 =
1.724 fixes the whole series and with it K = 0.653 (the value Timoshenko &
Woinowsky-Krieger quote for Hencky's solution). 0.662 would need nu ~ 0.26.

Units: any consistent set; fabsim uses mm, MPa (N/mm^2).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

# Terms of the series. The coefficients decay geometrically with ratio about
# 1/(b0^3 * const) per power of rho^2 at rho = 1; 200 terms bring the boundary
# condition far below double precision for 0 <= nu <= 0.5.
_N_TERMS = 200


def _check_nu(nu: float) -> float:
    nu = float(nu)
    # 0.5 is the isotropic upper limit (incompressible, the thesis' PE sheet);
    # the b0 bracket below is checked on [0, 0.5] only, so auxetic nu < 0 is refused.
    if not 0.0 <= nu <= 0.5:
        raise ValueError(f"Poisson ratio must be in [0, 0.5], got {nu}")
    return nu


def _series_b(b0: float, n_terms: int = _N_TERMS) -> np.ndarray:
    """Coefficients b_n of S(rho) = sum b_n rho^(2n) for S(0) = b0."""
    b = np.zeros(n_terms)
    c = np.zeros(n_terms)  # coefficients of S^2
    t = np.zeros(n_terms)  # coefficients of S'' + 3 S'/rho, t_m = 4 (m+1)(m+2) b_(m+1)
    b[0] = b0
    c[0] = b0 * b0
    for m in range(n_terms - 1):
        # S^2 * T = -8: match the rho^(2m) coefficient.
        rhs = (-8.0 if m == 0 else 0.0) - np.dot(c[1:m + 1], t[m - 1::-1][:m])
        t[m] = rhs / c[0]
        b[m + 1] = t[m] / (4.0 * (m + 1) * (m + 2))
        k = m + 1
        c[k] = np.dot(b[:k + 1], b[k::-1])
    return b


def _series_inverse(b: np.ndarray) -> np.ndarray:
    """Coefficients d_n of 1/S from those of S (power series in rho^2)."""
    d = np.zeros_like(b)
    d[0] = 1.0 / b[0]
    for n in range(1, len(b)):
        d[n] = -np.dot(b[1:n + 1], d[n - 1::-1][:n]) / b[0]
    return d


def _edge_residual_series(b0: float, nu: float) -> float:
    b = _series_b(b0)
    n = np.arange(len(b))
    return float(np.sum(b * (1.0 - nu + 2.0 * n)))


# Bracket for b0: b0 = 1.62 (nu = 0) ... 1.85 (nu = 0.5). Below ~1.5 the stress
# S would reach zero before rho = 1 (series and ODE blow up), so stay above it.
_B0_LO, _B0_HI = 1.55, 2.2


@lru_cache(maxsize=64)
def _series_solution(nu: float) -> tuple[float, tuple[float, ...]]:
    """(b0, a_n) of Hencky's series for Poisson ratio nu."""
    b0 = brentq(_edge_residual_series, _B0_LO, _B0_HI, args=(nu,), xtol=1e-15, rtol=1e-15)
    d = _series_inverse(_series_b(b0))
    a = d / (np.arange(len(d)) + 1.0)
    return b0, tuple(a)


def hencky_b0(nu: float, method: str = "series") -> float:
    """Dimensionless centre stress b0 = 4 sigma_r(0) / (E q^(2/3)), q = p a/(E h)."""
    nu = _check_nu(nu)
    if method == "series":
        return _series_solution(nu)[0]
    if method == "shooting":
        return _shooting_solution(nu)[0]
    raise ValueError(f"method must be 'series' or 'shooting', got {method!r}")


def hencky_coefficient(nu: float, method: str = "series") -> float:
    """K(nu) in w0 = K a (p a / (E h))^(1/3); 0.662 for nu = 0.3.

    nu: Poisson ratio in [0, 0.5]. method: 'series' (Hencky) or 'shooting' (ODE).
    """
    nu = _check_nu(nu)
    if method == "series":
        return float(sum(_series_solution(nu)[1]))
    if method == "shooting":
        return _shooting_solution(nu)[1]
    raise ValueError(f"method must be 'series' or 'shooting', got {method!r}")


def _load_ratio(p_mpa: float, radius_mm: float, youngs_mpa: float, thickness_mm: float) -> float:
    for name, v in (("pressure", p_mpa), ("radius", radius_mm), ("Young's modulus", youngs_mpa),
                    ("thickness", thickness_mm)):
        if not math.isfinite(v) or v < 0 or (v == 0 and name != "pressure"):
            raise ValueError(f"{name} must be finite and > 0 (pressure >= 0), got {v}")
    return p_mpa * radius_mm / (youngs_mpa * thickness_mm)


def hencky_apex_deflection(p_mpa: float, radius_mm: float, youngs_mpa: float,
                           thickness_mm: float, nu: float) -> float:
    """Apex deflection w0 (mm) of the inflated clamped disc.

    p_mpa: pressure difference (MPa), radius_mm: clamp radius a (mm),
    youngs_mpa: E (MPa), thickness_mm: h (mm), nu: Poisson ratio.
    """
    q = _load_ratio(p_mpa, radius_mm, youngs_mpa, thickness_mm)
    return hencky_coefficient(nu) * radius_mm * q ** (1.0 / 3.0)


def hencky_profile(p_mpa: float, radius_mm: float, youngs_mpa: float, thickness_mm: float,
                   nu: float, r_mm) -> np.ndarray:
    """Deflection w(r) (mm), shape (k,), at radii r_mm (k,) in [0, a] mm; w(a) = 0."""
    q = _load_ratio(p_mpa, radius_mm, youngs_mpa, thickness_mm)
    r = np.asarray(r_mm, dtype=np.float64)
    if np.any(r < 0) or np.any(r > radius_mm * (1 + 1e-12)):
        raise ValueError("radii must lie in [0, radius_mm]")
    rho2 = np.minimum(r / radius_mm, 1.0) ** 2
    a = np.asarray(_series_solution(_check_nu(nu))[1])
    n = np.arange(len(a))
    # sum a_n (1 - rho^(2n+2)); every term is >= 0, so no cancellation.
    w = ((1.0 - rho2[..., None] ** (n + 1)) * a).sum(axis=-1)
    return radius_mm * q ** (1.0 / 3.0) * w


def hencky_center_stress(p_mpa: float, radius_mm: float, youngs_mpa: float,
                         thickness_mm: float, nu: float) -> float:
    """Radial (= hoop) membrane stress at the apex, MPa: (b0/4) E (p a/(E h))^(2/3)."""
    q = _load_ratio(p_mpa, radius_mm, youngs_mpa, thickness_mm)
    return 0.25 * hencky_b0(nu) * youngs_mpa * q ** (2.0 / 3.0)


def hencky_edge_stress(p_mpa: float, radius_mm: float, youngs_mpa: float,
                       thickness_mm: float, nu: float) -> float:
    """Radial membrane stress at the clamp r = a, MPa."""
    q = _load_ratio(p_mpa, radius_mm, youngs_mpa, thickness_mm)
    b = _series_b(hencky_b0(nu))
    return 0.25 * float(b.sum()) * youngs_mpa * q ** (2.0 / 3.0)


# --- shooting method (independent cross-check) --------------------------------

def _rhs(rho, y):
    # y = (S, S', W) with W' = -2 rho / S (deflection integrated outward, W(0)=0).
    s, ds, _ = y
    return [ds, -3.0 * ds / rho - 8.0 / (s * s), -2.0 * rho / s]


def _shoot(b0: float, nu: float):
    # Start off the singular point rho = 0 with the series' first terms:
    # S = b0 - rho^2 / b0^2 + ..., so S' = -2 rho / b0^2.
    r0 = 1e-4
    b2 = -1.0 / b0 ** 2
    y0 = [b0 + b2 * r0 ** 2, 2.0 * b2 * r0, -r0 ** 2 / b0]
    sol = solve_ivp(_rhs, (r0, 1.0), y0, method="DOP853", rtol=1e-12, atol=1e-14)
    s1, ds1, w1 = sol.y[:, -1]
    return (1.0 - nu) * s1 + ds1, -w1


@lru_cache(maxsize=64)
def _shooting_solution(nu: float) -> tuple[float, float]:
    """(b0, K) by shooting on the stress ODE."""
    b0 = brentq(lambda b: _shoot(b, nu)[0], _B0_LO, _B0_HI, xtol=1e-14, rtol=1e-14)
    # W(1) = -integral_0^1 2 rho / S = -K, so the apex deflection is -W(1).
    return b0, _shoot(b0, nu)[1]


def _shooting_profile(nu: float, rho) -> np.ndarray:
    """Dimensionless deflection w / (a q^(1/3)) at rho (k,) in [0, 1], by shooting."""
    nu = _check_nu(nu)
    b0 = _shooting_solution(nu)[0]
    r0 = 1e-4
    b2 = -1.0 / b0 ** 2
    y0 = [b0 + b2 * r0 ** 2, 2.0 * b2 * r0, -r0 ** 2 / b0]
    rho = np.asarray(rho, dtype=np.float64)
    ts = np.unique(np.clip(np.r_[rho, 1.0], r0, 1.0))
    sol = solve_ivp(_rhs, (r0, 1.0), y0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=ts)
    w_out = np.interp(np.clip(rho, r0, 1.0), sol.t, sol.y[2])
    # w(rho) = W(rho) - W(1) since W integrates -2 rho / S outward from the centre.
    return w_out - sol.y[2][-1]
