"""Computational hydrographic printing (thesis ch. 3): from a textured model and
its pose over the film to the pre-distorted pattern printed on the film.

`hydrograph(inputs, progress, cancel)` runs the simulation (§3.3) and returns a
HydrographResult; `write_hydrograph_outputs` puts pattern.png, pattern_cmyk.tif,
coverage.png, stretch.png, preview.png and report.json in a folder atomically;
`run_hydrograph` does both (CLI, tests, GUI worker).

Its stages: the model posed over the film (placement.py), the film's passes
(immersion.py: Algorithm 1 per pass, and the pixel map φ), the pattern's
colours (film_colours.py), the report (hydrograph_report.py).

Film models (`film_model`): 'stokes', 'viscous', or 'auto' (the default) = the
thesis' rule (§3.3.5.2), decided per dip: Stokes first; if its largest local
stretch rate exceeds 0.3 the viscous sheet is run again, with the ink thickness of the Stokes pattern
(§3.3.4, Δh = 0.05·t mm). The pixel map (pixel_map.py) interpolates a
tracked lattice to the printer pixels, or moves one particle per pixel.

Frames and units: mm, s, degrees at the interface. The film frame has its
origin at the film centre, x along the film's width, y along its height, z up,
the water at z = 0. The pose places the model: rotation RX,RY,RZ (degrees,
about x then y then z, fixed axes) about the model's bounding-box centre, then
its footprint centre at (TX, TY) and its lowest point TZ >= 0 above the water.
A calibration file (`--pose-file`) may instead give the measured rigid
transform model -> film as a 4x4 matrix (thesis §3.4: depth camera + ICP).
The object moves straight down (§3.3: the motor is vertical).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from fabsim import _core

from fabsim.sim import model_io, pattern_image
from fabsim.sim.errors import Cancelled
from fabsim.sim.hydrographics.film import FilmFrame
from fabsim.sim.hydrographics.film_colours import MM_PER_INCH, ink_thickness_field, pattern_colours, pixel_grid
from fabsim.sim.hydrographics.immersion import simulate_pass, stretch_limit_depth, stretch_rate
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.hydrograph_report import auto_reason, record_film_operators, record_film_sections, record_model_warnings, record_pattern_sections, record_setup_operators, record_warnings
from fabsim.sim.hydrographics.placement import pose_model
from fabsim.sim.hydrographics.section import MeshSlicer
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.report import Report
from fabsim.sim.appearance_bake import bake_appearance, bake_notes
from fabsim.sim.appearance_images import write_appearance_images
from fabsim.sim.hydrographics.pixel_map import LANDED
from fabsim.sim.preview import render_mesh_preview, render_textured_mesh

Progress = Callable[[float, str], None]
@dataclass
class HydrographResult:
    inputs: HydrographInputs
    report: Report
    mold: "model_io.MoldMesh"            # the posed model (film frame, water z = 0 at the start)
    frame: FilmFrame
    pixel_mm: float
    shape: tuple                        # (rows, cols) of the pattern
    origin_xy: tuple                    # film xy of pixel (row 0, col 0)'s lower-left corner, core order
    status: np.ndarray                  # (rows, cols) uint8, core order (row 0 = smallest y)
    landed_point: np.ndarray            # (rows, cols, 3) float64 mm on the object (NaN: never landed)
    landed_face: np.ndarray             # (rows, cols) int32, -1: never landed
    pattern_rgb: np.ndarray             # (rows, cols, 3) uint8, image order (row 0 = largest y)
    stretch: np.ndarray | None = None   # σ1 on the tracking grid (lattice or pixels), core order
    area_ratio: np.ndarray | None = None
    film_model_used: str = "stokes"
    steps: list = field(default_factory=list)
    passes: list = field(default_factory=list)  # per simulated pass: model, tracking summary


@dataclass
class _FilmPasses:
    """The simulated passes of one immersion and why they were run."""

    passes: list             # PassResult per pass; the last one gives the pattern
    reason: str              # why this film model ('requested', or the auto rule's reading)
    rate1: float             # largest local stretch rate of the first pass
    ink: dict | None         # the ink thickness field's stats, if the viscous pass used one
    ink_blank: bool          # the ink pass was asked for but the pattern was blank
    blank: bool              # the model has no colours
    sim_time: float          # s, all passes


def _load_scene(inp: HydrographInputs, frame: FilmFrame, rep: Report):
    """The posed model and what the loop cuts and lands on: (mold, pose entry, BVH, slicer)."""
    with rep.stage("load"):
        mold, pose_info = pose_model(inp, frame)
        record_model_warnings(rep, mold)
        bvh = _core.MeshBVH(mold.vertices, mold.faces)
        slicer = MeshSlicer(mold.vertices, mold.faces)
    return mold, pose_info, bvh, slicer


def _film_passes(inp: HydrographInputs, mold, slicer, frame, grid, bvh, rep, progress, cancel,
                 colour_weight) -> _FilmPasses:
    """The film models' passes (§3.3.5.2): Stokes first; the viscous sheet after it
    when asked (or, for 'auto', when Stokes stretches beyond its limit), with the ink
    thickness of the Stokes pattern (§3.3.4)."""
    reason = "requested"
    ink = None
    ink_blank = False
    t_start = time.perf_counter()
    first = "stokes" if inp.film_model in ("auto", "viscous") else inp.film_model
    blank = mold.colour_source == "none"
    forced = inp.all_operators and inp.film_model != "stokes"
    # the viscous sheet without ink needs no Stokes pass first
    if inp.film_model == "viscous" and (blank or not inp.ink_thickness) and not forced:
        first = "viscous"
    res = simulate_pass(first, inp, mold, slicer, frame, grid, bvh, rep, progress, cancel,
                         frac=(0.05, 0.85 if first == inp.film_model else 0.3), label="pass 1, ")
    passes = [res]
    rate1 = stretch_rate(res)
    need_viscous = (inp.film_model == "viscous" and first == "stokes") or \
                   (inp.film_model == "auto" and rate1 > inp.stokes_stretch_limit)
    if inp.film_model == "auto":
        reason = auto_reason(rate1, need_viscous, inp.stokes_stretch_limit, forced)
    need_viscous |= forced
    if need_viscous:
        h0_at = None
        if (inp.ink_thickness or forced) and (not blank or forced):
            with rep.stage("pattern"):
                img1, _ = pattern_colours(mold, res, grid, colour_weight)
            h0_at, ink = ink_thickness_field(img1, grid, inp.thickness_mm)
            if ink["blank"] and not forced:
                h0_at, ink, ink_blank = None, None, True
        res = simulate_pass("viscous", inp, mold, slicer, frame, grid, bvh, rep, progress, cancel, h0_at=h0_at,
                             frac=(0.35, 0.55), label="pass 2, ")
        passes.append(res)
    return _FilmPasses(passes=passes, reason=reason, rate1=rate1, ink=ink, ink_blank=ink_blank, blank=blank,
                       sim_time=time.perf_counter() - t_start)


def hydrograph(inputs: HydrographInputs, progress: Progress | None = None,
               cancel: Callable[[], bool] | None = None, colour_weight=None) -> HydrographResult:
    """Simulate one immersion and build the pattern.

    colour_weight: multi-immersion's hook (see film_colours.pattern_colours): the
    pattern, and so the ink thickness of the viscous pass (§3.3.4), is the
    weighted print of one dip; None (the default) for a single immersion.

    Raises InputError (bad model, pose, options), SolverError (the film solve
    failed), Cancelled (cancel() returned True). Writes nothing.
    """
    progress = progress or (lambda f, m: None)
    inp = inputs
    inp.validate()
    if inp.threads:
        _core.set_num_threads(int(inp.threads))
    frame = inp.frame()
    rep = Report("hydrograph", asdict(inp))
    record_setup_operators(rep, inp.pixel_map, inp.track_spacing_mm)
    mold, pose_info, bvh, slicer = _load_scene(inp, frame, rep)
    rep.set("pose", pose_info)
    rep.set("model", {"up": mold.up})
    if cancel and cancel():
        raise Cancelled("cancelled")
    grid = pixel_grid(frame, inp.dpi)
    run = _film_passes(inp, mold, slicer, frame, grid, bvh, rep, progress, cancel, colour_weight)
    res = run.passes[-1]
    record_film_operators(rep, inp, run.passes, run.reason, run.ink, run.blank, run.ink_blank)
    with rep.stage("pattern"):
        img, has = pattern_colours(mold, res, grid, colour_weight)
    crossing = (stretch_limit_depth(run.passes[0], mold, slicer.zmin, inp.stokes_stretch_limit)
                if run.passes[0].model == "stokes" else None)
    record_film_sections(rep, inp, mold, frame, grid, slicer, run.passes, run.reason, run.rate1, run.ink, crossing)
    stretch_stats = record_pattern_sections(rep, inp, mold, frame, grid, res, has, run.sim_time)
    record_warnings(rep, inp, res, stretch_stats, crossing)
    progress(0.92, "pattern done")
    return HydrographResult(inputs=inp, report=rep, mold=mold, frame=frame, pixel_mm=grid.px,
                            shape=(grid.rows, grid.cols), origin_xy=grid.origin,
                            status=res.status.reshape(grid.rows, grid.cols),
                            landed_point=res.point.reshape(grid.rows, grid.cols, 3),
                            landed_face=res.face.reshape(grid.rows, grid.cols), pattern_rgb=img,
                            stretch=res.stretch, area_ratio=res.area_ratio, film_model_used=res.model,
                            steps=res.steps, passes=run.passes)


def _reached_vertices(res: HydrographResult) -> np.ndarray:
    reached = np.zeros(len(res.mold.vertices), dtype=bool)
    faces_hit = np.unique(res.landed_face[res.landed_face >= 0])
    reached[res.mold.faces[faces_hit].reshape(-1)] = True
    return reached


def _vertex_area_ratio(res: HydrographResult) -> np.ndarray:
    """(V,) the film's area stretch A'/A at the model's vertices: the mean over the
    tracking grid nodes that landed on the faces around each vertex (1 where none)."""
    p = res.passes[-1]
    gf, ar = p.grid_face.reshape(-1), p.area_ratio.reshape(-1)
    ok = (gf >= 0) & np.isfinite(ar)
    nf, nv = len(res.mold.faces), len(res.mold.vertices)
    s = np.bincount(gf[ok], weights=ar[ok], minlength=nf)
    c = np.bincount(gf[ok], minlength=nf).astype(np.float64)
    vs, vc = np.zeros(nv), np.zeros(nv)
    for k in range(3):
        np.add.at(vs, res.mold.faces[:, k], s)
        np.add.at(vc, res.mold.faces[:, k], c)
    return np.where(vc > 0, vs / np.maximum(vc, 1.0), 1.0)


def _barycentrics(tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(k,3) barycentrics of points p (k,3) on triangles tri (k,3,3), clipped to the triangle."""
    e0, e1, d = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], p - tri[:, 0]
    a, b, c = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    u, w = (d * e0).sum(1), (d * e1).sum(1)
    det = np.where(np.abs(a * c - b * b) > 0, a * c - b * b, 1.0)
    l1, l2 = np.clip((c * u - b * w) / det, 0, 1), np.clip((a * w - b * u) / det, 0, 1)
    bary = np.stack([1.0 - l1 - l2, l1, l2], axis=1).clip(0.0, None)
    return bary / bary.sum(axis=1, keepdims=True)


def _carried_colours(res: HydrographResult) -> tuple[np.ndarray, np.ndarray]:
    """The colour each landed film pixel leaves on the model: its pattern colour
    faded by the film's area stretch A'/A there (the ink spreads over a larger area,
    §3.7), A'/A interpolated from the model's vertices (_vertex_area_ratio) at the
    landing point. Returns (points (k,3) mm, rgb (k,3) in [0,1])."""
    landed = (res.status == LANDED).reshape(-1)
    pts = res.landed_point.reshape(-1, 3)[landed]
    rgb = res.pattern_rgb[::-1].reshape(-1, 3)[landed].astype(np.float64) / 255.0  # image order -> core order
    corners = res.mold.faces[res.landed_face.reshape(-1)[landed]]
    bary = _barycentrics(res.mold.vertices[corners], pts)
    ratio = np.einsum("kc,kc->k", bary, _vertex_area_ratio(res)[corners])
    return pts, 1.0 - (1.0 - rgb) / np.maximum(ratio, 1.0)[:, None]


def _write_appearance(res: HydrographResult, tmp, files: list) -> None:
    """The bake (report `appearance`), side_by_side.png, predicted_texture.png, and
    preview.png from the baked texture when asked."""
    rep = res.report
    with rep.stage("appearance"):
        pts, rgb = _carried_colours(res)
        bake = bake_appearance(res.mold, pts, rgb)
        rep.set("appearance", bake.stats)
        for note in bake_notes(bake.stats):
            rep.warn(note)
        files += write_appearance_images(tmp, bake, f"hydrograph: {res.mold.source}")
    if res.inputs.preview:
        with rep.stage("preview"):
            try:
                tm = bake.texels
                render_textured_mesh(tmp / "preview.png", tm.mold.vertices, tm.mold.faces, tm.corner_uv,
                                     bake.predicted, size=(800, 600))
                render_mesh_preview(tmp / "coverage.png", res.mold.vertices, res.mold.faces,
                                    _coverage_colours(res), size=(800, 600))
                files += ["preview.png", "coverage.png"]
            except Exception as exc:  # no OpenGL context: the run itself is fine
                rep.warn(f"preview.png/coverage.png not written: {' '.join(str(exc).split())[:200]}")


def _coverage_colours(res: HydrographResult) -> np.ndarray:
    """Model coloured where film reached it (orange), grey elsewhere."""
    return np.where(_reached_vertices(res)[:, None], np.array([0.95, 0.55, 0.15]), np.array([0.55, 0.55, 0.6]))


def _stretch_image(res: HydrographResult) -> tuple[np.ndarray, float]:
    """σ1 on the film as an RGB image (image order) and its DPI: 1 white, rising
    through yellow/red to 3+ dark red; never-landed film light grey."""
    s = res.passes[-1].stretch[::-1]
    sx = res.passes[-1].grid_spacing[0]
    t = np.clip((np.nan_to_num(s, nan=1.0) - 1.0) / 2.0, 0.0, 1.0)[..., None]
    lo, mid, hi = np.array([1.0, 1.0, 1.0]), np.array([1.0, 0.8, 0.1]), np.array([0.6, 0.0, 0.0])
    rgb = np.where(t < 0.5, lo + (mid - lo) * (2 * t), mid + (hi - mid) * (2 * t - 1))
    rgb[~np.isfinite(s)] = 0.85
    return np.clip(np.round(rgb * 255), 0, 255).astype(np.uint8), MM_PER_INCH / sx


def write_hydrograph_outputs(res: HydrographResult, out_dir, progress: Progress | None = None) -> dict:
    """pattern.png and pattern_cmyk.tif (at the DPI), coverage.png, stretch.png,
    preview.png (if asked and VTK works), report.json; atomic."""
    progress = progress or (lambda f, m: None)
    rep = res.report
    files = []
    with atomic_output_dir(out_dir) as tmp:
        with rep.stage("write"):
            pattern_image.write_pattern_png(tmp / "pattern.png", res.pattern_rgb, res.inputs.dpi)
            cmyk = pattern_image.rgb_to_cmyk(res.pattern_rgb.astype(np.float64) / 255.0)
            pattern_image.write_pattern_tiff_cmyk(tmp / "pattern_cmyk.tif",
                                                  np.clip(np.round(cmyk * 255), 0, 255).astype(np.uint8),
                                                  res.inputs.dpi)
            img, sdpi = _stretch_image(res)
            pattern_image.write_pattern_png(tmp / "stretch.png", img, sdpi)
            files += ["pattern.png", "pattern_cmyk.tif", "stretch.png"]
            rep.update("pattern", {"dpi": res.inputs.dpi, "pixels": list(res.shape),
                                   "physical_size_mm": [res.shape[1] * res.pixel_mm, res.shape[0] * res.pixel_mm],
                                   "colour_conversion": "plain RGB -> CMYK (K = 1 - max(R,G,B)); no ICC profile",
                                   "stretch_png_dpi": sdpi})
        _write_appearance(res, tmp, files)
        rep.set("files", files + ["report.json"])
        data = rep.finish(ok=True)
        (tmp / "report.json").write_text(rep.to_json())
    progress(1.0, "done")
    return data


def run_hydrograph(inputs: HydrographInputs, out_dir, progress: Progress | None = None,
                   cancel: Callable[[], bool] | None = None) -> dict:
    """Simulate and write DIR (see write_hydrograph_outputs); returns the report."""
    res = hydrograph(inputs, progress, cancel)
    return write_hydrograph_outputs(res, out_dir, progress)
