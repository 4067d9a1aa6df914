"""The bundled models as a user brings them (issue 16): Spot, Bob, the cat and
the Earth sphere, each scaled to 60 mm and stood upright from its file's y-up,
formed on a coarse sheet (8 mm²) at otherwise default settings. Each must
finish with every step converged and an honest report (ok only when nothing
was left unconverged), its sheet inside the forming chamber, and a formed
sheet that MeshLab finds free of self-intersections.
"""
from __future__ import annotations

import numpy as np
import pymeshlab
import pytest

from fabsim.sim.bench.thermoforming import REAL_MOLDS, real_mold_inputs
from fabsim.sim.thermoforming.inputs import CLAMP_START_ABOVE_MOLD_MM
from fabsim.sim.thermoforming.pipeline import thermoform

COARSE_MM2 = 8.0
SWEEP: dict[str, dict] = {}


def self_intersecting_faces(vertices: np.ndarray, faces: np.ndarray) -> int:
    """MeshLab's count of triangles that intersect another (not their neighbours)."""
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int32)))
    ms.compute_selection_by_self_intersections_per_face()
    return int(ms.current_mesh().selected_face_number())


def test_meshlab_sees_a_sheet_passing_through_itself():
    # two flat squares crossing at right angles: every triangle of each cuts the other
    a = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    b = np.array([[0, -1, -1], [0, 1, -1], [0, 1, 1], [0, -1, 1]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    assert self_intersecting_faces(np.r_[a, b], np.r_[f, f + 4]) == 4
    assert self_intersecting_faces(np.r_[a, b + [3.0, 0, 0]], np.r_[f, f + 4]) == 0


@pytest.mark.slow
@pytest.mark.parametrize("model", list(REAL_MOLDS))
def test_a_bundled_model_forms_converged_inside_the_chamber_without_self_intersection(model):
    inp = real_mold_inputs(model, max_area_mm2=COARSE_MM2, preview=False)
    res = thermoform(inp)
    data = res.report.finish(ok=True)
    x = res.x_formed
    unconverged = data["unconverged"]
    crossings = self_intersecting_faces(x, res.sheet.faces)
    SWEEP[model] = {"time_s": data["timings_s"]["total"], "steps": data["solver"]["steps"],
                    "retried": data["solver"]["substeps_total"] - data["solver"]["steps"],
                    "unconverged": len(unconverged), "self_intersecting_faces": crossings,
                    "ok": data["ok"], "warnings": len(data["warnings"])}
    print(f"{model}: {SWEEP[model]}")
    # converged or honest: here, converged, and the report says ok exactly then
    assert not unconverged, f"{model}: unconverged sub-steps {unconverged[:3]}"
    assert all(s["converged"] for s in data["steps"])
    assert data["ok"] is True and data["not_ok"] == []
    # inside the chamber: between the bed and the clamp's start height, inside the frame
    z_top = float(res.mold.vertices[:, 2].max())
    half = 0.5 * inp.work_area_mm
    assert x[:, 2].min() >= -0.1 * inp.thickness_mm
    assert x[:, 2].max() <= z_top + CLAMP_START_ABOVE_MOLD_MM
    assert np.abs(x[:, :2]).max() <= half + 1e-9
    # and the sheet does not pass through itself
    assert crossings == 0, f"{model}: {crossings} self-intersecting sheet triangles"
