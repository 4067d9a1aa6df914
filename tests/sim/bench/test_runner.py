"""`fabsim bench` machinery on a tiny configuration: schema of bench.json,
bench.md tables, plots. Physics accuracy is not asserted here (coarse meshes,
few steps); no wall-clock limits either."""
from __future__ import annotations

import json
import math

import pytest

from fabsim.sim.bench.runner import run_bench
from fabsim.sim.bench.thermoforming import BenchConfig, config_for

KEYS = {"pipeline", "case", "parameters", "runtime_s", "error", "error_kind", "reference"}

TINY = BenchConfig(
    hencky_areas=(80.0, 40.0), hemisphere_areas=(80.0, 40.0), solver_area=80.0, speed_area=80.0,
    operators_area=80.0, vent_areas=(16.0,), sweep_dpi=25, speed_dpi=25, real_molds_area=80.0,
    overrides=dict(pressure_steps=4, hold_steps=2, load_step_mm=6.0, newton_max_iterations=20))


@pytest.fixture(scope="module")
def bench_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "out"
    seen = []
    points = run_bench(out, progress=lambda f, m: seen.append((f, m)), threads=1, pipelines=["thermoform"],
                       configs={"thermoform": TINY})
    return out, points, seen


def test_bench_json_schema(bench_out):
    out, points, _ = bench_out
    data = json.loads((out / "bench.json").read_text())
    assert data == json.loads(json.dumps(points))
    assert {p["case"] for p in data} == set(TINY.cases)
    for p in data:
        assert KEYS <= set(p), p.keys()
        assert p["pipeline"] == "thermoform"
        assert isinstance(p["parameters"], dict) and p["parameters"]
        assert math.isfinite(p["runtime_s"]) and p["runtime_s"] > 0
        if p["details"].get("failed"):  # a real mold the divergence guard stopped: no residual to show
            assert p["case"] == "real_molds" and p["error"] is None and "step" in p["details"]["failed"]
            continue
        assert p["error"] is not None and math.isfinite(p["error"]) and p["error"] >= 0, p
        assert isinstance(p["error_kind"], str) and p["error_kind"]
        assert isinstance(p["reference"], str) and p["reference"]
        assert "total" in p["details"]["timings_s"]


def test_bench_cases_content(bench_out):
    _, points, _ = bench_out
    by = {}
    for p in points:
        by.setdefault(p["case"], []).append(p)
    assert len(by["free_inflation_hencky"]) == 2
    assert all("Hencky" in p["reference"] for p in by["free_inflation_hencky"])
    ref = [p for p in by["hemisphere_refinement"] if "itself" in p["reference"]]
    assert len(ref) == 1 and ref[0]["error"] == 0.0
    assert all("coverage" in p["details"] for p in by["hemisphere_refinement"])
    solvers = {p["parameters"]["linear_solver"] for p in by["linear_solver"]}
    assert solvers == {"cg", "ldlt"}
    ops = {p["label"]: p for p in by["operators_left_out"]}
    assert "stick" in ops["stick_on_contact"]["details"]["friction_left_out"]
    assert "0" in ops["friction μ=0"]["details"]["friction_left_out"]
    assert "friction_left_out" not in ops["friction μ=0.8"]["details"]
    # tracking left out on the dome, said why; forced on, it ran and its cost is measured
    assert "depression" in ops["friction μ=0.8"]["details"]["air_pocket_tracking_left_out"]
    assert ops["friction μ=0.8"]["details"]["depression_check_s"] > 0
    assert "air_pocket_tracking_left_out" not in ops["--all-operators"]["details"]
    assert ops["--all-operators"]["details"]["air_pocket_tracking_s"] > 0
    # every bundled model, stood upright at 60 mm, with what an operator asks of the run
    real = {p["label"]: p for p in by["real_molds"]}
    assert set(real) == {"spot", "bob", "cat", "earth"}
    for p in real.values():
        assert p["parameters"]["up"] == "y"   # Y-up files stood up with --up y
        d = p["details"]
        assert d["failed"] or ((not d["ok"] or d["unconverged_substeps"] == 0) and d["steps_retried"] >= 0)


def test_bench_markdown_and_plots(bench_out):
    out, _, seen = bench_out
    md = (out / "bench.md").read_text()
    assert "| run |" in md and "|---|" in md
    assert "run time (s)" in md and "What dominates" in md
    assert "Faster:" in md
    pngs = list(out.glob("*.png"))
    assert pngs, "no plot written"
    assert (out / "thermoform_free_inflation_hencky.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert seen and seen[-1][0] == 1.0
    # atomic: no temporary siblings left
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".out.")]


def test_generic_tables_and_plots_for_other_pipelines(tmp_path):
    from fabsim.sim.bench.runner import bench_module
    from fabsim.sim.bench.tables import generic_markdown, plot_case

    pts = [{"pipeline": "x", "case": "refine", "case_title": "Refinement", "label": f"h={h}",
            "parameters": {"h": h}, "runtime_s": 1.0 / h, "error": h ** 2, "error_kind": "L2 error",
            "reference": "analytic", "details": {"timings_s": {"total": 1.0 / h, "solve": 0.8 / h}}}
           for h in (0.5, 0.25)]
    md = generic_markdown(pts)
    assert "### Refinement" in md and "| h=0.25 | 4.00 | 0.0625 | analytic | solve 3.20 s (80 %) |" in md
    assert plot_case(pts, tmp_path / "p.png") and (tmp_path / "p.png").stat().st_size > 1000
    assert not plot_case([dict(pts[0], error=None)], tmp_path / "q.png")
    with pytest.raises(ValueError, match="unknown bench pipeline"):
        bench_module("nope")


def test_a_thermoforming_case_can_be_run_alone():
    cfg = config_for(True, ["real_molds", "real_molds"])
    assert cfg.cases == ("real_molds",) and cfg.real_molds_area == 8.0
    assert config_for(False, ["real_molds"]).real_molds_area == 2.0  # the default sheet
    with pytest.raises(ValueError, match="unknown thermoforming bench case"):
        config_for(False, ["nope"])
