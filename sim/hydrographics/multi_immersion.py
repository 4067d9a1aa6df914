"""Multi-immersion hydrographic printing (thesis §3.5): several dips, each
colouring the part of the model it stretches the film least on.

`run_multi_immersion(inputs, out_dir, progress, cancel)` does, for a list of
dipping directions (model frame, see sim/dip_stretch for the convention):

  1. per direction a fast Stokes dip: σ1 per model triangle and vertex
     (eq 3.6, `dip_stretch`);
  2. the segmentation (§3.5.1): every vertex (and triangle) gets the direction
     of least stretch among those whose film reaches it; vertices no direction
     reaches are counted and mapped (segmentation.png / .ply), not hidden;
  3. the seam weights (eq 3.7, sim/seam_weights): 1 in the region, falling
     linearly with geodesic distance to 0 at H (5 mm) outside, normalised;
  4. per direction with a non-empty region, the full simulation again
     (§3.5.2: by default the viscous sheet with the ink thickness of this dip's
     own weighted print) and its pattern printed as w·c + (1 − w)·white in
     CMYK (white = no ink).

Outputs in DIR (atomic): per direction K (1-based, in the order given: the
order of the dips) pattern_K.png, pattern_K_cmyk.tif (at the DPI) and
pose_K.json (the mount pose, the form `--pose-file` reads); segmentation.ply
(per-vertex region id, weights, stretch per direction), segmentation.png (four
views of the regions, seam bands lighter, unreached surface black),
preview.png (the model with its colours where reached, black where not) and
one report.json.

Directions come in as one list argument (`MultiImmersionInputs.directions`):
from `--directions`, a JSON file, or a search (`directions_info` carries the
search's account into the report).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from fabsim.sim import model_io, pattern_image
from fabsim.sim.hydrographics.dip_stretch import DipStretch, dip_stretch, load_reference
from fabsim.sim.errors import Cancelled, InputError
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.report import Report
from fabsim.sim.hydrographics.seam_weights import GeodesicDistance, seam_weights, steiner_points_for
from fabsim.sim.hydrographics.atlas import write_atlas
from fabsim.sim.hydrographics.auto_directions import write_unreachable_map
from fabsim.sim.hydrographics.film_colours import model_vertex_colours, pattern_colours, pixel_grid
from fabsim.sim.hydrographics.multi_immersion_report import atlas_title, full_run_info, record_blend, record_coverage_warnings, record_directions, record_full_run_operators, record_method_operators, record_segmentation
from fabsim.sim.hydrographics.inputs import HydrographInputs, MultiImmersionInputs
from fabsim.sim.hydrographics.pipeline import hydrograph
from fabsim.sim.hydrographics.pixel_map import LANDED
from fabsim.sim.hydrographics.region_islands import merge_small_regions, region_report
from fabsim.sim.hydrographics.region_labelling import (alpha_expansion, data_costs, face_adjacency,
                                                       MIN_REGION_AREA_MM2, SEAM_COST_MM, seam_costs)
from fabsim.sim.pattern_image import cmyk_to_rgb, rgb_to_cmyk
from fabsim.sim.ply_io import write_ply
from fabsim.sim.preview import render_mesh_preview

Progress = Callable[[float, str], None]
# distinct region colours (segmentation.png), cycled beyond eight directions
REGION_COLOURS = np.array([[0.90, 0.30, 0.25], [0.25, 0.55, 0.90], [0.30, 0.75, 0.35], [0.95, 0.70, 0.15],
                           [0.60, 0.40, 0.80], [0.20, 0.75, 0.75], [0.85, 0.45, 0.65], [0.55, 0.55, 0.30]])


@dataclass
class Segmentation:
    """The least-stretch segmentation of k dips on the model (V vertices, F faces).

    region         (V,) int: direction index 0..k-1 of least stretch, -1 where no dip reaches the vertex
    face_region    (F,) int: the same per triangle
    stretch        (k,V) σ1 per direction (NaN: not reached)
    reached        (k,V) bool
    vertex_area    (V,) mm² (a third of the incident printable triangles' area)
    labelling      the `regions` report (sim/hydrographics/region_islands.region_report of the
                   graph-cut labelling and of the per-triangle least-stretch rule, the solver's account)
    """

    region: np.ndarray
    face_region: np.ndarray
    stretch: np.ndarray
    reached: np.ndarray
    vertex_area: np.ndarray
    labelling: dict | None = None

    def summary(self) -> dict:
        """Coverage and worst stretch of the segmentation against each single dip."""
        k = len(self.stretch)
        area = self.vertex_area
        total = float(area.sum())
        got = self.region >= 0
        seg_s = np.where(got, self.stretch[np.maximum(self.region, 0), np.arange(len(self.region))], np.nan)

        def stats(values, mask):
            v = values[mask & np.isfinite(values)]
            if len(v) == 0:
                return {"max": None, "p99": None, "p95": None, "mean": None}
            return {"max": float(v.max()), "p99": float(np.percentile(v, 99)), "p95": float(np.percentile(v, 95)),
                    "mean": float(v.mean())}

        singles = []
        for i in range(k):
            m = self.reached[i]
            singles.append({"k": i + 1, "reached_area_fraction": float(area[m].sum() / max(total, 1e-300)),
                            "stretch": stats(self.stretch[i], m),
                            "segmentation_stretch_on_this_dips_surface": stats(seg_s, m)})
        best = min(range(k), key=lambda i: (singles[i]["stretch"]["max"] if singles[i]["stretch"]["max"] is not None
                                            else math.inf))
        return {"regions": self.labelling, "worst_stretch": stats(seg_s, got),
                "reached_area_fraction": float(area[got].sum() / max(total, 1e-300)),
                "region_area_fraction": [float(area[self.region == i].sum() / max(total, 1e-300)) for i in range(k)],
                "region_vertices": [int(np.count_nonzero(self.region == i)) for i in range(k)],
                "uncovered": {"vertices": int(np.count_nonzero(~got & (area > 0))),
                              "area_mm2": float(area[~got].sum()),
                              "area_fraction": float(area[~got].sum() / max(total, 1e-300))},
                "single_dips": singles,
                "best_single_dip": {"k": best + 1, "worst_stretch": singles[best]["stretch"]["max"],
                                    "reached_area_fraction": singles[best]["reached_area_fraction"],
                                    "rule": "the single dip with the smallest worst (max) stretch over the "
                                            "surface it reaches"}}


def vertex_areas(vertices: np.ndarray, faces: np.ndarray, printable: np.ndarray | None = None) -> np.ndarray:
    """(V,) mm²: a third of the area of each incident (printable) triangle."""
    a = model_io.face_areas(vertices, faces)
    if printable is not None:
        a = np.where(printable, a, 0.0)
    out = np.zeros(len(vertices))
    for c in range(3):
        np.add.at(out, faces[:, c], a / 3.0)
    return out


def vertex_regions(face_region: np.ndarray, faces: np.ndarray, face_area: np.ndarray, stretch: np.ndarray,
                   reached: np.ndarray) -> np.ndarray:
    """(V,) each vertex's direction from its triangles': the label of the largest incident
    area among the labels whose film reaches the vertex; where none of them does, the
    vertex's least-stretch direction; -1 where no direction reaches it.

    face_region (F,), faces (F,3), face_area (F,) mm², stretch (k,V) σ1, reached (k,V) bool."""
    k, nv = stretch.shape
    share = np.zeros((k, nv))
    got = face_region >= 0
    w = face_area[got] + 1e-12           # (a zero-area triangle still votes)
    for c in range(3):
        np.add.at(share, (face_region[got], faces[got, c]), w)
    share = np.where(reached, share, 0.0)
    least = np.argmin(np.where(reached, stretch, np.inf), axis=0)
    region = np.where(share.max(axis=0) > 0, np.argmax(share, axis=0), least)
    return np.where(reached.any(axis=0), region, -1)


def segment(dips: list[DipStretch], vertices: np.ndarray, faces: np.ndarray, capped: np.ndarray | None = None,
            seam_cost_mm: float = SEAM_COST_MM, min_region_area_mm2: float = MIN_REGION_AREA_MM2) -> Segmentation:
    """§3.5.1 as a labelling (sim/hydrographics/region_labelling): each triangle to a dip
    reaching it, least stretch against seam length (λ = seam_cost_mm), by alpha-expansion;
    then regions under min_region_area_mm2 merged into their best neighbour; each vertex
    to its triangles' direction (vertex_regions)."""
    S = np.stack([d.vertex_stretch for d in dips])
    reached = np.isfinite(S)
    FS = np.stack([d.face_stretch for d in dips])
    printable = None if capped is None else ~capped
    area = model_io.face_areas(vertices, faces)
    if printable is not None:
        area = np.where(printable, area, 0.0)
    pairs, length, concave = face_adjacency(vertices, faces)
    seam = seam_costs(length, concave, seam_cost_mm)
    data = data_costs(FS, area)
    freached = np.isfinite(FS)
    least = np.where(freached.any(axis=0), np.argmin(np.where(freached, FS, np.inf), axis=0), -1)
    labels, account = alpha_expansion(data, pairs, seam, init=least)
    labels, merged = merge_small_regions(labels, data, pairs, seam, area, min_region_area_mm2)
    labelling = {**region_report(labels, pairs, length, area, FS, min_region_area_mm2),
                 "islands_merged": merged, "seam_cost_mm": seam_cost_mm, "min_region_area_mm2": min_region_area_mm2,
                 "alpha_expansion": account,
                 "least_stretch_per_triangle": {key: v for key, v in region_report(
                     least, pairs, length, area, FS, min_region_area_mm2).items() if key != "per_region"}}
    return Segmentation(region=vertex_regions(labels, faces, area, S, reached), face_region=labels, stretch=S,
                        reached=reached, vertex_area=vertex_areas(vertices, faces, printable), labelling=labelling)


@dataclass
class DipPrint:
    """One direction's full run and its weighted print."""

    k: int
    direction: np.ndarray
    pose: dict
    cmyk: np.ndarray            # (rows, cols, 4) uint8, image order, 255 = full ink: w·c
    rgb: np.ndarray             # (rows, cols, 3) uint8 of the same (plain CMYK -> RGB)
    dpi: int
    info: dict


@dataclass
class MultiImmersionResult:
    inputs: MultiImmersionInputs
    report: Report
    vertices: np.ndarray        # (V,3) the model (mold_io frame)
    faces: np.ndarray
    capped: np.ndarray
    dips: list                  # DipStretch per direction
    segmentation: Segmentation
    weights: np.ndarray         # (k,V) normalised eq 3.7 weights
    distance: np.ndarray        # (k,V) mm to each region's boundary (0 inside)
    prints: list                # DipPrint per direction with a non-empty region
    colours: np.ndarray | None = None   # (V,3) model colours in [0,1] for the preview, or None


def _sub(progress: Progress, a: float, b: float, label: str = "") -> Progress:
    return lambda f, m: progress(a + (b - a) * min(max(f, 0.0), 1.0), label + m)


def _weighted_print(res, weight_v: np.ndarray, faces: np.ndarray):
    """w·c (CMYK, image order) of a full run's pixel map: c the model's colour at
    every landed pixel, w the dip's eq 3.7 weight interpolated there."""
    grid = pixel_grid(res.frame, res.inputs.dpi)
    rgb, has = pattern_colours(res.mold, res.passes[-1], grid)          # unweighted colours
    rows, cols = grid.rows, grid.cols
    w = np.zeros(rows * cols, dtype=np.float32)
    st = res.status.reshape(-1)
    li = np.flatnonzero((st == LANDED) & has)
    face = res.landed_face.reshape(-1)[li].astype(np.int64)
    bary = res.passes[-1].bary[li]
    w[li] = np.einsum("kc,kc->k", bary, weight_v[faces[face]])
    w = w.reshape(rows, cols)[::-1]                                  # image order
    cmyk = np.zeros((rows, cols, 4), dtype=np.float32)
    ink = w > 0
    cmyk[ink] = rgb_to_cmyk(rgb[ink].astype(np.float64) / 255.0).astype(np.float32) * w[ink][:, None]
    cmyk8 = np.clip(np.round(cmyk * 255.0), 0, 255).astype(np.uint8)
    rgb8 = np.full((rows, cols, 3), 255, dtype=np.uint8)
    rgb8[ink] = np.clip(np.round(cmyk_to_rgb(cmyk8[ink].astype(np.float64) / 255.0) * 255.0), 0, 255).astype(np.uint8)
    return cmyk8, rgb8, int(np.count_nonzero(ink)), float(w.max()) if w.size else 0.0


def _start_report(inp: MultiImmersionInputs) -> Report:
    """The run's Report, with the direction search's time (if the CLI ran one) as a prior stage."""
    # the search's account goes to `directions_choice` once, not again under `inputs`
    rep = Report("hydrograph-multi", {**asdict(inp), "directions_info": "see directions_choice"
                                      if inp.directions_info else None})
    search_s = (((inp.directions_info or {}).get("auto_directions") or {}).get("timings_s") or {}).get("total")
    if search_s:
        rep.prior_stage("direction_search", search_s)
    return rep


def _fast_dips(inp: MultiImmersionInputs, dirs: np.ndarray, progress: Progress, cancel) -> list[DipStretch]:
    """§3.5.1: one fast Stokes dip per direction (σ1 per model triangle and vertex)."""
    k = len(dirs)
    fast = {**inp.film_settings, **inp.fast_settings}
    # the mount grips the placed model's top: its +z, in the file's frame
    mount_up = inp.file_directions(np.array([[0.0, 0.0, 1.0]]))[0]
    dips = []
    for i, d in enumerate(dirs):
        if cancel and cancel():
            raise Cancelled("cancelled")
        dips.append(dip_stretch(inp.model_path, d, units=inp.units, scale=inp.scale, fast=True, threads=inp.threads,
                                mount_up=mount_up,
                                progress=_sub(progress, 0.25 * i / k, 0.25 * (i + 1) / k,
                                              f"dip {i + 1}/{k} (fast Stokes), "),
                                cancel=cancel, base_cut=inp.base_cut, **fast))
    return dips


def _full_dip(inp: MultiImmersionInputs, i: int, dips: list, weights_i: np.ndarray, F: np.ndarray, progress,
              cancel):
    """§3.5.2: direction i's full simulation, its pattern printed with the dip's eq 3.7 weights."""
    full = {**inp.film_settings, **inp.full_settings}
    # (the dip's pose turns the file's own frame: no --up on top of it)
    hin = HydrographInputs(model_path=inp.model_path, texture_path=inp.texture_path, units=inp.units,
                           scale=inp.scale, up="z", base_cut=inp.base_cut, pose=tuple(dips[i].pose["pose"]),
                           film_model=inp.film_model, ink_thickness=inp.ink_thickness, preview=False,
                           threads=inp.threads, simplify=False, **full)  # (the weights index the full mesh's faces)

    def colour_weight(face, bary):
        return np.einsum("kc,kc->k", np.asarray(bary), weights_i[F[np.asarray(face, dtype=np.int64)]])

    res = hydrograph(hin, progress, cancel, colour_weight=colour_weight)
    if not np.array_equal(res.mold.faces, F):
        raise InputError(inp.model_path, "the mesh loads with different triangles in this pose: multi-immersion "
                         "needs a closed model")
    return res


def _full_dips(inp: MultiImmersionInputs, dirs: np.ndarray, dips: list, seg: Segmentation, weights: np.ndarray,
               F: np.ndarray, rep: Report, progress: Progress, cancel) -> tuple[list, np.ndarray | None]:
    """Every direction with a non-empty region simulated again and printed (w·c).
    Returns (DipPrint per such direction, the model's (V,3) colours in [0,1] or None)."""
    k = len(dirs)
    prints = []
    colours = None
    live = [i for i in range(k) if np.any(seg.region == i)]
    for n, i in enumerate(live):
        if cancel and cancel():
            raise Cancelled("cancelled")
        t1 = time.perf_counter()
        with rep.stage("full_dips"):
            res = _full_dip(inp, i, dips, weights[i], F,
                            _sub(progress, 0.3 + 0.65 * n / len(live), 0.3 + 0.65 * (n + 1) / len(live),
                                 f"dip {i + 1}/{k} ({inp.film_model}), "), cancel)
        if res.mold.colour_source == "none":   # the dip's own warning, once for the whole run
            rep.warn("the model has no texture or colours: every pattern will be blank (give --texture)")
        with rep.stage("print"):
            cmyk8, rgb8, n_ink, w_max = _weighted_print(res, weights[i], F)
        if colours is None and res.mold.colour_source != "none":
            c, has = model_vertex_colours(res.mold)
            colours = np.where(has[:, None], c, 0.8)
        dip_report = res.report.finish(ok=True)
        # converged or honest: a printed dip the single-dip checks find not ok makes the whole run not ok
        for why in dip_report["not_ok"]:
            rep.not_ok(f"dip {i + 1}: {why}")
        info = full_run_info(res, dip_report, time.perf_counter() - t1, list(cmyk8.shape[:2]), n_ink)
        prints.append(DipPrint(k=i + 1, direction=dirs[i], pose=dips[i].pose, cmyk=cmyk8, rgb=rgb8,
                               dpi=res.inputs.dpi, info=info))
        del res
    return prints, colours


def multi_immersion(inputs: MultiImmersionInputs, progress: Progress | None = None,
                    cancel: Callable[[], bool] | None = None) -> MultiImmersionResult:
    """Simulate the dips, segment, blend and print. Writes nothing.

    Raises InputError (bad directions, model, options), SolverError, Cancelled."""
    progress = progress or (lambda f, m: None)
    inp = inputs
    dirs = inp.file_directions(inp.validate())
    rep = _start_report(inp)
    # the directions are in the frame after --up; the dips (and the report's per-dip directions) in the file's
    rep.set("model", {"up": model_io.resolve_up(inp.model_path, inp.up), "rotate_deg": list(inp.rotate_deg),
                      "directions_frame": "file",
                      "directions_given_in": "the placed model's frame (after --up, then --rotate)"})
    with rep.stage("load"):
        ref = load_reference(inp.model_path, inp.units, inp.scale, inp.base_cut)
    V, F, capped = ref.vertices, ref.faces, ref.capped_faces
    rep.set("mesh", {"model_vertices": len(V), "model_faces": len(F), "capped_faces": int(capped.sum())})
    record_method_operators(rep, inp.seam_width_mm)

    t0 = time.perf_counter()
    with rep.stage("fast_stokes_dips"):
        dips = _fast_dips(inp, dirs, progress, cancel)
    t_fast = time.perf_counter() - t0
    with rep.stage("segmentation"):
        seg = segment(dips, V, F, capped, inp.seam_cost_mm, inp.min_region_area_mm2)
    progress(0.27, "segmentation done")
    with rep.stage("seam_weights"):
        geo = GeodesicDistance(V, F, steiner_points_for(len(F)))
        weights, raw, dist = seam_weights(V, F, seg.region, seg.reached, inp.seam_width_mm, geo)
    progress(0.3, "seam weights done")
    summ = seg.summary()
    prints, colours = _full_dips(inp, dirs, dips, seg, weights, F, rep, progress, cancel)
    progress(0.95, "dips simulated")

    record_directions(rep, dips, prints, seg, summ, inp.directions_source, inp.directions_info)
    record_segmentation(rep, summ)
    record_blend(rep, seg, weights, geo.steiner_points, inp.seam_width_mm, inp.film_model)
    rep.update("timings_s", {"fast_stokes_total": t_fast,
                             "full_total": float(sum(p.info["runtime_s"] for p in prints))})
    record_full_run_operators(rep, prints, inp.film_model, inp.ink_thickness)
    record_coverage_warnings(rep, summ)
    return MultiImmersionResult(inputs=inp, report=rep, vertices=V, faces=F, capped=capped, dips=dips,
                                segmentation=seg, weights=weights, distance=dist, prints=prints, colours=colours)


def region_colours(res: MultiImmersionResult) -> np.ndarray:
    """(V,3) in [0,1]: each region's colour, lighter in the seam band (by the
    region's own weight), black where no direction reaches."""
    reg = res.segmentation.region
    base = REGION_COLOURS[np.maximum(reg, 0) % len(REGION_COLOURS)]
    w_own = res.weights[np.maximum(reg, 0), np.arange(len(reg))]
    c = base * w_own[:, None] + (1.0 - w_own[:, None]) * 1.0
    c = 0.15 + 0.85 * c
    c[reg < 0] = 0.0
    return c


def write_multi_immersion_outputs(res: MultiImmersionResult, out_dir, progress: Progress | None = None) -> dict:
    """pattern_K.png, pattern_K_cmyk.tif, pose_K.json, segmentation.ply,
    segmentation.png, preview.png, report.json into out_dir, atomically."""
    progress = progress or (lambda f, m: None)
    rep = res.report
    files = []
    k = len(res.dips)
    with atomic_output_dir(out_dir) as tmp:
        with rep.stage("write"):
            for i, ds in enumerate(res.dips):
                (tmp / f"pose_{i + 1}.json").write_text(json.dumps(ds.pose, indent=2))
                files.append(f"pose_{i + 1}.json")
            for p in res.prints:
                pattern_image.write_pattern_png(tmp / f"pattern_{p.k}.png", p.rgb, p.dpi)
                pattern_image.write_pattern_tiff_cmyk(tmp / f"pattern_{p.k}_cmyk.tif", p.cmyk, p.dpi)
                files += [f"pattern_{p.k}.png", f"pattern_{p.k}_cmyk.tif"]
            seg = res.segmentation
            fields = {"region": seg.region.astype(np.float64) + 1.0,   # 1-based K, 0 = not reached
                      "reached": seg.region >= 0}
            for i in range(k):
                fields[f"weight_{i + 1}"] = res.weights[i]
                fields[f"stretch_{i + 1}"] = np.nan_to_num(seg.stretch[i], nan=-1.0)
                fields[f"seam_distance_{i + 1}_mm"] = np.where(np.isfinite(res.distance[i]), res.distance[i], -1.0)
            write_ply(tmp / "segmentation.ply", res.vertices, res.faces, fields)
            files.append("segmentation.ply")
        rep.set("segmentation_ply_fields", {
            "region": "1-based direction K of least stretch, 0 where no direction reaches the vertex",
            "reached": "1 where some direction reaches it", "weight_K": "eq 3.7 weight of dip K (normalised)",
            "stretch_K": "σ1 of dip K (fast Stokes), -1 where not reached",
            "seam_distance_K_mm": "geodesic distance to region K's boundary (0 inside, -1 unreached)"})
        if res.inputs.preview:
            with rep.stage("preview"):
                try:
                    # the model as placed, the directions as given (relative to it)
                    placed = res.vertices @ res.inputs.to_placed().T
                    lines, labels = atlas_title(rep.data, k, res.inputs.seam_width_mm, res.inputs.unit_directions())
                    legend = [(REGION_COLOURS[i % len(REGION_COLOURS)], labels[i]) for i in range(k)]
                    legend.append((np.zeros(3), "unreached"))
                    write_atlas(tmp / "segmentation.png", placed, res.faces, region_colours(res), lines, legend)
                    files.append("segmentation.png")
                    col = res.colours if res.colours is not None else np.full((len(res.vertices), 3), 0.8)
                    col = np.where((res.segmentation.region >= 0)[:, None], col, 0.0)
                    render_mesh_preview(tmp / "preview.png", placed, res.faces, col, size=(800, 600))
                    files.append("preview.png")
                    # auto-directions hook (sim/hydrographics/auto_directions.py): the surface no candidate direction reaches
                    auto = (res.inputs.directions_info or {}).get("auto_directions")
                    if auto:
                        write_unreachable_map(tmp / "unreachable.png", placed, res.faces, auto)
                        files.append("unreachable.png")
                except Exception as exc:  # no OpenGL context: the run itself is fine
                    rep.warn(f"segmentation.png/preview.png not written: {' '.join(str(exc).split())[:200]}")
        rep.set("files", files + ["report.json"])
        data = rep.finish(ok=True)
        (tmp / "report.json").write_text(rep.to_json())
    progress(1.0, "done")
    return data


def run_multi_immersion(inputs: MultiImmersionInputs, out_dir, progress: Progress | None = None,
                        cancel: Callable[[], bool] | None = None) -> dict:
    """Simulate, segment, blend and write DIR (see write_multi_immersion_outputs); returns the report."""
    res = multi_immersion(inputs, progress, cancel)
    return write_multi_immersion_outputs(res, out_dir, progress)
