"""--film-model auto is what a plain hydrograph run does (issue 17): Stokes where
its stretch rate stays within the thesis' limit (§3.3.5.2), the viscous sheet
for the whole dip where it does not; the report splits the dip where Stokes
first left its validity, and a Stokes map beyond it is not ok."""
from __future__ import annotations

import numpy as np
import pytest

from fabsim.app.cli.main import build_parser
from fabsim.app.cli.hydrograph import hydrograph_inputs_from_args
from fabsim.resources import model_path
from fabsim.sim.hydrographics.inputs import STOKES_STRETCH_LIMIT, HydrographInputs
from fabsim.sim.hydrographics import viscous_sheet
from fabsim.sim.hydrographics.pipeline import hydrograph
from fabsim.sim.options import default_of, meta

COARSE = dict(model_path=str(model_path("earth", "earth_sphere.obj")), scale=40.0, pose=(180, 0, 0, 0, 0, 0),
              dpi=10, depth_step_mm=2.0, contour_edge_mm=2.0, preview=False)


def test_auto_is_the_default_everywhere():
    assert default_of(HydrographInputs, "film_model") == "auto"
    assert "auto" in meta(HydrographInputs, "film_model").choices
    assert HydrographInputs(model_path="m.obj").film_model == "auto"
    args = build_parser().parse_args(["hydrograph", "m.obj"])
    assert hydrograph_inputs_from_args(args).film_model == "auto"


@pytest.fixture(scope="module")
def stokes_sphere():
    return hydrograph(HydrographInputs(film_model="stokes", **COARSE))


def test_plain_run_switches_where_stokes_leaves_its_validity(stokes_sphere):
    """The Ø80 mm sphere north pole first: round the pole the film lands nearly
    where it lies (eq 3.1 vanishes there), so Stokes stays within 0.3 over the
    first part of the dip; its southern half stretches far beyond (test_viscous),
    so Stokes leaves its validity before the equator (40 mm)."""
    plain = hydrograph(HydrographInputs(**COARSE))
    rep = plain.report.finish(ok=True)
    fm = rep["film_model"]
    assert fm["requested"] == "auto" and fm["used"] == "viscous" and fm["passes"] == ["stokes", "viscous"]
    parts = fm["parts"]
    assert [p["model"] for p in parts] == ["viscous", "viscous"]
    first = parts[1]["depth_mm"][0]
    assert parts[0]["depth_mm"] == [0.0, first] and parts[1]["depth_mm"][1] == pytest.approx(80.0, abs=0.1)
    assert 2.0 < first < 40.0
    assert parts[0]["stokes_stretch_rate_max"] <= STOKES_STRETCH_LIMIT < parts[1]["stokes_stretch_rate_max"]
    assert parts[1]["stokes_stretch_rate_max"] == pytest.approx(fm["stokes_stretch_rate_max"])
    assert all(p["within_validity"] for p in parts)
    assert "mid-dip" in parts[0]["why"] and "per dip" in fm["rule"]
    assert rep["ok"] is True and rep["not_ok"] == [] and rep["error"]["newton_steps_not_converged"] == 0
    assert "viscous_sheet" in rep["operators"]["used"] and "auto" in rep["operators"]["used"]["viscous_sheet"]
    # the same Stokes pass as --film-model stokes: the same first depth beyond the limit
    st = stokes_sphere.report.data["film_model"]["parts"]
    assert st[1]["depth_mm"][0] == pytest.approx(first)
    assert st[0]["within_validity"] and not st[1]["within_validity"]


def test_stokes_beyond_its_limit_is_not_ok(stokes_sphere):
    rep = stokes_sphere.report
    rep.finish(ok=True)
    data = rep.data
    assert data["ok"] is False
    first = data["film_model"]["parts"][1]["depth_mm"][0]
    assert len(data["not_ok"]) == 1 and "--film-model stokes" in data["not_ok"][0]
    assert f"from depth {first:.1f} mm" in data["not_ok"][0]
    assert data["stretch"]["max_rate"] > STOKES_STRETCH_LIMIT


def test_auto_keeps_stokes_within_a_raised_limit(stokes_sphere):
    """A limit above the sphere's largest Stokes rate: auto keeps Stokes for the
    whole dip, one part, within validity, the viscous sheet left out with why."""
    limit = stokes_sphere.report.data["film_model"]["stokes_stretch_rate_max"] + 0.5
    res = hydrograph(HydrographInputs(stokes_stretch_limit=limit, **COARSE))
    data = res.report.finish(ok=True)
    fm = data["film_model"]
    assert fm["used"] == "stokes" and fm["passes"] == ["stokes"]
    assert len(fm["parts"]) == 1 and fm["parts"][0]["model"] == "stokes" and fm["parts"][0]["within_validity"]
    assert fm["parts"][0]["depth_mm"][0] == 0.0
    assert data["ok"] is True
    assert "stretch stays small" in data["operators"]["left_out"]["viscous_sheet"]
    # the same Stokes map as --film-model stokes
    assert np.array_equal(res.status, stokes_sphere.status)


def test_a_viscous_step_short_of_its_tolerance_is_not_ok(monkeypatch):
    """Converged or honest: the plain run above converges every viscous step (its
    report is ok); with Newton cut to one iteration the same dip leaves steps short
    of the tolerance, and the report says so in `ok` and `not_ok`, not only in a warning."""
    monkeypatch.setattr(viscous_sheet, "VISCOUS_NEWTON_MAX_ITER", 1)
    rep = hydrograph(HydrographInputs(**COARSE)).report.finish(ok=True)
    assert rep["film_model"]["used"] == "viscous"
    short = rep["error"]["newton_steps_not_converged"]
    assert short > 0 and rep["ok"] is False
    assert any("Newton solve stopped short" in m and f"in {short} steps" in m for m in rep["not_ok"])
