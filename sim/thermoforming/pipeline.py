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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from fabsim import _core

from fabsim.sim.appearance_bake import bake_appearance, bake_notes
from fabsim.sim.appearance_images import write_appearance_images
from fabsim.sim import model_io, pattern_image, ply_io, preview, resource_guard
from fabsim.sim.errors import InputError, SolverError
from fabsim.sim.thermoforming.mold_sdf import mold_bvh, mold_sdf_field
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.files import check_input_file, SETTINGS_FILE_LIMIT
from fabsim.sim.report import Report
from fabsim.sim.thermoforming.sheet_forming import FormingRun, FormingSettings, SheetFormer, SheetMaterial, N_M3_TO_N_MM3, face_values_to_vertices, triangle_areas
from fabsim.sim.thermoforming.sheet_mesh import SheetMesh, mesh_quality, mesh_sheet
from fabsim.sim.thermoforming.vented_vacuum import form_with_air
from fabsim.sim.thermoforming.pattern import PatternResult, compute_pattern
from fabsim.sim.thermoforming.inputs import ThermoformInputs, UP_AUTO
from fabsim.sim.thermoforming.hencky import hencky_apex_deflection
from fabsim.sim.thermoforming.thermoform_report import record_air, record_forming, record_maps, record_mold, record_operators, record_pattern, record_sheet_mesh, stats
from fabsim.sim.thermoforming.map_images import render_undercut_png, render_web_png
from fabsim.sim.thermoforming.undercut import choose_up, UndercutMap, undercut_map
from fabsim.sim.thermoforming.webs import WebMap, web_map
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
    undercut: UndercutMap | None = None   # the placed mold's undercut (None: free inflation)
    web: WebMap | None = None             # where the formed sheet touches itself


def _vertex_average(values_per_face: np.ndarray, faces: np.ndarray, weights: np.ndarray, n: int) -> np.ndarray:
    num = face_values_to_vertices(values_per_face * weights, faces, n)
    return num / np.maximum(face_values_to_vertices(weights, faces, n), 1e-300)


def _material_and_settings(inputs: ThermoformInputs) -> tuple[SheetMaterial, FormingSettings]:
    """The sheet's material (eq 4.1-4.7) and the solver's settings from the inputs."""
    material = SheetMaterial(inputs.youngs_modulus_mpa, inputs.poisson, inputs.thickness_mm,
                             inputs.yield_stress_pa, inputs.hardening_pa)
    settings = FormingSettings(
        contact_stiffness_n_mm3=inputs.contact_stiffness_n_m3 * N_M3_TO_N_MM3, friction=inputs.friction,
        stick_on_contact=inputs.stick_on_contact, newton_max_iterations=inputs.newton_max_iterations,
        newton_rtol=inputs.newton_rtol, linear_solver=inputs.linear_solver,
        max_substep_depth=inputs.max_substep_depth, bending=inputs.resolved_bending(),
        self_contact=inputs.self_contact)
    return material, settings


def _load_inputs(inputs: ThermoformInputs, rep: Report):
    """The ICC profile and the vents file checked up front (they are only read after
    the forming) and the mold placed on the bed; None for free inflation."""
    with rep.stage("load"):
        if inputs.icc_path:
            pattern_image.open_cmyk_profile(inputs.icc_path)
        if inputs.vents_path:
            check_input_file(inputs.vents_path, "vents file", SETTINGS_FILE_LIMIT)
        if inputs.no_mold:
            return None
        choice = _auto_up(inputs) if inputs.up == UP_AUTO else None
        mold = model_io.load_mold(inputs.mold_path, texture=inputs.texture_path, projection=inputs.projection,
                                  units=inputs.units, scale=inputs.scale, rotate_deg=inputs.rotate_deg,
                                  offset_mm=inputs.offset_mm, work_area_mm=inputs.work_area_mm,
                                  up=choice.up if choice is not None else inputs.up,
                                  base_cut_setting=inputs.base_cut,
                                  physics_step_mm=inputs.sdf_voxel_mm if inputs.simplify else None,
                                  fit_mm=(inputs.work_area_mm - model_io.WORK_AREA_MARGIN_MM,) * 2 if inputs.fit else None)
        record_mold(rep, mold)
        rep.set("model", {"up": mold.up, **({"up_auto": choice.as_dict()} if choice is not None else {})})
    return mold


def _auto_up(inputs: ThermoformInputs):
    """--up auto: the undercut of the six orientations (undercut.choose_up), judged on one
    load of the mold on the first axis it loads standing on (an open base closes on the bed
    only); the work area is checked on the chosen one (another orientation may not fit,
    which is no reason to stop). The first axis' error when it loads on none."""
    first = None
    for axis in model_io.UP_AXES:
        try:
            mold = model_io.load_mold(inputs.mold_path, units=inputs.units, scale=inputs.scale, work_area_mm=1e9,
                                      physics_step_mm=inputs.sdf_voxel_mm if inputs.simplify else None,
                                      up=axis, base_cut_setting=inputs.base_cut)
        except InputError as exc:
            first = first or exc
            continue
        return choose_up(mold, inputs.rotate_deg)
    raise first


def _mesh_sheet(inputs: ThermoformInputs, rep: Report) -> SheetMesh:
    """The flat sheet: the clamp's shape for free inflation, else the work area's square."""
    with rep.stage("mesh_sheet"):
        if inputs.no_mold:
            sheet = mesh_sheet(inputs.sheet_shape, inputs.resolved_sheet_size_mm(), inputs.max_area_mm2,
                               inputs.min_angle_deg)
        else:
            sheet = mesh_sheet("square", inputs.work_area_mm, inputs.max_area_mm2, inputs.min_angle_deg)
        record_sheet_mesh(rep, mesh_quality(sheet))
    return sheet


def _clamp_travel(inputs: ThermoformInputs, mold) -> tuple[float, float]:
    """(start, end) heights of the clamp in mm (§4.3.2: it descends onto the mold);
    (0, 0) for free inflation."""
    if mold is None:
        return 0.0, 0.0
    z_top = float(mold.vertices[:, 2].max())
    z_start = inputs.clamp_start_mm if inputs.clamp_start_mm is not None else z_top + 5.0
    z_end = float(inputs.clamp_end_mm)
    if z_start < z_top:
        raise InputError(None, f"--clamp-start {z_start} mm is below the mold top {z_top:.1f} mm")
    if z_end > z_start:  # (a given start was checked against the end in validate())
        raise InputError(None, f"--clamp-end {z_end:g} mm is above the clamp's start {z_start:.1f} mm (the mold "
                               f"top + 5 mm): the clamp descends onto the mold; give a higher --clamp-start")
    return z_start, z_end


def _mold_distance(inputs: ThermoformInputs, mold, z_start: float, z_end: float, rep: Report):
    """The mold's BVH and its signed distance field over the clamp's travel (eq 4.8)."""
    z_top = float(mold.vertices[:, 2].max())
    with rep.stage("sdf"):
        bvh = mold_bvh(mold.vertices, mold.faces)
        half = 0.5 * inputs.work_area_mm
        sdf = mold_sdf_field(bvh, np.array([-half, -half, min(0.0, z_end) - inputs.thickness_mm]),
                             np.array([half, half, max(z_top, z_start) + inputs.thickness_mm]),
                             inputs.sdf_voxel_mm, order=3 if inputs.sdf_interpolation == "tricubic" else 1,
                             bed_z=0.0, vertices=mold.vertices, faces=mold.faces)
        rep.update("mesh", {"sdf_grid": list(sdf.values.shape[::-1]), "sdf_voxel_mm": sdf.h})
    return bvh, sdf


@dataclass
class _Forming:
    """One forming run and what was recorded along it."""

    run: FormingRun
    air: object | None                  # vented_vacuum.AirOutcome (None: free inflation)
    pressures: list                     # Pa per step (free inflation)
    apex: list                          # apex height above the clamp, mm per step (free inflation)
    kept: list                          # (n,3) float32 per step (keep_step_positions)


def _form(former: SheetFormer, inputs: ThermoformInputs, mold, bvh, z_start: float, z_end: float,
          keep_step_positions: bool) -> _Forming:
    """Loading and vacuum (§4.3.2); with a mold through the vented-vacuum passes."""
    pressure = inputs.resolved_pressure_pa()
    out = _Forming(run=None, air=None, pressures=[], apex=[], kept=[])

    def on_step(phase, state):
        if keep_step_positions:
            out.kept.append(state.x.astype(np.float32))
        if inputs.no_mold:
            out.pressures.append(former.run.steps[-1].pressure_pa)
            out.apex.append(float(np.abs(state.x[:, 2] - z_end).max()))

    if mold is None:
        out.run = former.form(z_start, z_end, inputs.load_step_mm, pressure, inputs.pressure_steps, 0,
                              on_step=on_step)
    else:
        out.air = form_with_air(former, inputs, mold, bvh, z_start, z_end, pressure, on_step=on_step)
        out.run = out.air.run
    return out


def _sheet_fields(former: SheetFormer, sheet: SheetMesh, x: np.ndarray, thickness_mm: float):
    """Per-vertex area stretch A/A0 and thickness h0 A0/A (the thickness absorbs the volume)."""
    faces = sheet.faces
    a0 = former.area0
    stretch_t = triangle_areas(x, faces) / a0
    stretch_v = _vertex_average(stretch_t, faces, a0, len(x))
    return stretch_v, thickness_mm / stretch_v


def _pattern(inputs: ThermoformInputs, sheet: SheetMesh, x: np.ndarray, mold, bvh, rep: Report, progress):
    """§4.3.3: the pre-distorted pattern printed on the flat sheet."""
    progress(0.87, "computing the pattern")
    with rep.stage("pattern"):
        pattern = compute_pattern(sheet, x, mold, bvh, inputs.thickness_mm, inputs.resolved_sheet_size_mm(),
                                  inputs.work_area_mm, inputs.dpi, icc_path=inputs.icc_path,
                                  mirror=inputs.mirror, max_passes=inputs.max_print_passes)
    record_pattern(rep, pattern, inputs)
    return pattern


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
    material, settings = _material_and_settings(inputs)
    progress(0.0, "loading inputs")
    mold = _load_inputs(inputs, rep)
    has_colour = mold is not None and (mold.texture is not None or mold.vertex_colors is not None)
    if mold is not None:  # the SDF's height and whether a pattern is made are known now
        resource_guard.check(inputs.resource_needs(float(mold.vertices[:, 2].max()), has_colour))
    record_operators(rep, inputs, material, mold is not None, has_colour)
    sheet = _mesh_sheet(inputs, rep)
    z_start, z_end = _clamp_travel(inputs, mold)
    bvh, sdf = _mold_distance(inputs, mold, z_start, z_end, rep) if mold is not None else (None, None)
    former = SheetFormer(sheet, material, settings, sdf,
                         progress=lambda f, m: progress(0.05 + 0.8 * f, m), cancel=cancel)
    forming = _form(former, inputs, mold, bvh, z_start, z_end, keep_step_positions)
    run = forming.run
    if forming.air is not None:
        record_air(rep, forming.air)
    x = run.state.x
    if not np.all(np.isfinite(x)):
        raise SolverError("the forming simulation produced non-finite positions; nothing was written")
    stretch_v, thick_v = _sheet_fields(former, sheet, x, inputs.thickness_mm)
    record_forming(rep, inputs, run, former.newton_times, ~sheet.boundary, stretch_v, thick_v)
    if bvh is not None:
        with rep.stage("error_estimates"):
            _mold_error_estimates(rep, sheet, x, run.state.attached, mold, bvh, sdf, inputs)
    if inputs.no_mold:
        _free_inflation_section(rep, inputs, forming.pressures, forming.apex)
    with rep.stage("maps"):
        undercut = undercut_map(mold.vertices, mold.faces, 0.0, bvh) if mold is not None else None
        web = web_map(x, sheet.rest_xy, sheet.faces, run.state.attached, inputs.thickness_mm)
        record_maps(rep, undercut, web, inputs.thickness_mm)
    pattern = _pattern(inputs, sheet, x, mold, bvh, rep, progress) if mold is not None and has_colour else None
    progress(0.9, "simulation done")
    air = forming.air
    return ThermoformResult(inputs=inputs, report=rep, sheet=sheet, x_formed=x, attached=run.state.attached,
                            thickness_mm=thick_v, area_stretch=stretch_v, mold=mold, pattern=pattern, run=run,
                            vents=air.vents if air is not None else [],
                            air_face_labels=air.face_labels if air is not None else {},
                            step_positions=np.stack(forming.kept) if forming.kept else None,
                            undercut=undercut, web=web)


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
        "attached_gap_mm": stats(d_exact[attached]) if attached.any() else None,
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
        if result.pattern is not None and result.mold is not None:
            files += _write_appearance(result, tmp)
        if inp.preview:
            progress(0.93, "rendering the preview")
            with rep.stage("preview"):
                try:
                    _render(result, tmp / "preview.png")
                    files.append("preview.png")
                    files += _render_maps(result, tmp)
                except RuntimeError as exc:  # no OpenGL context on this machine
                    rep.warn(f"preview.png not rendered: {exc}")
        rep.set("files", files)
        data = rep.finish(ok=True)
        (tmp / "report.json").write_text(rep.to_json())
    progress(1.0, "done")
    return data


def _write_appearance(result: ThermoformResult, tmp: Path) -> list[str]:
    """The predicted appearance baked into the mold's texture space (report
    `appearance`): each texel takes the colour of the nearest pattern pixel lying on
    the mold (PatternResult.appearance_rgb at mold_point: all passes' ink spread
    over the stretched area). Writes side_by_side.png, predicted_texture.png."""
    pat, rep = result.pattern, result.report
    with rep.stage("appearance"):
        on = np.asarray(pat.on_mold, bool)
        bake = bake_appearance(result.mold, pat.mold_point[on], pat.appearance_rgb[on].astype(np.float64) / 255.0)
        rep.set("appearance", bake.stats)
        for note in bake_notes(bake.stats):
            rep.warn(note)
        return write_appearance_images(tmp, bake, f"thermoform: {result.mold.source}")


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


def _render_maps(result: ThermoformResult, tmp: Path) -> list[str]:
    """undercut.png (with a mold) and web.png; the file names written."""
    files = []
    mold = result.mold
    if mold is not None and result.undercut is not None:
        render_undercut_png(tmp / "undercut.png", mold.vertices, mold.faces, result.undercut)
        files.append("undercut.png")
    if result.web is not None:
        render_web_png(tmp / "web.png", None if mold is None else mold.vertices, None if mold is None else mold.faces,
                       result.x_formed, result.sheet.faces, result.attached, result.web)
        files.append("web.png")
    return files


def _stretch_colours(stretch: np.ndarray) -> np.ndarray:
    t = np.clip((stretch - 1.0) / max(float(stretch.max()) - 1.0, 1e-9), 0, 1)
    return np.stack([255 * t, 80 + 0 * t, 255 * (1 - t)], axis=1).astype(np.uint8)


def run_thermoform(inputs: ThermoformInputs, out_dir: str | Path, progress: Progress | None = None,
                   cancel: Callable[[], bool] | None = None) -> dict:
    result = thermoform(inputs, progress=progress, cancel=cancel)
    return write_thermoform_outputs(result, out_dir, progress=progress)
