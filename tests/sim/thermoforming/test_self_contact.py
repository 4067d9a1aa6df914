"""Self-contact of the formed sheet (core/sheet/sheet_self_contact.h,
sim/thermoforming/self_contact.py), checked from outside with pymeshlab's
self-intersection test and the sheet's own pair distances:

- a sheet draped over a thin blade folds into a web at each end of the blade:
  the two layers touch (pairs within d̂) and stay apart (0 self-intersecting
  faces; without self-contact the same scene gives 55 at max area 8);
- Spot (60 mm, upright) on a coarse sheet (max area 8 mm²): 0 self-intersecting
  faces (152 without self-contact);
- the moves made outside Newton: a vertex whose move would cross another layer
  is held back, the others go; a predictor that would cross falls back;
- the scale: d̂ never reaches the rest sheet's smallest gap, and the free
  inflation leaves self-contact out.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pymeshlab
import pytest

from tests import molds
from fabsim import _core
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.pipeline import thermoform
from fabsim.sim.thermoforming.self_contact import safe_moves, safe_start, self_contact_scale
from fabsim.sim.thermoforming.sheet_mesh import mesh_sheet

SPOT = Path("/work/shared/data/models/spot/spot_triangulated.obj")
SPOT_SCALE = 34.92618060677254  # 60 mm largest extent


def self_intersecting_faces(x: np.ndarray, faces: np.ndarray) -> int:
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(x, float), np.asarray(faces, np.int32)))
    ms.compute_selection_by_self_intersections_per_face()
    return int(ms.current_mesh().selected_face_number())


def _check_intersection_free(res) -> dict:
    x, f = res.x_formed, np.ascontiguousarray(res.sheet.faces, np.int32)
    sc = res.report.data["self_contact"]
    assert self_intersecting_faces(x, f) == 0
    dmin, _ = _core.self_contact_min_distance(x, f, sc["dhat_mm"])
    assert dmin > 0.0
    return sc


def test_sheet_over_a_blade_folds_into_a_web_without_passing_itself(tmp_path):
    mold = molds.write_stl(molds.blade_solid(), tmp_path / "blade.stl")
    res = thermoform(ThermoformInputs(mold_path=str(mold), max_area_mm2=8.0, preview=False))
    sc = _check_intersection_free(res)
    assert sc["max_active_pairs"] > 50  # the web's layers really rest on each other
    assert 0.0 < sc["min_distance_mm"] < sc["dhat_mm"]
    assert "self_contact" in res.report.data["operators"]["used"]


@pytest.mark.skipif(not SPOT.exists(), reason="the shared test models are not on this machine")
def test_coarse_spot_forms_without_self_intersections():
    res = thermoform(ThermoformInputs(mold_path=str(SPOT), scale=SPOT_SCALE, rotate_deg=(90.0, 0.0, 0.0),
                                      max_area_mm2=8.0, preview=False))
    sc = _check_intersection_free(res)
    assert sc["max_active_pairs"] > 0


def test_dhat_stays_below_the_rest_gap_and_free_inflation_has_no_self_contact():
    sheet = mesh_sheet("square", 110.0, 2.0)
    x = np.zeros((len(sheet.rest_xy), 3))
    x[:, :2] = sheet.rest_xy
    faces = np.ascontiguousarray(sheet.faces, np.int32)
    areas = np.full(len(x), 2.0)
    s = self_contact_scale(sheet.rest_xy, faces, 1.0, 0.08, 1.0, areas)
    assert 0.0 < s.dhat_mm <= 1.0
    assert s.dhat_mm < s.rest_gap_mm
    e = _core.self_contact_barrier(x, faces, np.zeros(0, bool), s.dhat_mm, s.kappa_n_mm)
    assert e[0] == 0.0 and e[5] == 0  # nothing acts on the flat sheet at rest
    # the barrier holds the vacuum's push on a vertex at about half of d̂
    db = s.kappa_n_mm * (2 * (-0.5 * s.dhat_mm) * np.log(0.5) + 0.5 * s.dhat_mm)
    assert db == pytest.approx(1.19 * 0.08 * 2.0, rel=0.01)
    res = thermoform(ThermoformInputs(no_mold=True, max_area_mm2=8.0, pressure_steps=2, preview=False))
    assert "self_contact" in res.report.data["operators"]["left_out"]
    assert "self_contact" not in res.report.data


def _two_layers():
    """A lower triangle on z = 0 and, 0.6 mm above it, a small upright triangle
    whose lowest vertex (3) hangs over the lower one's interior."""
    x = np.array([[0, 0, 0], [6, 0, 0], [0, 6, 0], [2, 2, 0.6], [2, 2, 3.6], [3, 2, 3.6]], float)
    return x, np.array([[0, 1, 2], [3, 4, 5]], np.int32)


def test_moves_outside_newton_never_cross_a_layer():
    x, f = _two_layers()
    fixed = np.zeros(len(x), bool)
    moved = np.array([3, 4])
    targets = np.array([[2.0, 2.0, -0.4], [2.0, 2.5, 3.6]])  # 3 would pass through the lower triangle
    keep = safe_moves(x, moved, targets, f, fixed, 0.5)
    assert keep.tolist() == [False, True]
    # a predictor through the layer falls back to the other candidate
    through = x.copy()
    through[3, 2] = -0.4
    out, k = safe_start(x, [through, x], f, fixed, 0.5)
    assert k == 1 and np.array_equal(out, x)
    assert self_intersecting_faces(out, f) == 0 and self_intersecting_faces(through, f) > 0
