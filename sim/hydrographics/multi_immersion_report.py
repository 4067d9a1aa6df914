"""The report of a multi-immersion run (thesis §3.5): which steps ran and why,
the per-direction account, the segmentation against the best single dip, the
seam blend, the warnings, and the title of segmentation.png.

Only turns results into report entries and prose: every number here was
computed by sim/hydrographics/multi_immersion.py (the dips, the segmentation,
the weights); nothing here simulates.
"""
from __future__ import annotations

import numpy as np

from fabsim.sim.hydrographics.dip_stretch import TEAR_STRETCH
from fabsim.sim.report import Report


def direction_text(d) -> str:
    """'(dx, dy, dz)' to 3 significant digits."""
    return "(" + ", ".join(f"{x:.3g}" for x in np.asarray(d).reshape(-1)) + ")"


def stretch_stats(v) -> dict:
    """max, mean, p95 of the finite values of v (None each when there are none)."""
    v = np.asarray(v)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return {"max": None, "mean": None, "p95": None}
    return {"max": float(v.max()), "mean": float(v.mean()), "p95": float(np.percentile(v, 95))}


def record_method_operators(rep: Report, seam_width_mm: float) -> None:
    """The steps every multi-immersion run takes (§3.5.1, eq 3.7)."""
    rep.operator("stokes_stretch_per_direction", True, "§3.5.1: a fast Stokes dip per direction (dip_stretch, "
                 "coarse settings), σ1 of the film->surface Jacobian per model triangle (eq 3.6), per vertex the "
                 "mean over incident triangles")
    rep.operator("least_stretch_segmentation", True, "§3.5.1 as a labelling of the triangles: stretch-area "
                 "a·(σ1 − 1) of the dip printing each (inf where its film does not land) plus --seam-cost × seam "
                 "length (cheaper on concave creases), minimised by alpha-expansion (scipy max-flow); regions under "
                 "--min-region-area merged into their best neighbour; each vertex to its triangles' direction "
                 "(sim/hydrographics/region_labelling, region_islands)")
    rep.operator("seam_weights", True, f"eq 3.7: geodesic (Steiner-point Dijkstra) distance to each region's boundary, "
                 f"H = {seam_width_mm:g} mm, normalised over the directions")


def record_directions(rep: Report, dips: list, prints: list, seg, summ: dict, directions_source: str | None,
                      directions_info: dict | None) -> None:
    """`directions` (per dip: its fast run, region, full run, files), a warning per
    direction whose region is empty, and `directions_choice` (where they came from)."""
    per = []
    for i, ds in enumerate(dips):
        pr = next((p for p in prints if p.k == i + 1), None)
        per.append({"k": i + 1, "direction_model": ds.direction.tolist(), "pose": ds.pose,
                    "fast_stokes": {"runtime_s": ds.runtime_s,
                                    "reached_area_fraction": summ["single_dips"][i]["reached_area_fraction"],
                                    "vertex_stretch": summ["single_dips"][i]["stretch"],
                                    "settings": {key: ds.report["inputs"][key] for key in
                                                 ("dpi", "track_spacing_mm", "depth_step_mm", "contour_edge_mm",
                                                  "film_model")}},
                    "region": {"vertices": summ["region_vertices"][i],
                               "area_fraction": summ["region_area_fraction"][i],
                               "area_mm2": summ["region_area_fraction"][i] * float(seg.vertex_area.sum())},
                    "stretch_in_region": stretch_stats(ds.vertex_stretch[seg.region == i]),
                    "full": pr.info if pr else None,
                    "files": ([f"pattern_{i + 1}.png", f"pattern_{i + 1}_cmyk.tif", f"pose_{i + 1}.json"]
                              if pr else [f"pose_{i + 1}.json"])})
        if pr is None:
            rep.warn(f"direction {i + 1} {direction_text(ds.direction)} is nowhere the least-stretch one: its region "
                     "is empty, no pattern (skip that dip)")
    rep.set("directions", per)
    rep.set("directions_choice", {"source": directions_source or "--directions",
                                  "dip_order": "as given (K = 1 is dipped first)", **(directions_info or {})})


def record_segmentation(rep: Report, summ: dict) -> None:
    """`segmentation`: the segmentation's summary set against the best single dip."""
    seg_rep = dict(summ)
    b = summ["single_dips"][summ["best_single_dip"]["k"] - 1]
    seg_rep["worst_stretch_vs_best_single_dip"] = {
        "segmentation_max": summ["worst_stretch"]["max"],
        "best_single_dip_max": summ["best_single_dip"]["worst_stretch"],
        "best_single_dip_k": summ["best_single_dip"]["k"],
        "segmentation_p95": summ["worst_stretch"]["p95"], "best_single_dip_p95": b["stretch"]["p95"],
        "segmentation_reached_area_fraction": summ["reached_area_fraction"],
        "best_single_dip_reached_area_fraction": b["reached_area_fraction"],
        "note": f"σ1 saturates near the tear threshold ({TEAR_STRETCH:g}) where the film tears: the p95 tells "
                "the dips apart where the max cannot"}
    seg_rep["definition"] = ("per vertex σ1 of the direction it is assigned to (fast Stokes, eq 3.6); 'reached' = "
                             "the film of some given direction lands on an incident triangle; uncovered = "
                             "printable surface no given direction reaches (black in segmentation.png)")
    rep.set("segmentation", seg_rep)


def record_blend(rep: Report, seg, weights: np.ndarray, steiner_points: int, seam_width_mm: float,
                 film_model: str) -> None:
    """`blend`: the eq 3.7 seam weights (their sum's deviation from 1, the band) and the colour rule."""
    got = seg.region >= 0
    wsum = weights.sum(axis=0)
    band = got & (weights.max(axis=0) < 1.0 - 1e-9)
    rep.set("blend", {"seam_width_mm": seam_width_mm,
                      "geodesic_distance": f"Dijkstra on the Steiner-point graph ({steiner_points} points per "
                                           "edge, straight segments inside each triangle) from each region's "
                                           "boundary through the midpoints of mixed edges (sim/seam_weights)",
                      "weight_sum_max_deviation": float(np.abs(wsum[got] - 1.0).max()) if got.any() else None,
                      "band_vertices": int(band.sum()),
                      "band_area_fraction": float(seg.vertex_area[band].sum() / max(seg.vertex_area.sum(), 1e-300)),
                      "colour": "printed CMYK = w·c + (1 - w)·white, white = (0,0,0,0): ink scaled by w; plain "
                                "RGB -> CMYK (K = 1 - max(R,G,B)), no ICC profile",
                      "ink_thickness": "the viscous pass' ink thickness (§3.3.4) is that of the dip's own weighted "
                                       "print (no ink where w = 0)" if film_model != "stokes" else None})


def record_full_run_operators(rep: Report, prints: list, film_model: str, ink_thickness: bool) -> None:
    """The steps of the full runs (§3.5.2) and what the pipeline leaves out."""
    used = {p.info["film_model_used"] for p in prints}
    rep.operator("full_dip_per_direction", bool(prints), f"§3.5.2: each direction again with --film-model "
                 f"{film_model} (used: {', '.join(sorted(used)) or '-'})")
    if film_model != "stokes":
        rep.operator("ink_thickness", ink_thickness, "§3.3.4 per dip from its own weighted print" if
                     ink_thickness else "--no-ink-thickness: uniform film in the viscous passes")
    if film_model == "stokes":
        rep.operator("viscous_sheet", False, "--film-model stokes: the fast model for the full runs too (the thesis "
                     "runs the viscous sheet with ink thickness there)")


def record_coverage_warnings(rep: Report, summ: dict) -> None:
    """Surface no direction reaches; a segmentation no better than one dip."""
    if summ["uncovered"]["area_fraction"] > 0.0:
        rep.warn(f"{100 * summ['uncovered']['area_fraction']:.1f} % of the surface ({summ['uncovered']['vertices']} "
                 "vertices) is reached by none of the directions: it stays uncoloured (black in segmentation.png)")
    regions = summ.get("regions") or {}
    if regions.get("islands"):
        rep.warn(f"{regions['islands']} region(s) ({regions['island_area_mm2']:.1f} mm², "
                 f"{regions['islands_next_to_unreached']} of them next to unreached surface) stay under "
                 f"--min-region-area {regions['min_region_area_mm2']:g} mm²: only their own dip's film reaches "
                 "all of them")
    best = summ["best_single_dip"]
    if summ["worst_stretch"]["max"] is not None and best["worst_stretch"] is not None \
            and summ["worst_stretch"]["max"] >= best["worst_stretch"]:
        rep.warn(f"the segmentation's worst stretch {summ['worst_stretch']['max']:.2f} is not below the best single "
                 f"dip's ({best['worst_stretch']:.2f}, direction {best['k']}), over a surface "
                 f"{100 * summ['reached_area_fraction']:.0f} % vs {100 * best['reached_area_fraction']:.0f} %")


def full_run_info(res, report: dict, runtime_s: float, pattern_pixels: list, pixels_with_ink: int) -> dict:
    """What `directions[k].full` keeps of one full run's report."""
    return {"film_model_used": res.film_model_used, "runtime_s": runtime_s, "ok": report["ok"],
            "not_ok": report["not_ok"],
            "coverage_fraction": report["coverage"]["fraction"], "stretch": report.get("stretch"),
            "ink": report.get("ink"), "pixels_with_ink": pixels_with_ink, "pattern_pixels": pattern_pixels,
            "warnings": report.get("warnings", []), "timings_s": report.get("timings_s"),
            "error": report.get("error"), "dpi": res.inputs.dpi}


def regions_text(regions: dict | None) -> str:
    """One line of the segmentation's figures (the report's `segmentation.regions`) for
    segmentation.png and the GUI; '' for a report without them (an older run). Plain
    ASCII units: the atlas' font has no σ or ²."""
    if not isinstance(regions, dict) or "regions" not in regions:
        return ""
    worst = [r.get("worst_stretch") for r in regions.get("per_region", []) if r.get("area_mm2", 0.0)
             >= regions.get("min_region_area_mm2", 0.0)]
    return (f"{regions['regions'] - regions['islands']} regions + {regions['islands']} islands "
            f"({regions.get('island_area_mm2', 0.0):.0f} mm^2), seam {regions['seam_length_mm']:.0f} mm "
            f"(per-triangle rule: {regions['least_stretch_per_triangle']['regions']} regions, "
            f"{regions['least_stretch_per_triangle']['seam_length_mm']:.0f} mm); worst stretch per region "
            f"{' / '.join(_num(w) for w in worst) or '-'}; unreached {regions['unreached_area_mm2']:.0f} mm^2")


def _num(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def atlas_title(report: dict, n_dips: int, seam_width_mm: float, directions: list) -> tuple[list, list]:
    """segmentation.png's title lines and legend from the finished `segmentation` section."""
    summ = report["segmentation"]
    cmp_ = summ["worst_stretch_vs_best_single_dip"]
    lines = [f"{n_dips} dips, seam H = {seam_width_mm:g} mm; stretch max / p95 "
             f"{_num(cmp_['segmentation_max'])} / {_num(cmp_['segmentation_p95'])} vs best single dip "
             f"(K={cmp_['best_single_dip_k']}) {_num(cmp_['best_single_dip_max'])} / "
             f"{_num(cmp_['best_single_dip_p95'])}",
             f"reached {100 * summ['reached_area_fraction']:.1f} %, unreached "
             f"{100 * summ['uncovered']['area_fraction']:.1f} % (black); lighter = seam band"]
    if regions_text(summ.get("regions")):
        lines.append(regions_text(summ.get("regions")))
    return lines, [f"K={i + 1} {direction_text(d)}" for i, d in enumerate(directions)]
