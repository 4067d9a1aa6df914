"""Free inflation (bubble test) of a clamped circular elastic sheet against
Hencky's membrane solution (fabsim.sim.thermoforming.hencky, no simulation code).

Regime: q = p a / (E h) <= 1e-3, where the Föppl-Hencky theory (small strain,
moderate rotation) is accurate, so the remaining difference to the simulation
is the simulation's discretisation error. The clamp is a 30 mm circle (a = 15
mm) so that a max-area-8 mm² sheet is coarse enough for its discretisation
error to be visible and shrink under refinement.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fabsim.sim.thermoforming.hencky import hencky_apex_deflection
from fabsim.sim.thermoforming.pipeline import thermoform
from fabsim.sim.thermoforming.inputs import ThermoformInputs

DIAMETER_MM = 30.0
PRESSURE_PA = 50.0
E_MPA = 1.0
H_MM = 1.0
NU = 0.5
STEPS = 8


def _inflate(max_area: float):
    inp = ThermoformInputs(no_mold=True, sheet_shape="circle", sheet_size_mm=DIAMETER_MM,
                           yield_stress_pa=math.inf, youngs_modulus_mpa=E_MPA, thickness_mm=H_MM, poisson=NU,
                           pressure_pa=PRESSURE_PA, pressure_steps=STEPS, max_area_mm2=max_area, preview=False)
    return thermoform(inp)


@pytest.fixture(scope="module")
def runs():
    return {ma: _inflate(ma) for ma in (8.0, 2.0)}


def test_load_parameter_is_in_hencky_regime():
    q = PRESSURE_PA * 1e-6 * (DIAMETER_MM / 2) / (E_MPA * H_MM)
    assert q <= 1e-3


def test_report_free_inflation_section(runs):
    for ma, res in runs.items():
        data = res.report.data
        fi = data["free_inflation"]
        p, w = fi["pressure_pa"], fi["apex_height_mm"]
        assert isinstance(p, list) and isinstance(w, list)
        assert len(p) == len(w) >= STEPS
        assert all(math.isfinite(v) for v in p + w)
        # a monotone ramp to the final pressure, a rising bubble
        assert np.all(np.diff(p) > 0) and p[-1] == pytest.approx(PRESSURE_PA, rel=1e-12)
        assert np.all(np.diff(w) > 0) and w[0] > 0
        # the last apex height is the formed sheet's highest point (clamp at z = 0)
        assert w[-1] == pytest.approx(float(np.abs(res.x_formed[:, 2]).max()), rel=1e-12)
        # clamped rim stays put
        rim = res.sheet.boundary
        np.testing.assert_allclose(res.x_formed[rim, 2], 0.0, atol=1e-9)
        np.testing.assert_allclose(res.x_formed[rim, :2], res.sheet.rest_xy[rim], atol=1e-9)
        # the report says which physics was on
        assert "plasticity" in data["operators"]["left_out"]
        assert "mold_contact" in data["operators"]["left_out"]
        assert "air_pressure" in data["operators"]["used"]


@pytest.mark.parametrize("max_area", [8.0, 2.0])
def test_matches_hencky_within_3_percent(runs, max_area):
    fi = runs[max_area].report.data["free_inflation"]
    a = DIAMETER_MM / 2
    # the reference, computed here independently of the report
    ref = np.array([hencky_apex_deflection(p * 1e-6, a, E_MPA, H_MM, NU) for p in fi["pressure_pa"]])
    np.testing.assert_allclose(fi["hencky_apex_mm"], ref, rtol=1e-9)
    w = np.array(fi["apex_height_mm"])
    rel = np.abs(w - ref) / ref
    np.testing.assert_allclose(fi["hencky_relative_error"], rel, rtol=1e-9, atol=1e-15)
    err_max = runs[max_area].report.data["error"]["hencky_relative_error_max"]
    assert err_max == pytest.approx(float(rel.max()), rel=1e-9)
    print(f"max_area {max_area} mm²: Hencky relative error max {err_max:.3e}, "
          f"apex {w[-1]:.4f} mm vs {ref[-1]:.4f} mm")
    assert err_max < 0.03
    # the p^(1/3) law of the membrane: apex / p^(1/3) is constant within the same 3 %
    ratio = w / np.cbrt(np.array(fi["pressure_pa"]))
    assert ratio.max() / ratio.min() < 1.03


def test_refinement_reduces_the_hencky_error(runs):
    e8 = runs[8.0].report.data["error"]["hencky_relative_error_max"]
    e2 = runs[2.0].report.data["error"]["hencky_relative_error_max"]
    print(f"Hencky relative error: max_area 8 mm² {e8:.3e}, 2 mm² {e2:.3e}")
    assert e2 < e8
