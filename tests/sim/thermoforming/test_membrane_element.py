"""One elastoplastic membrane element (thesis §4.3.1, eq 4.1-4.7) against numpy.

Everything the core returns is re-derived here independently: the stress of
eq 4.2 from F = Ds Dm^-1 and Fe = F Fp^-1, von Mises of eq 4.4, the hardening
line of eq 4.5 from the returned Fp, and the flow rule Fp <- V S^gamma V^T Fp
(eq 4.7 in the unnormalised form documented in core/sheet/elastoplastic_membrane.h) from the
SVD of the trial Fe and the returned gamma.
"""
from __future__ import annotations

import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.thermoforming.sheet_forming import SheetMaterial

# a general (not axis-aligned, not right-angled) rest triangle, mm
REST = np.array([[0.0, 0.0], [2.0, 0.3], [0.4, 1.7]])
FACES = np.array([[0, 1, 2]], dtype=np.int32)


def _dm_inv(rest: np.ndarray) -> np.ndarray:
    dm = np.column_stack([rest[1] - rest[0], rest[2] - rest[0]])
    return np.linalg.inv(dm)[None].copy()


DM_INV = _dm_inv(REST)


def _rotation(seed: int = 3) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


R3 = _rotation()


def _deform(F2: np.ndarray, rigid: bool = True) -> np.ndarray:
    """Vertex positions (3, 3) whose deformation gradient is R3 [F2; 0] (3x2)."""
    F = np.vstack([F2, np.zeros((1, 2))])
    if rigid:
        F = R3 @ F
    x = (F @ REST.T).T + np.array([5.0, -2.0, 7.0])
    return np.ascontiguousarray(x)


def _np_F(x: np.ndarray) -> np.ndarray:
    ds = np.column_stack([x[1] - x[0], x[2] - x[0]])
    return ds @ DM_INV[0]


def _np_stress(Fe: np.ndarray, ks: float, nu: float) -> np.ndarray:
    G = 0.5 * (Fe.T @ Fe - np.eye(2))                                  # eq 4.1
    return ks * ((1.0 - nu) * G + nu * np.trace(G) * np.eye(2))        # eq 4.2


def _np_von_mises(S: np.ndarray) -> float:
    return float(np.sqrt(max(np.trace(S) ** 2 - 3.0 * np.linalg.det(S), 0.0)))   # eq 4.4


def _np_yield(Fp: np.ndarray, s0: float, k: float) -> float:
    return s0 + k * float(np.linalg.norm(Fp.T @ Fp - np.eye(2), "fro"))          # eq 4.5


THESIS = SheetMaterial(youngs_mpa=1.0, poisson=0.5, thickness_mm=1.0, yield_stress_pa=220.0, hardening_pa=1000.0)
STIFF_HARDENING = SheetMaterial(youngs_mpa=1.0, poisson=0.3, thickness_mm=1.0, yield_stress_pa=5000.0,
                                hardening_pa=50000.0)


def test_elastic_stress_matches_eq_4_2():
    rng = np.random.default_rng(7)
    for mat in (THESIS, STIFF_HARDENING):
        for _ in range(25):
            F2 = np.eye(2) + 0.4 * rng.normal(size=(2, 2))
            if np.linalg.det(F2) < 0.2:
                continue
            Fp = np.eye(2) + 0.2 * rng.normal(size=(2, 2))
            Fp = Fp.T @ Fp  # symmetric positive definite like the flow rule produces
            x = _deform(F2)
            S, vm = _core.sheet_stress(x, FACES, DM_INV, np.ascontiguousarray(Fp[None]), mat.ks, mat.poisson)
            S, vm = np.asarray(S), np.asarray(vm)
            F = _np_F(x)
            Fe = F @ np.linalg.inv(Fp)
            S_ref = _np_stress(Fe, mat.ks, mat.poisson)
            np.testing.assert_allclose(S[0], S_ref, rtol=1e-10, atol=1e-12 * mat.ks)
            assert vm[0] == pytest.approx(_np_von_mises(S_ref), rel=1e-10, abs=1e-14)
            # the resultant is objective: a rigid rotation of the formed triangle changes nothing
            S2, _ = _core.sheet_stress(_deform(F2, rigid=False), FACES, DM_INV, np.ascontiguousarray(Fp[None]),
                                       mat.ks, mat.poisson)
            np.testing.assert_allclose(np.asarray(S2)[0], S_ref, rtol=1e-9, atol=1e-12 * mat.ks)


def test_stress_resultant_units_ks():
    """k_s = Y h0 / (1 - nu^2) in N/mm, the yield resultants sigma h0 in N/mm (Pa -> MPa)."""
    m = SheetMaterial(youngs_mpa=2.0, poisson=0.4, thickness_mm=0.5, yield_stress_pa=300.0, hardening_pa=800.0)
    assert m.ks == pytest.approx(2.0 * 0.5 / (1 - 0.16))
    assert m.yield_resultant() == pytest.approx(300e-6 * 0.5)
    assert m.hardening_resultant() == pytest.approx(800e-6 * 0.5)


def _update(x, Fp, mat):
    out = _core.sheet_plastic_update(x, FACES, DM_INV, np.ascontiguousarray(Fp[None]), mat.ks, mat.poisson,
                                     mat.yield_resultant(), mat.hardening_resultant())
    Fp_new, gamma, sv, sy, yielded = (np.asarray(a) for a in out)
    return Fp_new[0], float(gamma[0]), float(sv[0]), float(sy[0]), bool(yielded[0])


def _stretch(kind: str, lam: float) -> np.ndarray:
    if kind == "uniaxial":
        return np.diag([lam, 1.0])
    if kind == "equibiaxial":
        return np.diag([lam, lam])
    raise ValueError(kind)


@pytest.mark.parametrize("mat", [THESIS, STIFF_HARDENING], ids=["thesis", "stiff-hardening"])
@pytest.mark.parametrize("kind", ["uniaxial", "equibiaxial"])
def test_monotonic_stretch_stays_on_the_hardening_line(kind, mat):
    s0, K = mat.yield_resultant(), mat.hardening_resultant()
    Fp = np.eye(2)
    lams = np.linspace(1.0, 2.0, 21)[1:]            # 20 increments up to lambda = 2
    hardening_norms = []
    n_yielded = 0
    for lam in lams:
        x = _deform(_stretch(kind, lam))
        F = _np_F(x)
        Fe_trial = F @ np.linalg.inv(Fp)
        sv_trial = _np_von_mises(_np_stress(Fe_trial, mat.ks, mat.poisson))
        sy_trial = _np_yield(Fp, s0, K)
        Fp_new, gamma, sv, sy, yielded = _update(x, Fp, mat)
        if sv_trial > sy_trial * (1 + 1e-9):
            n_yielded += 1
            assert yielded, f"lambda {lam}: trial sigma_v {sv_trial} > sigma_y {sy_trial} but no flow"
            assert 0.0 < gamma <= 1.0
            # after the update the element sits on the yield surface
            assert sv == pytest.approx(sy, rel=1e-6)
            # ... and the yield stress is the hardening line of the returned Fp (eq 4.5)
            assert sy == pytest.approx(_np_yield(Fp_new, s0, K), rel=1e-9)
            # the reported sigma_v is the stress of the new elastic part Fe = F Fp^-1
            sv_np = _np_von_mises(_np_stress(F @ np.linalg.inv(Fp_new), mat.ks, mat.poisson))
            assert sv == pytest.approx(sv_np, rel=1e-7)
            assert sv_np == pytest.approx(sy, rel=1e-6)
            # flow rule: Fp_new = V diag(l^gamma) V^T Fp from the SVD of the trial Fe
            _, l, Vt = np.linalg.svd(Fe_trial, full_matrices=False)
            V = Vt.T
            Fp_ref = V @ np.diag(l ** gamma) @ V.T @ Fp
            np.testing.assert_allclose(Fp_new, Fp_ref, rtol=1e-8, atol=1e-10)
        else:
            assert not yielded
            np.testing.assert_array_equal(Fp_new, Fp)
        hardening_norms.append(np.linalg.norm(Fp_new.T @ Fp_new - np.eye(2)))
        Fp = Fp_new
    assert n_yielded >= 15, f"only {n_yielded} of 20 increments yielded"
    # monotonic loading: the plastic strain (and with it sigma_y) never decreases
    assert np.all(np.diff(hardening_norms) >= -1e-12)
    assert hardening_norms[-1] > 0.5
    if kind == "equibiaxial":
        # equibiaxial flow keeps Fp isotropic (the case eq 4.6's normalisation could not relax)
        assert Fp[0, 0] == pytest.approx(Fp[1, 1], rel=1e-9)
        assert abs(Fp[0, 1]) < 1e-9 * Fp[0, 0]


@pytest.mark.parametrize("kind", ["uniaxial", "equibiaxial"])
def test_below_yield_no_plastic_flow(kind):
    mat = THESIS
    s0 = mat.yield_resultant()
    # the largest stretch that stays elastic: sigma_v well below sigma_0
    lam = 1.0 + 1e-5
    x = _deform(_stretch(kind, lam))
    sv_np = _np_von_mises(_np_stress(_np_F(x), mat.ks, mat.poisson))
    assert sv_np < s0
    Fp0 = np.eye(2)
    Fp_new, gamma, sv, sy, yielded = _update(x, Fp0, mat)
    assert not yielded and gamma == 0.0
    np.testing.assert_array_equal(Fp_new, Fp0)
    assert sv == pytest.approx(sv_np, rel=1e-7)
    assert sy == pytest.approx(s0, rel=1e-12)
    # an already plastically stretched element, unloaded slightly: elastic, Fp unchanged
    x2 = _deform(_stretch(kind, 1.6))
    Fp1, *_ = _update(x2, np.eye(2), mat)
    assert not np.allclose(Fp1, np.eye(2))
    x3 = _deform(_stretch(kind, 1.6 * (1 - 1e-3)))
    Fp2, gamma2, _, _, yielded2 = _update(x3, Fp1, mat)
    assert not yielded2 and gamma2 == 0.0
    np.testing.assert_array_equal(Fp2, Fp1)


def test_many_elements_at_once_match_single_updates():
    """The batched core loop gives each element its own update (no cross-talk)."""
    mat = THESIS
    rng = np.random.default_rng(11)
    xs, fs, dms, fps = [], [], [], []
    singles = []
    for k in range(6):
        F2 = np.diag([1.0 + 0.15 * k, 1.0 + 0.05 * k])
        x = _deform(F2)
        xs.append(x)
        fs.append(FACES[0] + 3 * k)
        dms.append(DM_INV[0])
        Fp = np.eye(2) + 0.01 * rng.normal(size=(2, 2))
        Fp = 0.5 * (Fp + Fp.T)
        fps.append(Fp)
        singles.append(_update(x, Fp, mat))
    out = _core.sheet_plastic_update(np.ascontiguousarray(np.vstack(xs)), np.asarray(fs, np.int32),
                                     np.ascontiguousarray(dms), np.ascontiguousarray(fps), mat.ks, mat.poisson,
                                     mat.yield_resultant(), mat.hardening_resultant())
    Fp_b, gamma_b, sv_b, sy_b, y_b = (np.asarray(a) for a in out)
    for k, (Fp1, g1, sv1, sy1, y1) in enumerate(singles):
        np.testing.assert_allclose(Fp_b[k], Fp1, rtol=1e-12, atol=1e-14)
        assert gamma_b[k] == pytest.approx(g1, abs=1e-12)
        assert bool(y_b[k]) == y1
