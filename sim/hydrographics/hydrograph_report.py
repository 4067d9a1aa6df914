"""The report of a single-immersion run (thesis ch. 3): which operators ran and
why, the result sections of report.json, and the warnings.

Only turns results into report entries and prose: the simulation
(sim/hydrographics/pipeline.py) hands over its passes and their summaries;
nothing here simulates. Units as in the report: mm, s, degrees.
"""
from __future__ import annotations

import math

import numpy as np

from fabsim.sim import model_io
from fabsim.sim.hydrographics.pixel_map import FLOATING, LANDED
from fabsim.sim.report import Report


def record_setup_operators(rep: Report, pixel_map: str, track_spacing_mm: float) -> None:
    """The operators every run uses: eq 3.1 on Γs, remeshing, the pixel map."""
    rep.operator("boundary_velocity", True, "eq 3.1 on Γs, u = 0 on the taped frame Γv")
    rep.operator("remesh_per_step", True, "§3.3.5.1: Ω re-triangulated every step with Triangle")
    rep.operator("pixel_map", True, "§3.3.6: " + ("one particle per printer pixel" if pixel_map == "particles"
                 else f"a tracked lattice ({track_spacing_mm:g} mm) interpolated to the pixels, one particle "
                      "per pixel where the lattice triangle is torn or only partly landed"))


def record_model_warnings(rep: Report, mold) -> None:
    """A blank pattern ahead, and every remark of the model's loading."""
    if mold.colour_source == "none":
        rep.warn("the model has no texture or colours: the pattern will be blank")
    for note in mold.notes:
        rep.warn(f"model: {note}")
    if mold.open_base_loops:
        area = float(model_io.face_areas(mold.vertices, mold.faces[mold.capped_faces]).sum())
        rep.warn(f"model: its open base ({mold.open_base_loops} loop(s), capped over {area:.0f} mm²) is not part of "
                 "the model's surface: it is not dipped for (no pattern is made for it, and it is left out of the "
                 "coverage)")


def auto_reason(rate: float, need_viscous: bool, limit: float, forced: bool) -> str:
    """Why --film-model auto chose what it chose (§3.3.5.2's rule)."""
    reason = (f"Stokes pass: largest local stretch rate {rate:.3f} "
              f"{'>' if need_viscous else '<='} {limit:g} (thesis §3.3.5.2)")
    if forced and not need_viscous:
        reason += "; --all-operators: the viscous sheet runs anyway"
    return reason


# why --film-model auto decides per dip, not per depth step
AUTO_SWITCH_RULE = ("per dip: the viscous sheet carries its state (velocity, rest position, thickness h = h0·A0/A) "
                    "from the film's first touch and the Stokes solve has none to hand over, so the model cannot "
                    "change mid-dip; auto runs Stokes first and, if its largest local stretch rate anywhere exceeds "
                    "the limit, the viscous sheet for the whole dip")


def film_parts(inp, passes: list, crossing: dict | None, depth_mm: float) -> list:
    """The dip's parts (depth ranges below the object's lowest point) and the film
    model that made the map in each, split where the Stokes pass first stretched
    beyond the limit (`crossing`, immersion.stretch_limit_depth; None without a
    Stokes pass), each with whether it stayed within its model's validity and why."""
    used, limit = passes[-1].model, inp.stokes_stretch_limit
    if crossing is None:
        return [{"depth_mm": [0.0, depth_mm], "model": used, "stokes_stretch_rate_max": None,
                 "within_validity": True, "why": "--film-model viscous without the ink pass (blank pattern or --no-ink-thickness): no "
                        "Stokes pass"}]
    first = crossing["first_depth_mm"]
    spans = [(0.0, depth_mm, crossing["rate_max_before"], False)] if first is None else \
        [(0.0, first, crossing["rate_max_before"], False), (first, depth_mm, crossing["rate_max_after"], True)]
    parts = []
    for lo, hi, rate, beyond in spans:
        if hi <= lo:
            continue
        if used == "stokes":
            why = (f"Stokes stretches at rate up to {rate:.3f} {'>' if beyond else '<='} {limit:g} here"
                   + (": beyond the rate up to which the thesis trusts the Stokes model (§3.3.5.2)" if beyond
                      else ": within the Stokes model's validity (§3.3.5.2)"))
        elif beyond:
            why = f"the Stokes pass stretched at rate up to {rate:.3f} > {limit:g} here (§3.3.5.2): the viscous sheet"
        elif inp.film_model == "viscous":
            why = "--film-model viscous"
        else:
            why = (f"Stokes stayed within {limit:g} here (rate up to {rate:.3f}), but "
                   + ("--all-operators runs the viscous sheet anyway" if first is None else
                      "the viscous sheet ran the whole dip: it carries its state from the film's first touch and "
                      "cannot take over mid-dip"))
        parts.append({"depth_mm": [lo, hi], "model": used, "stokes_stretch_rate_max": rate,
                      "within_validity": not (beyond and used == "stokes"), "why": why})
    return parts


def record_film_operators(rep: Report, inp, passes: list, reason: str, ink: dict | None, blank: bool,
                          ink_blank: bool) -> None:
    """The film model's operators: Stokes, the viscous sheet, its thickness, vertex
    reuse and the ink pass, each with why it ran or was left out."""
    used = passes[-1].model
    rep.operator("stokes_film", any(p.model == "stokes" for p in passes),
                 "eq 3.2: each velocity component solves Laplace (P1 FEM, LDLᵀ)"
                 + (" — pass 1, to estimate the pattern and its ink thickness"
                    + (" and to measure the stretch rate auto decides on" if inp.film_model == "auto" else "")
                    if used == "viscous" else "")
                 if any(p.model == "stokes" for p in passes) else "--film-model viscous without ink pass: the "
                 "viscous sheet alone")
    if used == "viscous":
        rep.operator("viscous_sheet", True, "eq 3.3-3.5: membrane energy with Green strain (Batty et al.), one "
                     "implicit Euler step per time step (Newton), Stokes-Rayleigh rest state = previous step"
                     + (f" — auto: {reason}" if inp.film_model == "auto" else ""))
        rep.operator("thickness_update", True, "§3.3.4: h = h0·A0/A per triangle from the tracked rest position")
        rep.operator("vertex_reuse", True, "§3.3.5.1: the previous step's film vertices seed the new "
                     "triangulation; other vertices get the state interpolated (barycentric)")
    else:
        rep.operator("viscous_sheet", False, f"stretch stays small: {reason}" if inp.film_model == "auto"
                     else "--film-model stokes")
        rep.operator("thickness_update", False, "the Stokes model has no thickness term (§3.3.2)")
        rep.operator("vertex_reuse", False, "the Stokes solve carries no state between steps: nothing to "
                     "interpolate, so previous vertices need not be kept")
    if ink is not None:
        rep.operator("ink_thickness", True, f"§3.3.4 second pass: h0 = {inp.thickness_mm:g} + 0.05·t mm from the "
                     f"Stokes pattern's CMYK (Δh up to {ink['delta_h_max_mm']:.3f} mm)"
                     + (" — forced by --all-operators on a blank pattern" if ink["blank"] else ""))
    elif used != "viscous":
        rep.operator("ink_thickness", False, "ink thickness feeds only the viscous sheet (the Stokes model has no "
                     "thickness term)")
    elif blank or ink_blank:
        rep.operator("ink_thickness", False, "the pattern is blank (no texture or colours): no ink, uniform film")
    else:
        rep.operator("ink_thickness", False, "switched off (--no-ink-thickness): uniform film")


def _stretch_section(res) -> dict | None:
    """σ1 and A'/A of the last pass on its tracking grid (None: nothing landed)."""
    if not np.isfinite(res.stretch).any():
        return None
    return {"max": float(np.nanmax(res.stretch)), "mean": float(np.nanmean(res.stretch)),
            "p99": float(np.nanpercentile(res.stretch, 99)),
            "max_rate": float(np.nanmax(res.stretch)) - 1.0,
            "area_ratio_max": float(np.nanmax(res.area_ratio)),
            "area_ratio_mean": float(np.nanmean(res.area_ratio)),
            "definition": "largest singular value σ1 of the film->surface Jacobian of φ (eq 3.6) on the "
                          "tracking grid's triangles (torn ones at seams left out); stretch rate = σ1 - 1"}


def _error_section(inp, res, used: str) -> dict:
    """The run's own error figures: solver residuals, landing gaps, the viscous Newton."""
    summ = res.summ
    err = {"solver_relative_residual_max": summ["max_residual"],
           "landing_projection_gap_max_mm": res.map_info["landing_gap_mm"],
           "particles_lost": res.map_info["lost"],
           "time_discretisation": f"explicit Euler particles, depth step {inp.depth_step_mm:g} mm "
                                  "(first order: halve it to estimate)",
           "contour_edge_mm": inp.contour_edge_mm}
    if used == "stokes":
        err["laplace_relative_residual_max"] = summ["max_residual"]
    else:
        err["newton_iterations_total"] = summ["newton_iterations"]
        err["newton_steps_not_converged"] = summ["newton_not_converged"]
        err["steps_with_inverted_triangles"] = summ["inverted_steps"]
        err["boundary_move_per_step_max_mm"] = summ["boundary_move_max_mm"]
    return err


def record_film_sections(rep: Report, inp, mold, frame, grid, slicer, passes: list, reason: str, rate1: float,
                         ink: dict | None, crossing: dict | None) -> None:
    """`mesh`, `steps`, `film_model`, `ink`, `film`, `dip`: the scene and how the film was simulated."""
    res = passes[-1]
    tri = res.summ["tri_counts"]
    rep.set("mesh", {"model_vertices": len(mold.vertices), "model_faces": len(mold.faces),
                     "triangles_in": int(mold.triangles_in), "triangles_physics": len(mold.faces),
                     "triangles_reason": mold.physics_reason,
                     "film_triangles": {"min": int(min(tri)), "mean": float(np.mean(tri)), "max": int(max(tri))},
                     "pixels": {"rows": grid.rows, "cols": grid.cols, "pixel_mm": grid.px,
                                "count": grid.rows * grid.cols}})
    rep.set("steps", res.steps)
    rep.set("film_model", {"requested": inp.film_model, "used": res.model, "reason": reason,
                           "stokes_stretch_rate_max": rate1 if passes[0].model == "stokes" else None,
                           "passes": [p.model for p in passes],
                           "parts": film_parts(inp, passes, crossing, slicer.zmax - slicer.zmin),
                           "stokes_stretch_limit": inp.stokes_stretch_limit,
                           "rule": f"auto: Stokes while the local stretch rate stays <= {inp.stokes_stretch_limit:g}, "
                                   f"else the viscous sheet; {AUTO_SWITCH_RULE}"})
    if ink is not None:
        rep.set("ink", ink)
    rep.set("film", {"frame": frame.describe(), "area_mm2": frame.area_mm2,
                     "youngs_modulus_mpa": inp.youngs_modulus_mpa, "poisson": inp.poisson,
                     "density_kg_m3": inp.density_kg_m3, "thickness_mm": inp.thickness_mm,
                     "thickness_min_mm": res.summ["thickness_min_mm"]})
    rep.set("dip", {"speed_mm_s": inp.dip_speed_mm_s, "depth_mm": slicer.zmax - slicer.zmin,
                    "time_s": (slicer.zmax - slicer.zmin) / inp.dip_speed_mm_s, "depth_step_mm": inp.depth_step_mm,
                    "dt_s": inp.depth_step_mm / inp.dip_speed_mm_s, "steps": len(res.steps)})


def record_pattern_sections(rep: Report, inp, mold, frame, grid, res, has: np.ndarray,
                            sim_time: float) -> dict | None:
    """`pixel_map`, `particles`, `stretch`, `coverage`, `theta`, `error` and the
    loop's time: what the last pass `res` mapped. Returns the `stretch` section."""
    st, summ = res.status, res.summ
    landed = st == LANDED
    floating = int(np.count_nonzero(st == FLOATING))
    outside = int(np.count_nonzero(~frame.contains(grid.centres()))) if frame.kind == "circle" else 0
    n_film = grid.rows * grid.cols - outside
    area_f = model_io.face_areas(mold.vertices, mold.faces)
    surf_area = float(np.sum(area_f[~mold.capped_faces]))
    rep.set("pixel_map", res.map_info)
    rep.set("particles", {"landed": int(landed.sum()), "never_landed": floating, "lost": res.map_info["lost"],
                          "landed_fraction_of_film": float(landed.sum() / max(n_film, 1)),
                          "coloured": int(has.sum())})
    stretch_stats = _stretch_section(res)
    rep.set("stretch", stretch_stats)
    faces_hit = np.unique(res.face[landed])
    faces_hit = faces_hit[~mold.capped_faces[faces_hit]]  # (a capped base is no surface to cover)
    rep.set("coverage", {"surface_area_mm2": surf_area,
                         "fraction": float(area_f[faces_hit].sum() / max(surf_area, 1e-300)) if len(faces_hit) else 0.0,
                         "definition": "area fraction of the model's faces that film pixels landed on"})
    rep.set("theta", {"max_deg": math.degrees(summ["theta_max_seen"]), "bound_deg": inp.theta_max_deg,
                      "bounded_fraction_of_boundary_points": summ["bounded_pts"] / max(summ["total_pts"], 1),
                      "first_bounded_depth_mm": summ["first_bound"]})
    rep.set("error", _error_section(inp, res, res.model))
    rep.update("timings_s", {"simulation_loop": sim_time})
    return stretch_stats


def record_warnings(rep: Report, inp, res, stretch_stats: dict | None, crossing: dict | None) -> None:
    """What the user should know about the last pass `res`: bounded θ, a flat top,
    lost particles, a Stokes map beyond its limit (not ok: outside the model's
    validity; `crossing` says from which depth), a strained viscous sheet, inputs far
    from the thesis'."""
    summ, used = res.summ, res.model
    if summ["first_bound"] is not None:
        b, tot = summ["bounded_pts"], summ["total_pts"]
        rep.warn(f"eq 3.1's θ exceeded {inp.theta_max_deg:g}° on {b} of {tot} boundary points "
                 f"({100 * b / max(tot, 1):.1f} %), first at depth {summ['first_bound']:.1f} mm: the "
                 "boundary speed was bounded there (thesis §3.6.1.3: expect larger errors where it happens)")
    if summ["last_area"] > 4.0 * inp.contour_edge_mm ** 2:
        rep.warn(f"the last cross-section before the object went under still covered {summ['last_area']:.0f} mm² "
                 "(a flat top): the film closing over it is not simulated, that part stays uncovered")
    if res.map_info["lost"]:
        rep.warn(f"{res.map_info['lost']} particles left the film mesh away from the object and were dropped")
    limit = inp.stokes_stretch_limit
    if stretch_stats and used == "stokes" and stretch_stats["max_rate"] > limit:
        where = (f" from depth {crossing['first_depth_mm']:.1f} mm of the dip on"
                 if crossing and crossing["first_depth_mm"] is not None else "")
        rep.not_ok(f"--film-model stokes: the film stretches at rate up to {stretch_stats['max_rate']:.2f} (σ1 = "
                   f"{stretch_stats['max']:.2f}){where}, beyond the rate {limit:g} up to which the thesis trusts the "
                   "Stokes model (§3.3.5.2); --film-model auto (the default) runs the viscous sheet there")
    if summ["inverted_steps"] and summ["boundary_move_max_mm"] > inp.contour_edge_mm:
        rep.warn(f"the contact line pulled the viscous film by up to {summ['boundary_move_max_mm']:.2f} mm in one "
                 f"step, more than the {inp.contour_edge_mm:g} mm film triangles next to it: triangles inverted in "
                 f"{summ['inverted_steps']} steps; a smaller --depth-step keeps the viscous sheet well resolved")
    if summ["newton_not_converged"]:
        rep.not_ok(f"the viscous step's Newton solve stopped short of its tolerance in {summ['newton_not_converged']} "
                   f"steps (largest relative residual {summ['max_residual']:.1e}; see error.newton_*): the film's "
                   "motion there is not the model's solution")
    if summ["thickness_min_mm"] is not None and summ["thickness_min_mm"] < 0.1 * inp.thickness_mm:
        rep.warn(f"the film thinned to {summ['thickness_min_mm']:.2g} mm (< 10 % of {inp.thickness_mm:g} mm): "
                 "it would likely tear there")
    if not (res.status == LANDED).any():
        rep.warn("no particle landed on the object")
    if not 1.0 <= inp.dip_speed_mm_s <= 10.0:
        rep.warn(f"dip speed {inp.dip_speed_mm_s:g} mm/s is outside 1-10 mm/s (the thesis dips at 5 mm/s, its motor "
                 "reaches 10): the Stokes map does not depend on the speed, and the viscous sheet's viscosity is "
                 "fitted at 5 mm/s; the activated film's ageing over a slow dip is not modelled")
    if inp.thickness_mm < 0.2 or inp.thickness_mm > 2.0:
        rep.warn(f"film thickness {inp.thickness_mm:g} mm is far from the thesis' 0.5 mm PVA film; Y = "
                 f"{inp.youngs_modulus_mpa:g} MPa was fitted for that film")
