"""Computational thermoforming (thesis ch. 4): from a textured mold to the
pre-distorted pattern printed on the sheet.

One pipeline function, `thermoform(inputs, progress, cancel)`, called the same
way by the CLI, the GUI worker and the tests; `write_thermoform_outputs` puts
the results in a folder atomically; `run_thermoform` does both.

Free inflation (`no_mold`): the bubble test that characterises a sheet
material; no mold, no contact, a pressure ramp, the apex height recorded per
step, compared with Hencky's membrane solution when the sheet is a clamped
elastic circle.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from fabsim import _core

from fabsim.sim import model_io, pattern_image, ply_io, preview
from fabsim.sim.errors import InputError, SolverError
from fabsim.sim.thermoforming.mold_sdf import mold_bvh, mold_sdf_field
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.report import Report
from fabsim.sim.thermoforming.sheet_forming import FormingRun, FormingSettings, SheetFormer, SheetMaterial, N_M3_TO_N_MM3, face_values_to_vertices, triangle_areas
from fabsim.sim.thermoforming.sheet_mesh import SheetMesh, mesh_quality, mesh_sheet
from fabsim.sim.thermoforming.vented_vacuum import form_with_air
from fabsim.sim.thermoforming.pattern import PatternResult, compute_pattern
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.hencky import hencky_apex_deflection
from fabsim.sim.thermoforming.vents import vented_mold, vents_json, VentSizes

Progress = Callable[[float, str], None]


@dataclass
class ThermoformResult:
    inputs: ThermoformInputs
    report: Report
    sheet: SheetMesh
    x_formed: np.ndarray            # (n,3) mm
    attached: np.ndarray            # (n,) bool
    thickness_mm: np.ndarray        # (n,) per vertex, h0 A0/A (volume kept)
    area_stretch: np.ndarray        # (n,) per vertex A/A0
    mold: "model_io.MoldMesh | None"
    pattern: PatternResult | None
    run: FormingRun
    vents: list = field(default_factory=list)   # sim/vents.Vent, drilled into mold_vented.*
    # per sheet triangle (m,) int32 labels, -1 none: 'pocket' (first pass's air-pocket forest node),
    # 'trapped' (the final pass's pocket still holding air); {} when pocket tracking is left out
    air_face_labels: dict = field(default_factory=dict)
    # (k, n, 3) float32 mm: the sheet after each of the k steps of report['steps'], in their order;
    # only with thermoform(..., keep_step_positions=True) (the GUI's step scrubber), else None
    step_positions: np.ndarray | None = None


def _vertex_average(values_per_face: np.ndarray, faces: np.ndarray, weights: np.ndarray, n: int) -> np.ndarray:
    num = face_values_to_vertices(values_per_face * weights, faces, n)
    return num / np.maximum(face_values_to_vertices(weights, faces, n), 1e-300)


def _stats(a: np.ndarray) -> dict:
    a = np.asarray(a, dtype=np.float64)
    return {"min": float(a.min()), "mean": float(a.mean()), "max": float(a.max())}


def _record_operators(rep: Report, inp: ThermoformInputs, material: SheetMaterial, has_mold: bool,
                      has_colour: bool) -> None:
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
                     "(core/sheet_bending.h)")
    else:
        rep.operator("bending", False, "neglected as in the thesis: Fig 4.5 shows pixel-level differences only")
    rep.operator("gravity", False, "neglected as in the thesis §4.3.1.3: a 1 mm sheet is light against its "
                 "internal stress")
    if not has_mold:
        for name in ("mold_contact", "friction", "loading_phase", "vacuum_attachment", "print_pattern"):
            rep.operator(name, False, "free inflation: no mold in the scene")
    else:
        rep.operator("mold_contact", True, f"eq 4.8: SDF repulsion against the mold ({inp.sdf_voxel_mm} mm voxels, "
                     f"{inp.sdf_interpolation}) and the bed (analytic plane)")
        if inp.stick_on_contact:
            rep.operator("friction", False, "--stick-on-contact: vertices stick at first contact, nothing slides")
        elif inp.friction <= 0:
            rep.operator("friction", False, "friction coefficient is 0")
        else:
            rep.operator("friction", True, f"eq 4.9: mu = {inp.friction} during the loading phase")
        rep.operator("loading_phase", True, "the clamp descends onto the mold (§4.3.2)")
        rep.operator("vacuum_attachment", True, "vertices reaching d = h0/2 stick for good (§4.3.1.3)")
        if has_colour:
            rep.operator("print_pattern", True, "§4.3.3: the mold has a texture or colours")
            rep.operator("colour_correction", True, "§4.3.3: CMYK scaled by the area ratio A'/A")
        else:
            rep.operator("print_pattern", False, "the mold has no texture, vertex colours or projection: "
                         "nothing to print")
            rep.operator("colour_correction", False, "no pattern to correct")
    if not has_mold:
        rep.operator("air_pocket_tracking", False, "free inflation: no mold, nothing can trap air")


def thermoform(inputs: ThermoformInputs, progress: Progress | None = None,
               cancel: Callable[[], bool] | None = None, keep_step_positions: bool = False) -> ThermoformResult:
    """Simulate forming and compute the pattern. No files are written here.
    keep_step_positions: also return the sheet's vertex positions after every
    step (float32, in the order of report['steps']; off by default: memory)."""
    inputs.validate()
    progress = progress or (lambda f, m: None)
    if inputs.threads:
        _core.set_num_threads(int(inputs.threads))
    rep = Report("thermoform", inputs.as_dict())
    rep.update("mesh", {})
    rep.set("threads", _core.get_num_threads())
    material = SheetMaterial(inputs.youngs_modulus_mpa, inputs.poisson, inputs.thickness_mm,
                             inputs.yield_stress_pa, inputs.hardening_pa)
    settings = FormingSettings(
        contact_stiffness_n_mm3=inputs.contact_stiffness_n_m3 * N_M3_TO_N_MM3, friction=inputs.friction,
        stick_on_contact=inputs.stick_on_contact, newton_max_iterations=inputs.newton_max_iterations,
        newton_rtol=inputs.newton_rtol, linear_solver=inputs.linear_solver,
        max_substep_depth=inputs.max_substep_depth, bending=inputs.resolved_bending())
    mold = None
    bvh = None
    sdf = None
    progress(0.0, "loading inputs")
    with rep.stage("load"):
        if inputs.icc_path:  # checked up front: the profile is only used after the simulation

            pattern_image.open_cmyk_profile(inputs.icc_path)
        if not inputs.no_mold:
            mold = model_io.load_mold(inputs.mold_path, texture=inputs.texture_path, projection=inputs.projection,
                                     units=inputs.units, scale=inputs.scale, rotate_deg=inputs.rotate_deg,
                                     offset_mm=inputs.offset_mm, work_area_mm=inputs.work_area_mm)
            rep.update("mesh", {"mold_vertices": len(mold.vertices), "mold_faces": len(mold.faces),
                                "mold_capped_base_loops": int(mold.open_base_loops),
                                "mold_extent_mm": (mold.vertices.max(0) - mold.vertices.min(0))})
            if mold.genus != 0:
                rep.warn(f"mold genus is {mold.genus}: the thesis' method assumes genus 0 (§4.7); the sheet "
                         "cannot pass through handles")
            for w in getattr(mold, "warnings", []) or []:
                rep.warn(w)
    has_colour = mold is not None and (mold.texture is not None or mold.vertex_colors is not None)
    _record_operators(rep, inputs, material, mold is not None, has_colour)
    with rep.stage("mesh_sheet"):
        if inputs.no_mold:
            sheet = mesh_sheet(inputs.sheet_shape, inputs.resolved_sheet_size_mm(), inputs.max_area_mm2,
                               inputs.min_angle_deg)
        else:
            sheet = mesh_sheet("square", inputs.work_area_mm, inputs.max_area_mm2, inputs.min_angle_deg)
        q = mesh_quality(sheet)
        rep.update("mesh", {"sheet_vertices": q["n_vertices"], "sheet_faces": q["n_faces"],
                            "sheet_min_angle_deg": q["min_angle_deg"], "sheet_max_area_mm2": q["max_area_mm2"]})
    z_top = 0.0
    if mold is not None:
        z_top = float(mold.vertices[:, 2].max())
        z_start = inputs.clamp_start_mm if inputs.clamp_start_mm is not None else z_top + 5.0
        z_end = float(inputs.clamp_end_mm)
        if z_start < z_top:
            raise InputError(None, f"--clamp-start {z_start} mm is below the mold top {z_top:.1f} mm")
        if z_end > z_start:  # (a given start was checked against the end in validate())
            raise InputError(None, f"--clamp-end {z_end:g} mm is above the clamp's start {z_start:.1f} mm (the mold "
                                   f"top + 5 mm): the clamp descends onto the mold; give a higher --clamp-start")
        with rep.stage("sdf"):
            bvh = mold_bvh(mold.vertices, mold.faces)
            half = 0.5 * inputs.work_area_mm
            sdf = mold_sdf_field(bvh, np.array([-half, -half, min(0.0, z_end) - inputs.thickness_mm]),
                                 np.array([half, half, max(z_top, z_start) + inputs.thickness_mm]),
                                 inputs.sdf_voxel_mm, order=3 if inputs.sdf_interpolation == "tricubic" else 1,
                                 bed_z=0.0, vertices=mold.vertices, faces=mold.faces)
            rep.update("mesh", {"sdf_grid": list(sdf.values.shape[::-1]), "sdf_voxel_mm": sdf.h})
    else:
        z_start = z_end = 0.0
    former = SheetFormer(sheet, material, settings, sdf,
                         progress=lambda f, m: progress(0.05 + 0.8 * f, m), cancel=cancel)
    pressure = inputs.resolved_pressure_pa()
    apex: list[float] = []
    pressures: list[float] = []
    kept: list[np.ndarray] = []

    def on_step(phase, state):
        if keep_step_positions:
            kept.append(state.x.astype(np.float32))
        if inputs.no_mold:
            pressures.append(former.run.steps[-1].pressure_pa)
            apex.append(float(np.abs(state.x[:, 2] - z_end).max()))

    if mold is None:
        run = former.form(z_start, z_end, inputs.load_step_mm, pressure, inputs.pressure_steps, 0, on_step=on_step)
    else:
        air = form_with_air(former, inputs, mold, bvh, z_start, z_end, pressure, on_step=on_step)
        run = air.run
        for k, v in air.sections.items():
            rep.set(k, v)
        for name, used, why in air.operators:
            rep.operator(name, used, why)
        for w in air.warnings:
            rep.warn(w)
    for k, v in run.timings.items():
        rep.data["timings_s"][k] = v
    state = run.state
    x = state.x
    if not np.all(np.isfinite(x)):
        raise SolverError("the forming simulation produced non-finite positions; nothing was written")
    # per-vertex stretch and thickness (thickness absorbs volume: h = h0 A0 / A)
    faces = sheet.faces
    a0 = former.area0
    a1 = triangle_areas(x, faces)
    stretch_t = a1 / a0
    stretch_v = _vertex_average(stretch_t, faces, a0, len(x))
    thick_v = inputs.thickness_mm / stretch_v
    steps = [s.__dict__ for s in run.steps]
    rep.set("steps", steps)
    newton_iters = [s.newton_iterations for s in run.steps]
    rep.update("solver", {
        "linear_solver": inputs.linear_solver, "steps": len(run.steps),
        "substeps_total": int(sum(s.substeps for s in run.steps)),
        "newton_iterations_total": int(sum(newton_iters)),
        "newton_iterations_max": int(max(newton_iters) if newton_iters else 0),
        "linear_iterations_total": int(sum(s.linear_iterations for s in run.steps)),
        **{k: round(v, 4) for k, v in former.newton_times.items()},
    })
    rel = [s.residual_relative for s in run.steps]
    rep.update("error", {
        "newton_residual_relative_max": float(max(rel)) if rel else 0.0,
        "newton_residual_n_max": float(max(s.residual_n for s in run.steps)) if run.steps else 0.0,
        "plastic_yield_residual_max": float(run.max_plastic_residual),
    })
    free = ~sheet.boundary
    rep.update("sheet", {
        "area_stretch": _stats(stretch_v[free]),
        "thickness_mm": _stats(thick_v[free]),
        "attached_fraction": float(state.attached[free].mean()),
        "yielded_triangle_fraction": float(run.yielded_ever.mean()) if run.yielded_ever is not None else 0.0,
        "fold_triangles_max": int(run.max_fold_faces),
        "stalled_steps": int(run.stalled_steps),
    })
    if run.stalled_steps:
        rep.warn(f"{run.stalled_steps} step(s) ended with a stalled line search even at the smallest sub-step "
                 f"(residual up to {run.stalled_residual_max:.3g} N), typically on a kink of the trilinear SDF; they "
                 f"were kept as inexact steps. --sdf-interpolation tricubic (C1) avoids the kinks")
    if run.max_fold_faces:
        rep.warn(f"up to {run.max_fold_faces} sheet triangles folded over during the vacuum phase (hoop compression, "
                 f"e.g. at a concave foot); with no self-contact (thesis §4.7) they carried no air pressure, as a "
                 f"layer inside a real fold does; the final sheet may show a web there")
    if bvh is not None:
        with rep.stage("error_estimates"):
            _mold_error_estimates(rep, sheet, x, state.attached, mold, bvh, sdf, inputs)
    if inputs.no_mold:
        _free_inflation_section(rep, inputs, pressures, apex)
    pattern = None
    if mold is not None and has_colour:
        progress(0.87, "computing the pattern")
        with rep.stage("pattern"):
            pattern = compute_pattern(sheet, x, mold, bvh, inputs.thickness_mm, inputs.resolved_sheet_size_mm(),
                                      inputs.work_area_mm, inputs.dpi, icc_path=inputs.icc_path,
                                      mirror=inputs.mirror, max_passes=inputs.max_print_passes)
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
    progress(0.9, "simulation done")
    return ThermoformResult(inputs=inputs, report=rep, sheet=sheet, x_formed=x, attached=state.attached,
                            thickness_mm=thick_v, area_stretch=stretch_v, mold=mold, pattern=pattern, run=run,
                            vents=air.vents if mold is not None else [],
                            air_face_labels=air.face_labels if mold is not None else {},
                            step_positions=np.stack(kept) if kept else None)


def _mold_error_estimates(rep: Report, sheet: SheetMesh, x: np.ndarray, attached: np.ndarray, mold, bvh, sdf,
                          inputs: ThermoformInputs) -> None:
    """The method's own error estimates against the exact geometry."""
    d_exact = sdf.exact(x)
    d_grid, _ = sdf.eval(x)
    near = d_exact < 3.0 * inputs.sdf_voxel_mm
    err = np.abs(d_grid - d_exact)[near]
    pen = np.maximum(0.0, -d_exact)
    rep.update("error", {
        "max_penetration_mm": float(pen.max()),
        "max_penetration_over_h0": float(pen.max() / inputs.thickness_mm),
        "sdf_interpolation_error_mm": {"max": float(err.max()) if err.size else 0.0,
                                       "mean": float(err.mean()) if err.size else 0.0},
        "attached_gap_mm": _stats(d_exact[attached]) if attached.any() else None,
    })
    cov = mold_coverage(mold, bvh, x, sheet.faces, attached, inputs.thickness_mm)
    rep.update("error", {"mold_coverage_above_2mm": cov})
    if pen.max() > 0.1 * inputs.thickness_mm:
        rep.warn(f"a sheet vertex penetrates the mold by {pen.max():.3f} mm (> 0.1 h0); try a finer --sdf-voxel")


def mold_coverage(mold, bvh, x: np.ndarray, faces: np.ndarray, attached: np.ndarray, thickness_mm: float,
                  min_height_mm: float = 2.0, samples: int = 20000, seed: int = 0) -> float:
    """Fraction of the mold's visible surface above `min_height_mm` that lies
    under attached sheet (within h0 of an attached triangle), by area-weighted
    random sampling of the mold surface (fixed seed)."""
    v, f = mold.vertices, mold.faces
    keep = ~np.asarray(mold.capped_faces, bool)
    f = f[keep]
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(f), size=samples, p=area / area.sum())
    r1, r2 = rng.random(samples), rng.random(samples)
    s = np.sqrt(r1)
    b = np.c_[1 - s, s * (1 - r2), s * r2]
    pts = np.einsum("ki,kij->kj", b, tri[pick])
    pts = pts[pts[:, 2] > min_height_mm]
    att_faces = faces[attached[faces].all(axis=1)]
    if len(pts) == 0:
        return 1.0
    if len(att_faces) == 0:
        return 0.0
    sheet_bvh = _core.MeshBVH(np.ascontiguousarray(x), np.ascontiguousarray(att_faces, dtype=np.int32))
    dist = np.asarray(sheet_bvh.closest_points(np.ascontiguousarray(pts))[0])
    return float(np.mean(dist <= thickness_mm))


def _free_inflation_section(rep: Report, inputs: ThermoformInputs, pressures: list[float],
                            apex: list[float]) -> None:
    section = {"pressure_pa": pressures, "apex_height_mm": apex, "sheet_shape": inputs.sheet_shape,
               "clamp_size_mm": inputs.resolved_sheet_size_mm()}
    elastic = not math.isfinite(inputs.yield_stress_pa)
    if inputs.sheet_shape == "circle" and elastic:
        a = 0.5 * inputs.resolved_sheet_size_mm()
        ref = [hencky_apex_deflection(p * 1e-6, a, inputs.youngs_modulus_mpa, inputs.thickness_mm, inputs.poisson)
               for p in pressures]
        relerr = [abs(w - r) / r for w, r in zip(apex, ref) if r > 0]
        load = [p * 1e-6 * a / (inputs.youngs_modulus_mpa * inputs.thickness_mm) for p in pressures]
        section.update({"hencky_apex_mm": ref, "load_parameter_pa_over_eh": load,
                        "hencky_relative_error": relerr})
        rep.update("error", {"hencky_relative_error_max": max(relerr) if relerr else None})
    rep.set("free_inflation", section)


def write_thermoform_outputs(result: ThermoformResult, out_dir: str | Path,
                             progress: Progress | None = None) -> dict:
    """Write every output atomically into out_dir; returns the report dict."""
    progress = progress or (lambda f, m: None)
    rep = result.report
    inp = result.inputs
    with atomic_output_dir(out_dir) as tmp:
        with rep.stage("write"):
            ply_io.write_ply(tmp / "formed_sheet.ply", result.x_formed, result.sheet.faces,
                             {"thickness_mm": result.thickness_mm, "area_stretch": result.area_stretch,
                              "attached": result.attached.astype(np.float64),
                              "rest_x_mm": result.sheet.rest_xy[:, 0], "rest_y_mm": result.sheet.rest_xy[:, 1]})
            files = ["formed_sheet.ply"]
            pat = result.pattern
            if pat is not None:
                for k, p in enumerate(pat.passes_cmyk):
                    suffix = "" if k == 0 else f"_pass{k + 1}"
                    rgb = np.clip(np.round(pattern_image.cmyk_to_rgb(p) * 255), 0, 255).astype(np.uint8)
                    pattern_image.write_pattern_png(tmp / f"pattern{suffix}.png", rgb, inp.dpi)
                    cmyk8 = np.clip(np.round(p * 255), 0, 255).astype(np.uint8)
                    pattern_image.write_pattern_tiff_cmyk(tmp / f"pattern_cmyk{suffix}.tif", cmyk8, inp.dpi)
                    files += [f"pattern{suffix}.png", f"pattern_cmyk{suffix}.tif"]
            if result.mold is not None:
                files += _write_vent_files(result, tmp, rep)
        if inp.preview:
            progress(0.93, "rendering the preview")
            with rep.stage("preview"):
                try:
                    _render(result, tmp / "preview.png")
                    files.append("preview.png")
                except RuntimeError as exc:  # no OpenGL context on this machine
                    rep.warn(f"preview.png not rendered: {exc}")
        rep.set("files", files)
        data = rep.finish(ok=True)
        (tmp / "report.json").write_text(rep.to_json())
    progress(1.0, "done")
    return data


def _write_vent_files(result: ThermoformResult, tmp: Path, rep: Report) -> list[str]:
    """vents.json always (the vent editor's format); with vents, the vented
    mold as STL and 3MF, checked watertight by reading it back."""
    import trimesh

    inp = result.inputs
    (tmp / "vents.json").write_text(vents_json(result.vents))
    files = ["vents.json"]
    if not any(v.drillable for v in result.vents):
        return files
    sizes = VentSizes(inp.vent_surface_diameter_mm, inp.vent_surface_depth_mm, inp.vent_channel_diameter_mm)
    with rep.stage("vented_mold"):
        v, f, stats = vented_mold(result.mold, result.vents, sizes)
        mesh = trimesh.Trimesh(v, f, process=False)
        mesh.export(tmp / "mold_vented.stl")
        mesh.export(tmp / "mold_vented.3mf")
        back = trimesh.load(tmp / "mold_vented.3mf", force="mesh")
        stats["watertight"] = bool(back.is_watertight)
        stats["volume_drop_over_vents_volume"] = ((stats["volume_mm3"] - stats["vented_volume_mm3"])
                                                  / max(stats["vents_volume_estimate_mm3"], 1e-12))
    rep.update("vents", {"vented_mold": stats})
    if not stats["watertight"]:
        rep.warn("mold_vented.3mf read back is not watertight: check it in the slicer")
    return files + ["mold_vented.stl", "mold_vented.3mf"]


def _render(result: ThermoformResult, path: Path) -> None:
    if result.mold is None:
        preview.render_mesh_preview(path, result.x_formed, result.sheet.faces,
                                    _stretch_colours(result.area_stretch))
        return
    pat = result.pattern
    size = result.inputs.resolved_sheet_size_mm()
    if pat is not None:
        # UV of each sheet vertex in the print (image row 0 = largest y)
        u = (result.sheet.rest_xy[:, 0] - pat.origin_xy[0]) / (pat.width * pat.pixel_mm)
        v = (result.sheet.rest_xy[:, 1] - pat.origin_xy[1]) / (pat.height * pat.pixel_mm)
        if result.inputs.mirror:
            u = 1.0 - u
        tex = pat.appearance_rgb
        step = max(1, int(math.ceil(max(tex.shape[:2]) / 2048)))
        tex = np.ascontiguousarray(tex[::step, ::step])
    else:
        u = (result.sheet.rest_xy[:, 0] + size / 2) / size
        v = (result.sheet.rest_xy[:, 1] + size / 2) / size
        tex = np.full((8, 8, 3), 235, np.uint8)
    preview.render_preview(path, result.mold, result.x_formed, result.sheet.faces, np.c_[u, v], tex)


def _stretch_colours(stretch: np.ndarray) -> np.ndarray:
    t = np.clip((stretch - 1.0) / max(float(stretch.max()) - 1.0, 1e-9), 0, 1)
    return np.stack([255 * t, 80 + 0 * t, 255 * (1 - t)], axis=1).astype(np.uint8)


def run_thermoform(inputs: ThermoformInputs, out_dir: str | Path, progress: Progress | None = None,
                   cancel: Callable[[], bool] | None = None) -> dict:
    result = thermoform(inputs, progress=progress, cancel=cancel)
    return write_thermoform_outputs(result, out_dir, progress=progress)
