"""sim/bench/droplets.py keeps the bench contract of sim/bench/runner.py (the lead's `fabsim bench`):
one dict per point with the agreed keys, timings per stage and triangle counts; its errors
are the analytic references' (eq 2.4), so they must fall with the time step. Speed is
measured, never asserted."""
import math

from fabsim import _core
from fabsim.sim.bench import droplets as B

KEYS = {"pipeline", "case", "case_title", "label", "parameters", "runtime_s", "error", "error_kind", "reference",
        "details"}


def check_point(p):
    assert set(p) == KEYS
    assert p["pipeline"] == "droplets"
    assert isinstance(p["parameters"], dict) and isinstance(p["details"], dict)
    assert isinstance(p["runtime_s"], float) and p["runtime_s"] > 0
    assert p["error"] is None or (isinstance(p["error"], float) and math.isfinite(p["error"]))
    assert isinstance(p["details"]["timings_s"], dict) and p["details"]["triangles"] > 0


def test_shrinking_sphere_points_follow_eq_2_4_at_first_order():
    _core.set_num_threads(1)
    pts = B.shrinking_sphere(True, 1)
    for p in pts:
        check_point(p)
        assert p["case"] == "shrinking_sphere_refinement" and p["error"] < 0.02
    by = {(p["parameters"]["edge_length_mm"], p["parameters"]["dt_s"]): p["error"] for p in pts}
    for h in (0.2, 0.1):
        assert 1.6 < by[(h, 2e-3)] / by[(h, 1e-3)] < 2.4


def test_speed_point_and_progress_contract():
    _core.set_num_threads(1)
    pts = B.speed(True, 1, sizes=(5000,), steps=2, preconditioners=("ic",))
    assert len(pts) == 1
    check_point(pts[0])
    # the error these steps bought: volume drift against the rest volume, small
    assert pts[0]["error"] is not None and 0 <= pts[0]["error"] < 0.01 and pts[0]["details"]["steps_per_s"] > 0
    assert {"mean_curvature_flow", "remeshing", "volume_correction"} <= set(pts[0]["details"]["timings_s"])


def test_run_with_a_case_config_and_progress():
    seen = []
    pts = B.run(True, None, 1, lambda f, m: seen.append((f, m)), cases=["shrinking_sphere_refinement"])
    assert {p["case"] for p in pts} == {"shrinking_sphere_refinement"}
    assert seen[0][0] == 0.0 and seen[-1][0] == 1.0
    import pytest

    with pytest.raises(ValueError, match="unknown droplets bench case"):
        B.run(True, None, 1, lambda f, m: None, cases=["nope"])


def test_operators_left_out_same_mesh_as_all_operators():
    """Rain on glass: the scene-driven merge tests (boxes apart: no test) and --all-operators
    (every pair) give the same mesh; the report says which was used."""
    pts = B.operators_left_out(True, 1, frames=15)
    assert len(pts) == 2
    for p in pts:
        check_point(p)
    by = {p["parameters"]["all_operators"]: p for p in pts}
    assert "boxes overlap" in by[False]["details"]["operator_merging"]
    assert "forced by --all-operators" in by[True]["details"]["operator_merging"]
    assert by[True]["details"]["same_mesh_size"] and by[True]["error"] == 0.0
    assert by[True]["details"]["merges"] == by[False]["details"]["merges"]


def test_rayleigh_plateau_points_contract():
    _core.set_num_threads(1)
    pts = B.rayleigh_plateau(True, 1)
    for p in pts:
        check_point(p)
        assert p["case"] == "rayleigh_plateau"
    modes = [p for p in pts if p["label"].startswith("mode")]
    assert [p["error_kind"].startswith("amplitude") for p in modes] == [True, False, False]
    assert all(p["error"] < 0.1 for p in modes[1:])          # growth rate against the model's
    faucet = pts[-1]["details"]
    assert faucet["main_drops"] >= 5 and faucet["drop_column_length_std_mm"] >= 0
