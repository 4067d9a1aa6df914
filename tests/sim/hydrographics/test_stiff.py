"""Stiff and extreme hydrographics cases (issue 4): dip speed 0.1 and 10 mm/s,
the sphere's south pole (θ -> 180°), a film ten times thinner, a sharp-edged
box. Each must finish with finite results and say what happened in the report."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fabsim.resources import model_path
from fabsim.sim.hydrographics.pixel_map import LANDED
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pipeline import hydrograph

COARSE = dict(dpi=10, depth_step_mm=2.0, contour_edge_mm=2.0, preview=False)


def _sphere(**kw):
    return hydrograph(HydrographInputs(model_path=str(model_path("earth", "earth_sphere.obj")), scale=40.0,
                                       pose=(180, 0, 0, 0, 0, 0), **{**COARSE, **kw}))


def _finite(res):
    landed = res.status == LANDED
    assert landed.sum() > 500
    assert np.all(np.isfinite(res.landed_point[landed]))
    rep = res.report.data
    assert rep["stretch"] is not None and all(np.isfinite(v) for v in (rep["stretch"]["max"], rep["stretch"]["mean"]))
    return rep


@pytest.fixture(scope="module")
def reference():
    """5 mm/s, 0.5 mm film, both models."""
    return {m: _sphere(film_model=m, ink_thickness=False) for m in ("stokes", "viscous")}


@pytest.mark.parametrize("model", ["stokes", "viscous"])
def test_dip_speed_0p1_and_10(model, reference):
    ref = reference[model]
    for v in (0.1, 10.0):
        res = _sphere(film_model=model, ink_thickness=False, dip_speed_mm_s=v)
        rep = _finite(res)
        both = (res.status == LANDED) & (ref.status == LANDED)
        d = np.linalg.norm(res.landed_point[both] - ref.landed_point[both], axis=1)
        if model == "stokes":
            # eq 3.2 is linear in v_d and dt = step / v_d: the map cannot depend on the speed
            assert d.max() < 1e-6
        else:
            # the viscous sheet is rate-independent up to its (tiny) inertia
            assert np.percentile(d, 99) < 0.5
        if v == 0.1:
            assert any("dip speed 0.1 mm/s" in w for w in rep["warnings"])
        assert rep["dip"]["time_s"] == pytest.approx(80.0 / v, rel=1e-6)


def test_south_pole_theta_to_180():
    """North pole first: the last point (the south pole) has θ -> 180°, where eq 3.1
    is singular; the factor is bounded, counted and reported, nothing blows up."""
    for bound in (150.0, 170.0):
        res = _sphere(film_model="stokes", theta_max_deg=bound, contour_edge_mm=1.0)
        rep = _finite(res)
        th = rep["theta"]
        assert th["max_deg"] > bound and th["bound_deg"] == bound
        assert 0 < th["bounded_fraction_of_boundary_points"] < 0.05
        assert th["first_bounded_depth_mm"] > 60.0
        assert any("θ exceeded" in w for w in rep["warnings"])
        assert max(s["max_speed_mm_s"] for s in rep["steps"]) < 5.0 * np.tan(np.radians(bound / 2)) * 1.01
    # the viscous sheet under a bounded boundary speed (coarse steps see θ up to ~160°)
    rep = _sphere(film_model="viscous", ink_thickness=False, theta_max_deg=150.0).report.data
    assert rep["theta"]["bounded_fraction_of_boundary_points"] > 0
    assert np.isfinite(rep["film"]["thickness_min_mm"])


def test_film_ten_times_thinner(reference):
    thick = reference["viscous"]
    thin = _sphere(film_model="viscous", ink_thickness=False, thickness_mm=0.05)
    rep = _finite(thin)
    assert any("thickness 0.05 mm" in w for w in rep["warnings"])
    # a uniformly thinner sheet scales every membrane force alike: the same flow
    both = (thin.status == LANDED) & (thick.status == LANDED)
    d = np.linalg.norm(thin.landed_point[both] - thick.landed_point[both], axis=1)
    assert np.percentile(d, 99) < 0.5
    assert rep["film"]["thickness_min_mm"] < thick.report.data["film"]["thickness_min_mm"]


@pytest.mark.parametrize("pose", [(0, 0, 0, 0, 0, 0), (0, 0, 45, 0, 0, 0), (20, 10, 0, 0, 0, 0)])
def test_sharp_edged_box(tmp_path, pose):
    """Flat bottom first (the whole face meets the water at once), vertical
    edges, tilted: creases keep their faces' normals; the flat top is reported."""
    p = tmp_path / "box.stl"
    trimesh.creation.box((60.0, 40.0, 30.0)).export(p)
    # the viscous sheet on the flat-bottomed pose only (the hardest: a whole face at once)
    for model in ("stokes", "viscous") if pose == (0, 0, 0, 0, 0, 0) else ("stokes",):
        res = hydrograph(HydrographInputs(model_path=str(p), pose=pose, film_model=model, ink_thickness=False,
                                          **COARSE))
        rep = _finite(res)
        assert rep["particles"]["lost"] == 0
        assert rep["coverage"]["fraction"] > 0.5
        if pose[0] == 0 and pose[1] == 0:
            assert any("flat top" in w for w in rep["warnings"])
            # under the flat bottom (θ = 0, eq 3.1 gives u = 0) the film lands where it lies
            landed = res.status == LANDED
            pt = res.landed_point
            bottom = landed & (pt[..., 2] < 1e-6)
            rows, cols = np.nonzero(bottom)
            x = res.origin_xy[0] + (cols + 0.5) * res.pixel_mm
            y = res.origin_xy[1] + (rows + 0.5) * res.pixel_mm
            assert bottom.sum() > 100
            assert np.allclose(pt[bottom][:, 0], x, atol=1e-6) and np.allclose(pt[bottom][:, 1], y, atol=1e-6)
