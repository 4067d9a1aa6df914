"""The hydrographics bench module's contract (sim/bench/runner.py): point schema,
errors against the analytic reference and the finest level, on a tiny config."""
from __future__ import annotations

import json
import math

import pytest

from fabsim.sim.bench import hydrographics as bh
from fabsim.sim.report import plain

KEYS = {"pipeline", "case", "case_title", "label", "parameters", "runtime_s", "error", "error_kind", "reference",
        "details"}


def test_tiny_bench(tmp_path):
    cfg = bh.BenchConfig(annulus_edges=(4.0, 2.0), sphere_levels=((4.0, 400.0, 4.0), (2.0, 100.0, 2.0)),
                         sphere_dpi=8, pixel_map_dpi=10, speed_dpi=10, speed_models=("stokes", "viscous"),
                         viscous_speed_dpi=10, speed_depth_step_mm=4.0, speed_contour_edge_mm=4.0,
                         left_out_dpi=10, left_out_level=(4.0, 400.0, 2.0),
                         auto_models=(("earth", "earth_sphere.obj"),), auto_dpi=8, auto_depth_step_mm=4.0)
    seen = []
    pts = bh.run(True, tmp_path, 1, lambda f, m: seen.append(f), config=cfg)
    assert seen and max(seen) == 1.0
    json.dumps(plain(pts), allow_nan=False)
    for p in pts:
        assert KEYS <= set(p) and p["pipeline"] == "hydrographics"
        assert p["runtime_s"] >= 0 and "timings_s" in p["details"]
    cases = {p["case"] for p in pts}
    assert cases == {"annulus_laplace", "sphere_refinement", "pixel_map", "operators_left_out", "speed_sphere",
                     "film_auto"}
    ann = [p for p in pts if p["case"] == "annulus_laplace" and p["parameters"]["model"] == "stokes"]
    rate = math.log(ann[0]["error"] / ann[1]["error"]) / math.log(2.0)
    assert rate > 1.7
    sph = [p for p in pts if p["case"] == "sphere_refinement"]
    assert sph[0]["error"] > 0 and sph[-1]["error"] is None
    assert "south" in sph[0]["details"]["meridian_shift_vs_finest"]
    pm = [p for p in pts if p["case"] == "pixel_map" and p["label"] == "lattice"][0]
    assert pm["error"] is not None and pm["error"] < 0.5
    vis = [p for p in pts if p["case"] == "speed_sphere" and p["parameters"]["film_model"] == "viscous"][0]
    assert vis["details"]["film_model"]["used"] == "viscous"
    assert "north" in vis["details"]["meridian_shift_vs_stokes"]
    # the blank sphere needs no ink pass: left out and said why; forced on, the same landing points
    lo = {p["parameters"]["all_operators"]: p for p in pts if p["case"] == "operators_left_out"}
    assert "ink_thickness" in lo[False]["details"]["operators_left_out"]
    assert lo[False]["details"]["film_model"]["passes"] == ["viscous"]
    assert lo[True]["details"]["film_model"]["passes"] == ["stokes", "viscous"]
    assert lo[True]["details"]["operators_left_out"] == {}
    assert lo[True]["error"] < 1e-6 and lo[True]["details"]["landed_differently"] == 0
    # the 60 mm globe stretches Stokes beyond 0.3: a plain run (auto) runs the viscous sheet and stays ok
    auto = [p for p in pts if p["case"] == "film_auto"]
    assert len(auto) == 1 and auto[0]["parameters"]["scale"] == pytest.approx(30.0)
    fm = auto[0]["details"]["film_model"]
    assert fm["requested"] == "auto" and fm["passes"] == ["stokes", "viscous"] and auto[0]["details"]["ok"]
    md = bh.markdown(pts)
    assert "| earth | " in md and "stokes + viscous" in md
    assert "--all-operators" in md
    assert "southern half" in md and "Pixel map at 10 dpi" in md and "target" in md
