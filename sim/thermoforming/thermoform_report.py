"""The report of a thermoforming run (thesis ch. 4): which operators ran and
why, the mold's loading remarks, the solver's and the sheet's figures, and the
warnings.

Only turns results into report entries and prose: the forming
(sim/thermoforming/pipeline.py) hands over its run, sheet fields and pattern;
nothing here simulates. Units as in the report: mm, Pa, s.
"""
from __future__ import annotations

import numpy as np

from fabsim.sim.report import Report
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.sheet_forming import SheetMaterial
from fabsim.sim.thermoforming.webs import WEB_GAP_OVER_H0


def stats(a: np.ndarray) -> dict:
    """min, mean, max of a."""
    a = np.asarray(a, dtype=np.float64)
    return {"min": float(a.min()), "mean": float(a.mean()), "max": float(a.max())}


def record_mold(rep: Report, mold) -> None:
    """The loaded mold's size and its loading remarks: those that are warnings (a
    blank pattern ahead, UVs ignored) as warnings, all of them under mesh.mold_notes."""
    rep.update("mesh", {"mold_vertices": len(mold.vertices), "mold_faces": len(mold.faces),
                        "mold_capped_base_loops": int(mold.open_base_loops),
                        "mold_base_cut_mm": mold.base_cut_mm,
                        "mold_extent_mm": (mold.vertices.max(0) - mold.vertices.min(0)),
                        "mold_notes": list(mold.notes),
                        # a big scan is simplified for the physics (sim/physics_mesh.py): how far, and why
                        "triangles_in": int(mold.triangles_in), "triangles_physics": len(mold.faces),
                        "triangles_reason": mold.physics_reason})
    if mold.genus != 0:
        rep.warn(f"mold genus is {mold.genus}: the thesis' method assumes genus 0 (§4.7); the sheet "
                 "cannot pass through handles")
    for w in mold.warnings:
        rep.warn(f"mold: {w}")


def record_sheet_mesh(rep: Report, q: dict) -> None:
    """The sheet's triangulation (sheet_mesh.mesh_quality's figures)."""
    rep.update("mesh", {"sheet_vertices": q["n_vertices"], "sheet_faces": q["n_faces"],
                        "sheet_min_angle_deg": q["min_angle_deg"], "sheet_max_area_mm2": q["max_area_mm2"]})


def record_air(rep: Report, air) -> None:
    """The vented-vacuum outcome's sections, operators and warnings (sim/thermoforming/vented_vacuum.py)."""
    for k, v in air.sections.items():
        rep.set(k, v)
    for name, used, why in air.operators:
        rep.operator(name, used, why)
    for w in air.warnings:
        rep.warn(w)


def record_forming(rep: Report, inputs: ThermoformInputs, run, newton_times: dict, free: np.ndarray,
                   stretch_v: np.ndarray, thick_v: np.ndarray) -> None:
    """`steps`, `solver`, `error` (Newton), `sheet` (stretch, thickness, attachment of
    the free vertices), and `unconverged` with a not-ok warning when any sub-step
    missed Newton's tolerance."""
    for k, v in run.timings.items():
        rep.data["timings_s"][k] = v
    rep.set("steps", [s.__dict__ for s in run.steps])
    newton_iters = [s.newton_iterations for s in run.steps]
    rep.update("solver", {
        "linear_solver": inputs.linear_solver, "steps": len(run.steps),
        "substeps_total": int(sum(s.substeps for s in run.steps)),
        "newton_iterations_total": int(sum(newton_iters)),
        "newton_iterations_max": int(max(newton_iters) if newton_iters else 0),
        "linear_iterations_total": int(sum(s.linear_iterations for s in run.steps)),
        # solves the iterative solver left unconverged, tried again with LDLᵀ, and those it brought home
        "direct_solver_retries": int(run.direct_solver_retries),
        "direct_solver_rescues": int(run.direct_solver_rescues),
        # line-search trials whose energy change was below the energy's round-off, judged by the residual
        "line_search_residual_judged": int(run.residual_judged_trials),
        **{k: round(v, 4) for k, v in newton_times.items()},
    })
    rel = [s.residual_relative for s in run.steps]
    rep.update("error", {
        "newton_residual_relative_max": float(max(rel)) if rel else 0.0,
        "newton_residual_n_max": float(max(s.residual_n for s in run.steps)) if run.steps else 0.0,
        "plastic_yield_residual_max": float(run.max_plastic_residual),
    })
    rep.update("sheet", {
        "area_stretch": stats(stretch_v[free]),
        "thickness_mm": stats(thick_v[free]),
        "attached_fraction": float(run.state.attached[free].mean()),
        "yielded_triangle_fraction": float(run.yielded_ever.mean()) if run.yielded_ever is not None else 0.0,
        "fold_triangles_max": int(run.max_fold_faces),
        "unconverged_substeps": len(run.unconverged),
    })
    rep.set("unconverged", run.unconverged[:50])
    if run.unconverged:
        worst = max(run.unconverged, key=lambda u: u["residual_relative"])
        rep.not_ok(
            f"{len(run.unconverged)} sub-step(s) did not reach Newton's tolerance even after continued Newton and increments down to 1/"
            f"{2 ** inputs.max_substep_depth} (first: {_where(run.unconverged[0])}; worst: relative residual "
            f"{worst['residual_relative']:.2g}, {_where(worst)}): the formed sheet there is not an equilibrium")
    if run.self_contact is not None:
        rep.update("self_contact", run.self_contact.as_dict())
    if run.max_fold_faces:
        held = ("the sheet's self-contact kept the layers apart" if run.self_contact is not None
                else "with self-contact off the layers may pass through each other")
        rep.warn(f"up to {run.max_fold_faces} sheet triangles folded over during the vacuum phase (hoop compression, "
                 f"e.g. at a concave foot); they carried no air pressure, as a layer inside a real fold does, and "
                 f"{held}; the final sheet may show a web there (web.png)")


def _where(u: dict) -> str:
    """One unconverged sub-step in words: step, phase, load and place."""
    at = f" near ({', '.join(f'{c:.1f}' for c in u['worst_vertex_mm'])}) mm" if u.get("worst_vertex_mm") else ""
    return (f"step {u['step']} ({u['phase']}, clamp z {u['clamp_z_mm']:.1f} mm, {u['pressure_pa']:.0f} Pa){at}, "
            f"{u['reason']}")


def record_pattern(rep: Report, pattern, inputs: ThermoformInputs) -> None:
    """The printed pattern's figures and the warnings of faded or multi-pass pixels."""
    rep.update("pattern", pattern.stats)
    rep.update("pattern", {"width_px": pattern.width, "height_px": pattern.height, "dpi": inputs.dpi,
                           "physical_size_mm": pattern.width * pattern.pixel_mm})
    if pattern.stats["ink_capped_pixel_fraction"] > 0:
        rep.warn(f"{100 * pattern.stats['ink_capped_pixel_fraction']:.1f} % of the coloured pixels would need "
                 f"more than {inputs.max_print_passes} print passes (area stretch above that): their colour "
                 "will look faded")
    if pattern.stats["needs_multiple_passes"]:
        rep.warn(f"{100 * pattern.stats['multi_pass_pixel_fraction']:.1f} % of the coloured pixels need more "
                 f"than one print pass ({pattern.stats['print_passes']} passes; files pattern_pass*.png)")


def record_operators(rep: Report, inp: ThermoformInputs, material: SheetMaterial, has_mold: bool,
                      has_colour: bool) -> None:
    """Each operator of the forming model (eq 4.1-4.10, §4.3) on or off, and why."""
    rep.operator("membrane_elastic", True, "eq 4.1-4.2: every sheet needs its in-plane stress")
    if material.plastic:
        rep.operator("plasticity", True, f"eq 4.4-4.7: yield stress {inp.yield_stress_pa} Pa is finite")
    else:
        rep.operator("plasticity", False, "yield stress is inf: the sheet stays elastic")
    p = inp.resolved_pressure_pa()
    rep.operator("air_pressure", p > 0, "eq 4.10: pressure difference "
                 + (f"{p} Pa" if p > 0 else "is 0: nothing pushes the sheet"))
    if inp.resolved_bending():
        rep.operator("bending", True, f"--bending: the sheet's own D = Y h^3/12(1-nu^2) = {material.bending_stiffness:.3g} "
                     "N mm on interior edges; keeps the yielded membrane from folding at the element scale "
                     "(core/sheet/bending_hinges.h)")
    else:
        rep.operator("bending", False, "neglected as in the thesis: Fig 4.5 shows pixel-level differences only")
    rep.operator("gravity", False, "neglected as in the thesis §4.3.1.3: a 1 mm sheet is light against its "
                 "internal stress")
    if not has_mold:
        rep.operator("self_contact", False, "free inflation: a bubble pushed by the pressure cannot touch itself")
        for name in ("mold_contact", "friction", "loading_phase", "vacuum_attachment", "print_pattern"):
            rep.operator(name, False, "free inflation: no mold in the scene")
    else:
        rep.operator("mold_contact", True, f"eq 4.8: SDF repulsion against the mold ({inp.sdf_voxel_mm} mm voxels, "
                     f"{inp.sdf_interpolation}" + (": C1, a contact force without jumps for Newton" if
                                                   inp.sdf_interpolation == "tricubic" else ": the thesis'") +
                     ") and the bed (analytic plane)")
        if inp.stick_on_contact:
            rep.operator("friction", False, "--stick-on-contact: vertices stick at first contact, nothing slides")
        elif inp.friction <= 0:
            rep.operator("friction", False, "friction coefficient is 0")
        else:
            rep.operator("friction", True, f"eq 4.9: mu = {inp.friction} during the loading phase")
        rep.operator("loading_phase", True, "the clamp descends onto the mold (§4.3.2)")
        rep.operator("vacuum_attachment", True, "vertices reaching d = h0/2 stick for good (§4.3.1.3)")
        if inp.self_contact:
            rep.operator("self_contact", True, "a mold can fold the sheet onto itself (between legs, under a "
                         "belly, at a concave foot): a barrier keeps the layers apart as a web (not in the thesis, "
                         "§4.7; core/sheet/sheet_self_contact.h)")
        else:
            rep.operator("self_contact", False, "--no-self-contact: folded layers may pass through each other "
                         "(thesis §4.7)")
        if has_colour:
            rep.operator("print_pattern", True, "§4.3.3: the mold has a texture or colours")
            rep.operator("colour_correction", True, "§4.3.3: CMYK scaled by the area ratio A'/A")
        else:
            rep.operator("print_pattern", False, "the mold has no texture, vertex colours or projection: "
                         "nothing to print")
            rep.operator("colour_correction", False, "no pattern to correct")
    if not has_mold:
        rep.operator("air_pocket_tracking", False, "free inflation: no mold, nothing can trap air")


def record_maps(rep: Report, undercut, web, thickness_mm: float) -> None:
    """`undercut` (sim/thermoforming/undercut.py's UndercutMap of the placed mold, None
    without a mold) and `web` (webs.py's WebMap of the formed sheet), and a warning
    when the formed sheet touches itself."""
    if undercut is not None:
        rep.set("undercut", {"area_mm2": undercut.area_mm2, "percent_of_surface": 100.0 * undercut.fraction,
                             "mold_surface_above_bed_mm2": undercut.surface_mm2})
    rep.set("web", {"area_mm2": web.area_mm2, "height_max_mm": web.height_max_mm,
                    "highest_at_mm": None if web.highest_at_mm is None else [float(c) for c in web.highest_at_mm],
                    "triangles": int(web.face_web.sum()), "gap_mm": WEB_GAP_OVER_H0 * thickness_mm,
                    "touching_on_mold_area_mm2": web.on_mold_area_mm2,
                    "count": int(web.face_region.max()) + 1 if web.face_region is not None and web.face_region.size else 0,
                    "largest": web.regions})
    if web.area_mm2 > 0:
        at = ", ".join(f"{c:.0f}" for c in web.highest_at_mm)
        rep.warn(f"the formed sheet touches itself (a web) over {web.area_mm2:.0f} mm² of sheet, up to "
                 f"{web.height_max_mm:.1f} mm above the bed at ({at}) mm: see web.png")
