"""The multi-immersion bench module's contract (sim/bench/runner.py): point schema, the
stretch sweep against its finest run, the search points for N = 1, 2 with the
hand choice and best single dip beside them, and the segmentation's two rules, on a
tiny config (a box)."""
from __future__ import annotations

import json

import numpy as np
import trimesh

from fabsim.sim.bench import multi_immersion as bm
from fabsim.sim.report import plain

KEYS = {"pipeline", "case", "case_title", "label", "parameters", "runtime_s", "error", "error_kind", "reference",
        "details"}


def _box(path):
    m = trimesh.creation.box((40.0, 30.0, 20.0))
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=5.0)
    trimesh.Trimesh(v, f, process=False).export(path)
    return str(path)


def test_tiny_bench(tmp_path):
    cfg = bm.BenchConfig(model=_box(tmp_path / "box.obj"), scale=1.0, sweep_levels=(("4 mm", 10, 4.0), ("2 mm", 10, 2.0)),
                         auto_ns=(1, 2), spiral_count=4, refine=0, shared_evaluation=True,
                         dip_overrides={"dpi": 10, "track_spacing_mm": 2.0, "depth_step_mm": 2.0,
                                        "contour_edge_mm": 2.0},
                         segmentation_models=(("box", _box(tmp_path / "box2.obj")),))
    seen = []
    pts = bm.run(True, tmp_path, 1, lambda f, m: seen.append(f), config=cfg)
    assert seen and max(seen) == 1.0
    json.dumps(plain(pts), allow_nan=False)
    for p in pts:
        assert KEYS <= set(p) and p["pipeline"] == "multi_immersion"
        assert p["runtime_s"] >= 0 and "timings_s" in p["details"]
    sw = [p for p in pts if p["case"] == "dip_stretch_resolution"]
    assert [p["parameters"]["h_mm"] for p in sw] == [4.0, 2.0]
    assert sw[0]["error"] is not None and sw[0]["error"] >= 0 and sw[-1]["error"] is None
    d = sw[0]["details"]["difference_vs_reference"]
    assert d["faces"] > 0 and 0 <= d["p95_abs"] <= d["max_abs"]
    au = [p for p in pts if p["case"] == "auto_search"]
    assert [p["parameters"]["n"] for p in au] == [1, 2]
    for p in au:
        det = p["details"]
        assert len(det["chosen"]) == p["parameters"]["n"]
        assert p["error"] == det["worst_stretch"] and np.isfinite(p["error"])
        assert det["hand_choice"] is not None and det["best_single"]["worst_stretch"] >= 1.0
    # two dips must cover (within the declared slack) at least what the chosen single dip covers
    assert au[1]["details"]["coverage"] >= au[0]["details"]["coverage"] - au[1]["details"]["coverage_slack"]
    sg = [p for p in pts if p["case"] == "segmentation_real_models"]
    assert [p["parameters"]["seam_cost_mm"] for p in sg] == [0.0, 1.0]
    assert sg[1]["error"] <= sg[0]["error"] and sg[1]["details"]["regions"] <= sg[0]["details"]["regions"]
    md = bm.markdown(pts)
    assert "Segmentation of three upright dips" in md
    assert "Automatic directions" in md and "hand choice" in md and "mean abs Δσ1" in md
