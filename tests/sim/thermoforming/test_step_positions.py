"""The opt-in per-step sheet positions (thermoform(..., keep_step_positions=True))
and the per-triangle air-pocket labels (ThermoformResult.air_face_labels) the
GUI's scrubber and air-pocket colour map use."""
import numpy as np
import pytest

from tests import molds
from fabsim.sim.thermoforming.pipeline import thermoform
from fabsim.sim.thermoforming.inputs import ThermoformInputs

COARSE = dict(max_area_mm2=16.0, pressure_steps=10, hold_steps=2, dpi=50, preview=False, threads=1)


@pytest.fixture(scope="module")
def dish_path(tmp_path_factory):
    return molds.dish(tmp_path_factory.mktemp("steps") / "dish.stl")


def test_step_positions_are_off_by_default_and_follow_the_steps_when_kept(dish_path):
    off = thermoform(ThermoformInputs(mold_path=str(dish_path), **COARSE))
    assert off.step_positions is None
    on = thermoform(ThermoformInputs(mold_path=str(dish_path), **COARSE), keep_step_positions=True)
    P = on.step_positions
    steps = on.report.data["steps"]
    assert P.dtype == np.float32 and P.shape == (len(steps), len(on.sheet.rest_xy), 3)
    # the last recorded shape is the formed sheet; the run itself is unchanged by recording
    assert np.abs(P[-1] - on.x_formed).max() < 1e-4
    assert np.array_equal(on.x_formed, off.x_formed)
    # each loading step's recorded clamp height: the rim sits at the step's clamp_z
    rim = on.sheet.boundary.astype(bool)
    for k, s in enumerate(steps):
        assert np.abs(P[k][rim, 2] - s["clamp_z_mm"]).max() < 1e-4, k
    # and what a step moved matches its log (max_move_mm between consecutive records; a vented
    # pass starts again from the end of loading)
    last_loading = max(k for k, s in enumerate(steps) if s["phase"] == "loading")
    assert any(s["phase"].startswith("vented") for s in steps)  # the dish gets a vent: passes are recorded too
    for k in range(1, len(steps)):
        first_of_pass = steps[k]["phase"].split()[0] != steps[k - 1]["phase"].split()[0] and \
            steps[k]["phase"].startswith("vented")
        move = float(np.abs(P[k].astype(float) - P[last_loading if first_of_pass else k - 1]).max())
        assert move == pytest.approx(steps[k]["max_move_mm"], abs=1e-3), k


def test_air_pocket_labels_per_triangle(dish_path):
    r = thermoform(ThermoformInputs(mold_path=str(dish_path), no_vents=True, **COARSE))
    L = r.air_face_labels
    m = len(r.sheet.faces)
    assert set(L) == {"pocket", "trapped"} and all(v.shape == (m,) and v.dtype == np.int32 for v in L.values())
    ap = r.report.data["air_pockets"]["first_pass"]
    kept = {n["id"] for n in ap["nodes"] if not n["pruned"]}
    assert set(np.unique(L["pocket"][L["pocket"] >= 0]).tolist()) <= kept and (L["pocket"] >= 0).any()
    # the air still trapped at the end lies over the cavity (r 12 mm at the dish's centre)
    tr = L["trapped"] >= 0
    assert ap["trapped_volume_at_end_mm3"] > 100 and tr.any()
    c = r.x_formed[r.sheet.faces[tr]].mean(axis=1)
    assert np.hypot(c[:, 0], c[:, 1]).max() < 12.0 + 5.0
    # a mold with nothing to trap: tracking left out, no labels
    dome = thermoform(ThermoformInputs(mold_path=str(molds.hemisphere(dish_path.parent / "hemi.stl")), **COARSE))
    assert dome.report.data["air_pockets"]["mode"] == "not_needed" and dome.air_face_labels == {}
