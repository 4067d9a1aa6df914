"""Stiff and extreme thermoforming cases: each run either completes with finite
values everywhere and a consistent report, or stops with a SolverError that
says what happened. Never NaN, never a silently wrong result.

Cases: Young's modulus x100, a 0.2 mm sheet, the whole pressure difference in
one step, a deep bowl with vertical walls (lining it needs > 6x area stretch).
Coarse sheets (max area 6-8 mm²) keep each case around a minute.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from tests import molds
from fabsim.sim.errors import SolverError
from fabsim.sim.thermoforming.pipeline import thermoform, write_thermoform_outputs
from fabsim.sim.thermoforming.inputs import ThermoformInputs

MAX_AREA = 8.0
OUTCOMES: dict[str, dict] = {}

# sections of the report whose every leaf must be a finite number (or bool/str)
NUMERIC_SECTIONS = ("error", "sheet", "solver", "mesh", "timings_s", "steps")


def _leaves(obj, path=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, f"{path}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, obj


def _check_report_finite(data: dict) -> None:
    bad = []
    for sec in NUMERIC_SECTIONS:
        for path, v in _leaves(data.get(sec, {}), sec):
            if path == "error.attached_gap_mm" and v is None and data["sheet"]["attached_fraction"] == 0:
                continue  # documented: nothing attached, no gap statistics
            if path == "mesh.mold_base_cut_mm" and v is None:
                continue  # documented: null when no open base was cut
            if v is None or (isinstance(v, float) and not math.isfinite(v)):
                bad.append(path)
    assert not bad, f"non-finite (NaN shows as None in the report) values: {bad[:10]}"


def _case_inputs(case: str, mold_path: str) -> ThermoformInputs:
    base = dict(mold_path=mold_path, max_area_mm2=MAX_AREA, preview=False)
    if case == "youngs_x100":
        base.update(youngs_modulus_mpa=100.0)
    elif case == "thin_0.2mm":
        base.update(thickness_mm=0.2)
    elif case == "one_pressure_step":
        base.update(pressure_steps=1)
    elif case == "deep_bowl":
        pass
    else:
        raise ValueError(case)
    return ThermoformInputs(**base)


CASES = ["youngs_x100", "thin_0.2mm", "one_pressure_step", "deep_bowl"]


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_extreme_case_completes_consistently_or_fails_clearly(case, tmp_path):
    if case == "deep_bowl":
        mold_path = molds.deep_bowl(tmp_path / "deep_bowl.stl")
    else:
        mold_path = molds.hemisphere(tmp_path / "hemisphere.stl", radius=25.0)
    inp = _case_inputs(case, str(mold_path))
    t0 = time.perf_counter()
    try:
        res = thermoform(inp)
    except SolverError as exc:
        msg = str(exc)
        OUTCOMES[case] = {"outcome": "SolverError", "message": msg, "time_s": time.perf_counter() - t0}
        print(f"{case}: SolverError after {time.perf_counter() - t0:.1f} s: {msg}")
        # a clear message: says which phase/step and what went wrong, one line, no NaN talk only
        assert len(msg) > 30 and "\n" not in exc.one_line()
        assert any(w in msg for w in ("phase", "step")), msg
        # and nothing was written
        assert not (tmp_path / "out").exists()
        return
    elapsed = time.perf_counter() - t0
    data = res.report.data
    h0 = inp.thickness_mm

    # --- finite everywhere
    assert np.all(np.isfinite(res.x_formed)), "x_formed has non-finite positions"
    assert np.all(np.isfinite(res.area_stretch)) and np.all(res.area_stretch > 0)
    assert np.all(np.isfinite(res.thickness_mm)) and np.all(res.thickness_mm > 0)
    assert np.all(np.isfinite(res.run.state.Fp))
    _check_report_finite(data)

    # --- consistent report
    free = ~res.sheet.boundary
    st = data["sheet"]["area_stretch"]
    assert st["max"] == pytest.approx(float(res.area_stretch[free].max()), rel=1e-12)
    assert st["min"] == pytest.approx(float(res.area_stretch[free].min()), rel=1e-12)
    np.testing.assert_allclose(res.thickness_mm, h0 / res.area_stretch, rtol=1e-12)
    assert data["sheet"]["attached_fraction"] == pytest.approx(float(res.attached[free].mean()), rel=1e-12)
    assert data["solver"]["steps"] == len(data["steps"])
    # the clamp holds the rim at the working height
    np.testing.assert_allclose(res.x_formed[res.sheet.boundary, 2], inp.clamp_end_mm, atol=1e-9)
    np.testing.assert_allclose(res.x_formed[res.sheet.boundary, :2], res.sheet.rest_xy[res.sheet.boundary],
                               atol=1e-9)

    # --- no penetration beyond 0.1 h0, measured here against the analytic solid ∪ bed
    solid, sd_fn = ((molds.deep_bowl_solid, molds.sd_deep_bowl) if case == "deep_bowl"
                    else (molds.hemisphere_solid, molds.sd_hemisphere))
    facet = molds.facet_tolerance(solid(), sd_fn)
    d = molds.sd_with_bed(sd_fn(res.x_formed), res.x_formed)
    pen_own = float(np.maximum(0.0, -d).max())
    pen_rep = data["error"]["max_penetration_mm"]
    assert pen_rep == pytest.approx(pen_own, abs=facet + 1e-6)
    # attached vertices sit on the mold (between touching and h0/2 + the SDF slack)
    if res.attached.any():
        assert float(np.abs(d[res.attached]).max()) <= h0 + inp.sdf_voxel_mm
    # the written report is valid JSON without NaN
    out = tmp_path / "out"
    written = write_thermoform_outputs(res, out)
    json.loads((out / "report.json").read_text())
    # converged or honest: ok exactly when no sub-step was left unconverged, and then every step converged
    assert written["ok"] is (not written["not_ok"])
    assert (not written["unconverged"]) == all(s["converged"] for s in written["steps"])
    for u in written["unconverged"]:
        assert u["phase"] and len(u["worst_vertex_mm"]) == 3 and u["residual_relative"] > inp.newton_rtol

    OUTCOMES[case] = {"outcome": "completed", "time_s": elapsed, "penetration_mm": pen_own,
                      "penetration_over_h0": pen_own / h0, "area_stretch_max": st["max"],
                      "attached_fraction": data["sheet"]["attached_fraction"],
                      "coverage": data["error"].get("mold_coverage_above_2mm"),
                      "warnings": data["warnings"], "steps": len(data["steps"]), "ok": written["ok"],
                      "unconverged": len(written["unconverged"]),
                      "substeps": data["solver"]["substeps_total"]}
    print(f"{case}: completed in {elapsed:.1f} s: {OUTCOMES[case]}")
    assert pen_rep <= 0.1 * h0 and pen_own <= 0.1 * h0 + facet, \
        f"{case}: a vertex penetrates the mold by {pen_rep:.4f} mm (own {pen_own:.4f}) > 0.1 h0 = {0.1 * h0} mm"
    # the area stretch is the formed over the rest area, recomputed here per triangle
    f = res.sheet.faces
    x0 = np.c_[res.sheet.rest_xy, np.zeros(len(res.sheet.rest_xy))]

    def areas(x):
        return 0.5 * np.linalg.norm(np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]), axis=1)

    tri_stretch = areas(res.x_formed) / areas(x0)
    assert np.all(np.isfinite(tri_stretch))
    assert tri_stretch.min() - 1e-9 <= st["min"] <= st["max"] <= tri_stretch.max() + 1e-9
    if case == "deep_bowl":
        OUTCOMES[case]["triangle_stretch_max"] = float(tri_stretch.max())
        floor = res.attached & (np.linalg.norm(res.x_formed[:, :2], axis=1) < 12.0) & (res.x_formed[:, 2] < 8.0)
        OUTCOMES[case]["floor_vertices_attached"] = int(floor.sum())
        print(f"deep bowl: max triangle stretch {tri_stretch.max():.2f}, attached on the cavity floor: "
              f"{int(floor.sum())}")
        if floor.any():
            # the sheet cannot reach the cavity floor without stretching far
            assert tri_stretch.max() > 3.0
