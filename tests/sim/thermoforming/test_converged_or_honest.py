"""Converged or honest (issue 16): every quasi-static step reaches Newton's
tolerance, or the run says which did not (report `ok` false, `not_ok`, the
step, its load and the place); a sheet that leaves the forming chamber or
stretches past what any sheet survives stops the run; the chamber's side walls
under the clamp frame hold the sheet like the bed does (same penalty, eq 4.8).
"""
from __future__ import annotations

import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.errors import SolverError
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.pipeline import thermoform
from fabsim.sim.thermoforming.sheet_forming import (
    MAX_EDGE_STRETCH,
    PA_TO_MPA,
    FormingSettings,
    SheetFormer,
    SheetMaterial,
)
from fabsim.sim.thermoforming.sheet_mesh import mesh_sheet
from tests import molds
from tests.sheet_grids import flat_grid


@pytest.fixture(scope="module")
def hemisphere_run(tmp_path_factory):
    path = molds.hemisphere(tmp_path_factory.mktemp("mold") / "hemisphere.stl", radius=25.0)
    return thermoform(ThermoformInputs(mold_path=str(path), max_area_mm2=8.0, preview=False))


def test_every_step_of_a_hemisphere_converges_and_the_report_is_ok(hemisphere_run):
    data = hemisphere_run.report.finish(ok=True)
    steps = data["steps"]
    assert steps and all(s["converged"] for s in steps)
    rtol = ThermoformInputs().newton_rtol
    assert max(s["residual_relative"] for s in steps) <= 1e3 * rtol  # round-off stops count as converged
    assert data["unconverged"] == [] and data["not_ok"] == [] and data["ok"] is True


def test_a_run_that_cannot_converge_says_where_and_is_not_ok(tmp_path):
    # two Newton iterations per solve, no splitting: the vacuum steps cannot converge
    path = molds.hemisphere(tmp_path / "hemisphere.stl", radius=25.0)
    res = thermoform(ThermoformInputs(mold_path=str(path), max_area_mm2=8.0, preview=False,
                                      newton_max_iterations=2, max_substep_depth=0))
    data = res.report.finish(ok=True)
    assert data["ok"] is False and data["not_ok"]
    assert data["not_ok"][0] in data["warnings"]
    bad = [s for s in data["steps"] if not s["converged"]]
    assert bad and len(data["unconverged"]) >= 1
    u = data["unconverged"][0]
    assert u["residual_relative"] > ThermoformInputs().newton_rtol
    assert len(u["worst_vertex_mm"]) == 3 and u["phase"] in ("loading", "vacuum", "hold")
    msg = data["not_ok"][0]
    assert f"step {u['step']}" in msg and "Pa" in msg and "near (" in msg
    # every solve block-Jacobi CG left unconverged was tried again with the exact factorisation
    solver = data["solver"]
    assert solver["direct_solver_retries"] >= len(data["unconverged"])
    assert 0 <= solver["direct_solver_rescues"] <= solver["direct_solver_retries"]


@pytest.mark.parametrize("continuations, converged", [(9, True), (0, False)])
def test_newton_goes_on_from_its_last_iterate_while_the_residual_falls(continuations, converged):
    # a free bubble (Hencky) at 2 kPa from the inflation guess: 3 iterations are
    # one short of the tolerance; a continued round reaches it, none leaves it short
    sheet = mesh_sheet("square", 40.0, 8.0, 30.0)
    settings = FormingSettings(newton_max_iterations=3, newton_continuations=continuations, linear_solver="ldlt")
    former = SheetFormer(sheet, SheetMaterial(1.0, 0.5, 1.0, 220.0, 1000.0), settings, None)
    start = former.initial_state(0.0)
    guess = former._inflation_guess(start.x, 2000.0)
    x, info = former._converged_solve(guess, former.boundary, start.Fp, 2000.0 * PA_TO_MPA, False, None, None)
    assert info["converged"] is converged
    assert info["iterations"] == (4 if converged else 3)
    assert info["grad_norm"] < info["grad_norm_initial"] * (1e-6 if converged else 1e-3)
    assert np.all(np.isfinite(x))


def _flat_former(sdf=None) -> SheetFormer:
    sheet = mesh_sheet("square", 40.0, 8.0, 30.0)
    return SheetFormer(sheet, SheetMaterial(1.0, 0.5, 1.0, 220.0, 1000.0), FormingSettings(), sdf)


def test_the_divergence_guard_stops_a_vertex_out_of_the_chamber_and_an_overstretched_edge():
    former = _flat_former(sdf=None)
    state = former.initial_state(10.0)
    former.ceiling_z = 10.0  # form() sets it to the clamp's start height over a mold
    inner = np.nonzero(~former.boundary)[0]
    former.divergence_guard(state, "vacuum", 10.0, 500.0)  # the flat sheet at the clamp: fine
    high = state.copy()
    high.x[inner[0], 2] = 10.0 + 5.0 * former.edge_mm
    with pytest.raises(SolverError, match=r"step 0 .*500 Pa.*left the forming chamber"):
        former.divergence_guard(high, "vacuum", 10.0, 500.0)
    out = state.copy()
    out.x[inner[0], 0] = former.frame_half + 5.0 * former.edge_mm
    with pytest.raises(SolverError, match="left the forming chamber"):
        former.divergence_guard(out, "vacuum", 10.0, 500.0)
    # an inner edge pulled straight down (no bed without a mold): inside the chamber, but torn
    e = next(e for e in former.edges if not former.boundary[e].any())
    rest = former.rest_edge_mm[int(np.nonzero((former.edges == e).all(axis=1))[0][0])]
    long = state.copy()
    long.x[e[1], 2] -= 1.05 * MAX_EDGE_STRETCH * rest
    with pytest.raises(SolverError, match="times its rest length"):
        former.divergence_guard(long, "vacuum", 10.0, 500.0)
    ok = state.copy()
    ok.x[e[1], 2] -= 0.9 * MAX_EDGE_STRETCH * rest * 0.5  # stretched, but not torn
    former.divergence_guard(ok, "vacuum", 10.0, 500.0)


def _wall_energy(x_free: np.ndarray, frame_half: float, k_r: float = 0.5, offset: float = 0.5):
    """Π of a 3x3 grid whose only free vertex is the centre, with contact on
    (a far-away mold), the bed far below and the frame walls at +-frame_half."""
    x, faces, rim = flat_grid(3, 2.0)
    f1 = x[faces[:, 1], :2] - x[faces[:, 0], :2]
    f2 = x[faces[:, 2], :2] - x[faces[:, 0], :2]
    Dm = np.stack([f1, f2], axis=2)
    x = x.copy()
    x[~rim] = x_free
    B, area0 = np.ascontiguousarray(np.linalg.inv(Dm)), 0.5 * np.abs(np.linalg.det(Dm))
    s = _core.NewtonSettings()
    s.contact_stiffness, s.contact_offset = k_r, offset
    s.bed_contact, s.bed_z, s.frame_half = True, -100.0, frame_half
    sdf = np.full((3, 3, 3), 100.0)  # the mold's distance: far everywhere
    M = np.full(len(x), 0.7)
    e, g = _core.sheet_energy(
        np.ascontiguousarray(x), faces, B, area0, rim, 0.0, 0.3, M, sdf, np.array([-50.0, -50.0, -50.0]), 50.0,
        np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 4), np.int32), np.zeros(0), np.zeros(0), s,
        np.zeros((0, 3)))
    return e, np.asarray(g)[~rim][0], M[0] * k_r


@pytest.mark.parametrize("axis, sign", [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)])
def test_the_chamber_walls_push_a_vertex_back_inside_the_frame(axis, sign):
    # ks = 0: the membrane is switched off, the energy is the walls' penalty alone
    centre = np.zeros(3)
    e_in, g_in, _ = _wall_energy(centre, frame_half=10.0)
    assert e_in == 0.0 and np.all(g_in == 0.0)
    # the free vertex 0.3 mm past the wall's offset plane (frame_half - offset = 0.2 mm from the centre)
    e, g, kM = _wall_energy(centre, frame_half=0.2)  # pen = 0.5 - 0.2 in both axes at the centre
    pen = 0.5 - 0.2
    assert e == pytest.approx(2 * 0.5 * kM * pen ** 2, rel=1e-12)
    p = centre.copy()
    p[axis] = sign * 0.1
    e, g, kM = _wall_energy(p, frame_half=0.2)
    pen_axis, pen_other = 0.5 - (0.2 - 0.1), 0.5 - 0.2
    assert e == pytest.approx(0.5 * kM * (pen_axis ** 2 + pen_other ** 2), rel=1e-12)
    assert g[axis] == pytest.approx(sign * kM * pen_axis, rel=1e-12)  # the force -g points back inside
    assert g[2] == 0.0


def _bubble_solve(pressure_pa: float, residual_line_search: bool) -> dict:
    """A free bubble solved to a tolerance far below the energy's round-off."""
    sheet = mesh_sheet("square", 40.0, 8.0, 30.0)
    settings = FormingSettings(newton_rtol=1e-13, residual_line_search=residual_line_search,
                               linear_solver="ldlt", newton_max_iterations=80, newton_continuations=0)
    former = SheetFormer(sheet, SheetMaterial(1.0, 0.5, 1.0, 220.0, 1000.0), settings, None)
    former.newton_atol = 1e-14
    start = former.initial_state(0.0)
    guess = former._inflation_guess(start.x, pressure_pa)
    _, info = former._converged_solve(guess, former.boundary, start.Fp, pressure_pa * PA_TO_MPA, False, None, None)
    return info


def test_where_the_energy_no_longer_resolves_a_step_the_residual_judges_it():
    # at 80 kPa Newton's last steps change the energy (~ -876 N mm) by less than
    # its round-off: judged by the energy alone the line search stalls there; judged
    # by the residual, Newton goes on to the tolerance, orders of magnitude lower
    by_residual = _bubble_solve(80000.0, True)
    by_energy = _bubble_solve(80000.0, False)
    assert by_residual["reason"] == "residual below tolerance" and by_residual["line_search_residual_judged"] > 0
    assert by_residual["grad_norm"] <= 1e-13 * by_residual["grad_norm_initial"]
    assert by_energy["reason"] == "converged to round-off" and by_energy["line_search_residual_judged"] == 0
    assert by_energy["grad_norm"] > 1e3 * by_residual["grad_norm"]


def test_a_continued_round_solves_the_same_problem_as_the_first():
    # a free bubble with a patch of unloaded triangles (a fold, trapped air): on
    # the patch's rim the pressure force depends on the start its swept volumes
    # are measured from, so a round continued from its own start would solve a
    # new problem; continued from the step's start it picks up where it stopped
    sheet = mesh_sheet("square", 40.0, 8.0, 30.0)
    former = SheetFormer(sheet, SheetMaterial(1.0, 0.5, 1.0, 220.0, 1000.0),
                         FormingSettings(newton_max_iterations=3, linear_solver="ldlt"), None)
    start = former.initial_state(0.0)
    p = 2000.0 * PA_TO_MPA
    guess = former._inflation_guess(start.x, 2000.0)
    centres = sheet.rest_xy[sheet.faces].mean(axis=1)
    weight = (np.abs(centres[:, 0] - 5.0) > 4.0).astype(np.float64)  # a strip of triangles unloaded
    x1, first = former._newton(guess, former.boundary, start.Fp, p, False, None, weight)
    _, same = former._newton(x1, former.boundary, start.Fp, p, False, None, weight, start=guess)
    _, moved = former._newton(x1, former.boundary, start.Fp, p, False, None, weight)
    assert same["grad_norm_initial"] == pytest.approx(first["grad_norm"], rel=1e-9)
    assert moved["grad_norm_initial"] > 10.0 * first["grad_norm"]
