"""Multi-immersion benchmark points for `fabsim bench` (error against run time).

Cases (bench.json schema in sim/bench/runner.py):

- ``dip_stretch_resolution``: the fast per-direction stretch (sim/dip_stretch,
  Stokes, eq 3.6 per model triangle) of the cow dipped in one tilted direction
  at a few resolutions (printer dpi, and h = lattice spacing = depth step = Γs
  edge; among them dip_stretch's SEARCH_SETTINGS and FAST_SETTINGS) against the
  finest of them (quick: 100 dpi, 0.5 mm) or the default-setting run (full: 300
  dpi, 0.5 mm lattice and depth step, 1 mm Γs); error = area-weighted mean |σ1 − σ1_ref| over the
  triangles both runs cover (details: p95, max, coverage difference).
- ``auto_search``: `choose_directions` on the cow for N = 1, 2, 3: run time of
  the whole search (candidate runs + subset search), "error" = the chosen
  set's worst per-face stretch σ1 (the objective: lower is better), beside the
  axis-aligned hand choice and the best single dip evaluated the same way.
  The default search (24-point spiral + 5 hand directions = 29 candidates at
  SEARCH_SETTINGS, no refinement). Quick: one evaluation shared by the three
  N (the N = 3 point is the whole default search: the ≤ 60 s claim); full: each
  N its own search, plus N = 3 with one round of local refinement (what it
  buys and costs) and N = 3 searched at FAST_SETTINGS (what the coarser search
  settings cost in the choice).

- ``segmentation_real_models``: Spot and Bob as users bring them (Y-up files,
  `--up y`, 60 mm largest extent, standing upright), three dips
  SEGMENTATION_DIRECTIONS (placed frame) at FAST_SETTINGS, segmented by §3.5.1's
  per-triangle least-stretch rule (λ = 0, no minimum area) and by the graph-cut
  labelling at the defaults (sim/hydrographics/region_labelling); run time = the
  three fast dips + the segmentation, "error" = total seam length (mm); details:
  regions, islands (count, area, next to unreached surface), area-weighted mean
  and p95 σ1 of the printing dip.

The cow: resources/models/spot turned from its file's y-up to z-up (the
mount holds the model from +z: hung by its back, feet first), scaled to
~100 mm (SCALE).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from fabsim.resources import model_path
from fabsim.sim.bench.tables import bench_setup, fmt_secs, generic_markdown, run_parts
from fabsim.sim.hydrographics.auto_directions import area_quantile, auto_report, choose_directions, printable_face_areas, select, subset_stats
from fabsim.sim import model_io
from fabsim.sim.hydrographics.dip_stretch import dip_stretch, load_reference
from fabsim.sim.hydrographics.inputs import MultiImmersionInputs
from fabsim.sim.hydrographics.multi_immersion import segment
from fabsim.sim.hydrographics.region_islands import region_report
from fabsim.sim.hydrographics.region_labelling import face_adjacency, MIN_REGION_AREA_MM2, SEAM_COST_MM

PIPELINE = "multi_immersion"
Progress = Callable[[float, str], None]
SCALE = 60.0                    # the cow file is ~1.7 units long: ~100 mm
SWEEP_DIRECTION = (0.4, -0.3, -0.866)   # a generic tilted dip for the resolution sweep
# segmentation_real_models: the bundled Y-up models stood upright at 60 mm, dipped from three sides
SEGMENTATION_MODELS = {"spot": ("spot", "spot_triangulated.obj"), "bob": ("bob", "bob_tri.obj")}
SEGMENTATION_SIZE_MM = 60.0
SEGMENTATION_DIRECTIONS = ((1.0, 0.0, -1.0), (-1.0, 0.0, -1.0), (0.0, 1.0, -1.0))


@dataclass
class BenchConfig:
    model: str | None = None                 # None: the upright cow (written to the scene folder)
    scale: float = SCALE
    sweep_direction: tuple = SWEEP_DIRECTION
    # (label, dpi, h): h = lattice spacing = depth step = Γs edge (mm); the named ones are dip_stretch's
    sweep_levels: tuple = (("3 mm, 25 dpi", 25, 3.0), ("SEARCH_SETTINGS: 1.5 mm, 25 dpi", 25, 1.5),
                           ("FAST_SETTINGS: 1 mm, 50 dpi", 50, 1.0), ("0.5 mm, 100 dpi", 100, 0.5))
    sweep_reference_default: bool = False    # True: the reference is dip_stretch(fast=False) (default settings)
    auto_ns: tuple = (1, 2, 3)
    spiral_count: int = 24                   # candidate spiral (auto_directions.SPIRAL_COUNT)
    refine: int = 0                          # local refinement rounds
    refined_point: bool = False              # also the largest N with one refinement round (what it buys)
    fast_settings_point: bool = False        # also the largest N searched at FAST_SETTINGS (what SEARCH_ costs)
    shared_evaluation: bool = True           # quick: evaluate the candidates once for every N
    dip_overrides: dict = field(default_factory=dict)
    # segmentation_real_models: ((name, model file), ...); None: the bundled SEGMENTATION_MODELS
    segmentation_models: tuple | None = None


QUICK = BenchConfig()
FULL = BenchConfig(sweep_reference_default=True, shared_evaluation=False, refined_point=True,
                   fast_settings_point=True)


def _point(case, title, label, params, runtime, error, kind, reference, details):
    return {"pipeline": PIPELINE, "case": case, "case_title": title, "label": label, "parameters": params,
            "runtime_s": float(runtime), "error": None if error is None else float(error), "error_kind": kind,
            "reference": reference, "details": details}


def upright_cow(path: Path) -> Path:
    """The bundled cow with its file's y-up turned to z-up (a rotation: x, y, z -> x, -z, y)."""
    import trimesh

    m = trimesh.load(str(model_path("spot", "spot_triangulated.obj")), force="mesh", process=False)
    v = np.asarray(m.vertices)
    trimesh.Trimesh(np.c_[v[:, 0], -v[:, 2], v[:, 1]], np.asarray(m.faces), process=False).export(str(path))
    return path


def stretch_difference(a, b, area: np.ndarray) -> dict:
    """σ1 of DipStretch a against b on the triangles both cover (area-weighted)."""
    both = a.face_covered & b.face_covered & np.isfinite(a.face_stretch) & np.isfinite(b.face_stretch) & (area > 0)
    d = np.abs(a.face_stretch[both] - b.face_stretch[both])
    w = area[both]
    tot = float(area[area > 0].sum())
    if not both.any():
        return {"mean_abs": None, "faces": 0}

    return {"mean_abs": float(np.sum(d * w) / np.sum(w)), "p95_abs": area_quantile(d, w, 0.95),
            "max_abs": float(d.max()),
            "mean_relative": float(np.sum(d / b.face_stretch[both] * w) / np.sum(w)),
            "faces": int(both.sum()),
            "coverage": float(area[a.face_covered].sum() / tot),
            "coverage_reference": float(area[b.face_covered].sum() / tot),
            "covered_differently_area_fraction": float(area[a.face_covered ^ b.face_covered].sum() / tot)}


def _dip_details(ds, threads) -> dict:
    rep = ds.report
    t = {k: v for k, v in rep.get("timings_s", {}).items() if k != "simulation_loop"}
    return {"timings_s": t, "threads": threads, "film_triangles": rep.get("mesh", {}).get("film_triangles"),
            "steps": rep.get("dip", {}).get("steps"), "pixels": rep.get("mesh", {}).get("pixels")}


def _sweep(cfg: BenchConfig, model: str, threads, progress) -> list[dict]:
    area, _ = printable_face_areas(model, "mm", cfg.scale)
    runs = []
    levels = list(cfg.sweep_levels)
    n = len(levels) + int(cfg.sweep_reference_default)
    for i, (label, dpi, h) in enumerate(levels):
        ov = {"track_spacing_mm": h, "depth_step_mm": h, "contour_edge_mm": h, "dpi": dpi, **cfg.dip_overrides}
        t0 = time.perf_counter()
        ds = dip_stretch(model, cfg.sweep_direction, scale=cfg.scale, fast=True, threads=threads, **ov)
        runs.append((label, {"h_mm": h, "dpi": dpi, "fast": True}, ds, time.perf_counter() - t0))
        progress((i + 1) / n, f"stretch at {label}: {runs[-1][3]:.1f} s")
    if cfg.sweep_reference_default:
        t0 = time.perf_counter()
        ds = dip_stretch(model, cfg.sweep_direction, scale=cfg.scale, fast=False, threads=threads,
                         **cfg.dip_overrides)
        runs.append(("default settings: 300 dpi, 0.5 mm lattice and depth step, 1 mm Γs",
                     {"fast": False, "h_mm": 0.5, "dpi": 300}, ds, time.perf_counter() - t0))
        progress(1.0, f"stretch at default settings: {runs[-1][3]:.1f} s")
    ref_label, _, ref, _ = runs[-1]
    pts = []
    for k, (label, params, ds, rt) in enumerate(runs):
        last = k + 1 == len(runs)
        diff = None if last else stretch_difference(ds, ref, area)
        det = _dip_details(ds, threads)
        det["difference_vs_reference"] = diff
        det["coverage"] = float(area[ds.face_covered].sum() / area[area > 0].sum())
        det["worst_stretch"] = float(np.nanmax(ds.face_stretch)) if np.isfinite(ds.face_stretch).any() else None
        pts.append(_point("dip_stretch_resolution", "Fast per-direction stretch σ1 per model triangle (cow, one tilted "
                          "dip): difference against the finest run", label,
                          {**params, "direction": list(cfg.sweep_direction)}, rt,
                          None if diff is None else diff["mean_abs"],
                          "area-weighted mean |σ1 − σ1_ref| over triangles both cover", f"{ref_label} run", det))
    return pts


def _auto_point(cfg, n, choice_report, runtime, shared_eval_s, threads, search_s, refine=None, settings="search"):
    r = choice_report
    refine = cfg.refine if refine is None else refine
    ch, single, hand = r["chosen"], r["best_single_dip"], r["hand_choice"]
    det = {"timings_s": {"evaluate_candidates": shared_eval_s if shared_eval_s is not None
                         else r["timings_s"]["evaluate_candidates"],
                         "refinement_runs": r["timings_s"].get("refinement_runs", 0.0), "search": search_s},
           "threads": threads, "candidates": len(r["candidates"]), "runs": r.get("runs", len(r["candidates"])),
           "chosen": [d["label"] for d in ch["dips"]],
           "chosen_directions": [d["direction"] for d in ch["dips"]],
           "coverage": ch["coverage"], "worst_stretch": ch["worst_stretch"], "p99_stretch": ch["p99_stretch"],
           "mean_stretch": ch["mean_stretch"],
           "best_single": {k: single[k] for k in ("labels", "coverage", "worst_stretch", "p99_stretch",
                                                  "mean_stretch")},
           "hand_choice": None if hand is None else {k: hand[k] for k in ("labels", "coverage", "worst_stretch",
                                                                            "p99_stretch", "mean_stretch")},
           "unreachable_area_fraction": r["unreachable"]["area_fraction"],
           "coverage_slack": r["coverage_slack"], "refinement": r.get("refinement", {}).get("rounds"),
           "order_rewet_fraction": r["order"]["rewet_fraction"],
           "shared_evaluation": shared_eval_s is not None, "target_s": 60.0 if n == 3 else None}
    return _point("auto_search", "Automatic directions on the cow: search time and the chosen set's worst stretch",
                  f"N = {n}" + (f", {refine} refinement round{'s' if refine > 1 else ''}" if refine else "")
                  + (", FAST_SETTINGS" if settings == "fast" else ""),
                  {"n": n, "spiral_count": cfg.spiral_count, "refine": refine, "settings": settings}, runtime,
                  ch["worst_stretch"], "worst per-face σ1 of the chosen set (the objective; lower is better)",
                  "hand choice (axis-aligned) and best single dip, same runs", det)


def _auto(cfg: BenchConfig, model: str, threads, progress) -> list[dict]:
    ns = list(cfg.auto_ns)
    pts = []
    if cfg.shared_evaluation:
        big = max(ns)
        t0 = time.perf_counter()
        ch = choose_directions(model, big, candidates=cfg.spiral_count, scale=cfg.scale, threads=threads,
                               refine=cfg.refine, progress=lambda f, m: progress(0.9 * f, m), **cfg.dip_overrides)
        rt = time.perf_counter() - t0
        ev = ch.report["timings_s"]["evaluate_candidates"] + ch.report["timings_s"].get("refinement_runs", 0.0)
        for n in ns:
            if n == big:
                pts.append(_auto_point(cfg, n, ch.report, rt, None, threads, ch.report["timings_s"]["search"]))
                continue

            t = time.perf_counter()
            hand = [i for i, s in enumerate(ch.report["candidates"]) if s["source"] == "axis"]
            c = select(ch.stretch, ch.covered, ch.face_area, n, hand_rows=hand)
            rep = auto_report(ch.candidates, ch.labels, ch.stretch, ch.covered, ch.face_area, c,
                              [d["runtime_s"] for d in ch.report["candidates"]], [])
            ts = time.perf_counter() - t
            rep["timings_s"] = {"evaluate_candidates": ev, "search": ts}
            pts.append(_auto_point(cfg, n, rep, ev + ts, ev, threads, ts))
        progress(1.0, "auto directions done")
    else:
        for j, n in enumerate(ns):
            t0 = time.perf_counter()
            ch = choose_directions(model, n, candidates=cfg.spiral_count, scale=cfg.scale, threads=threads,
                                   refine=cfg.refine,
                                   progress=lambda f, m, j=j: progress((j + f) / len(ns), f"N = {ns[j]}: {m}"),
                                   **cfg.dip_overrides)
            pts.append(_auto_point(cfg, n, ch.report, time.perf_counter() - t0, None, threads,
                                   ch.report["timings_s"]["search"]))
    pts.sort(key=lambda p: p["parameters"]["n"])
    if cfg.refined_point:
        n = max(ns)
        t0 = time.perf_counter()
        ch = choose_directions(model, n, candidates=cfg.spiral_count, scale=cfg.scale, threads=threads,
                               refine=cfg.refine + 1, progress=lambda f, m: progress(f, f"N = {n} refined: {m}"),
                               **cfg.dip_overrides)
        pts.append(_auto_point(cfg, n, ch.report, time.perf_counter() - t0, None, threads,
                               ch.report["timings_s"]["search"], refine=cfg.refine + 1))
    if cfg.fast_settings_point:
        # the same candidates at the pipeline's FAST_SETTINGS: does the coarser search pick a worse set?
        n = max(ns)
        base = next(p for p in pts if p["parameters"]["n"] == n and p["parameters"]["refine"] == cfg.refine)
        t0 = time.perf_counter()
        ch = choose_directions(model, n, candidates=cfg.spiral_count, scale=cfg.scale, threads=threads,
                               refine=cfg.refine, settings="fast",
                               progress=lambda f, m: progress(f, f"N = {n} at FAST_SETTINGS: {m}"), **cfg.dip_overrides)
        p = _auto_point(cfg, n, ch.report, time.perf_counter() - t0, None, threads, ch.report["timings_s"]["search"],
                        settings="fast")
        idx = [ch.labels.index(lab) for lab in base["details"]["chosen"]] if all(
            lab in ch.labels for lab in base["details"]["chosen"]) else None
        if idx is not None:
            st = subset_stats(ch.stretch, ch.face_area, ch.reachable, idx, ch.covered)
            st.pop("_region")
            p["details"]["search_settings_choice_at_fast_settings"] = {"labels": base["details"]["chosen"], **st}
        pts.append(p)
    return pts


def _printed_stretch(labels: np.ndarray, face_stretch: np.ndarray, area: np.ndarray) -> tuple[float, float]:
    """Area-weighted mean and p95 of σ1 of the dip printing each triangle."""
    got = labels >= 0
    s, a = face_stretch[labels[got], np.flatnonzero(got)], area[got]
    o = np.argsort(s)
    return float(np.sum(a * s) / a.sum()), float(s[o][np.searchsorted(np.cumsum(a[o]) / a.sum(), 0.95)])


def _segmentation(cfg: BenchConfig, threads, progress) -> list[dict]:
    """segmentation_real_models (module doc): both rules on the same three fast dips per model."""
    pts = []
    models = cfg.segmentation_models or tuple((name, str(model_path(*parts)))
                                              for name, parts in SEGMENTATION_MODELS.items())
    for n, (name, path) in enumerate(models):
        raw, _ = model_io.read_raw_mesh(path)
        scale = SEGMENTATION_SIZE_MM / float(np.ptp(raw, axis=0).max())
        inp = MultiImmersionInputs(model_path=path, directions=[list(d) for d in SEGMENTATION_DIRECTIONS], up="y",
                                   scale=scale)
        mount_up = inp.file_directions(np.array([[0.0, 0.0, 1.0]]))[0]
        t0 = time.perf_counter()
        dips = [dip_stretch(path, d, scale=scale, fast=True, threads=threads, mount_up=mount_up, **cfg.dip_overrides)
                for d in inp.file_directions(inp.validate())]
        t_dips = time.perf_counter() - t0
        progress((n + 0.5) / len(models), f"{name}: three fast dips {t_dips:.1f} s")
        ref = load_reference(path, "mm", scale)
        area = np.where(ref.capped_faces, 0.0, model_io.face_areas(ref.vertices, ref.faces))
        fs = np.stack([d.face_stretch for d in dips])
        pairs, length, _ = face_adjacency(ref.vertices, ref.faces)
        for label, lam, min_area in (("per-triangle least stretch (§3.5.1)", 0.0, 0.0),
                                     (f"graph cut λ = {SEAM_COST_MM:g} mm, min {MIN_REGION_AREA_MM2:g} mm²",
                                      SEAM_COST_MM, MIN_REGION_AREA_MM2)):
            t1 = time.perf_counter()
            seg = segment(dips, ref.vertices, ref.faces, ref.capped_faces, lam, min_area)
            t_seg = time.perf_counter() - t1
            # islands against the default minimum area in both rows (the per-triangle rule has none)
            lab = {**seg.labelling, **region_report(seg.face_region, pairs, length, area, fs, MIN_REGION_AREA_MM2)}
            mean, p95 = _printed_stretch(seg.face_region, fs, area)
            det = {"regions": lab["regions"], "islands": lab["islands"], "island_area_mm2": lab["island_area_mm2"],
                   "islands_next_to_unreached": lab["islands_next_to_unreached"],
                   "islands_merged": lab["islands_merged"], "unreached_area_mm2": lab["unreached_area_mm2"],
                   "mean_stretch": mean, "p95_stretch": p95, "faces": len(ref.faces), "threads": threads,
                   "timings_s": {"fast_dips": t_dips, "segmentation": t_seg}}
            pts.append(_point("segmentation_real_models", "Segmentation of three upright dips (60 mm, --up y): "
                              "total seam length", f"{name}: {label}",
                              {"model": name, "seam_cost_mm": lam, "min_region_area_mm2": min_area,
                               "directions": [list(d) for d in SEGMENTATION_DIRECTIONS]},
                              t_dips + t_seg, lab["seam_length_mm"], "total seam length (mm)",
                              "the same dips' per-triangle rule (the other row)", det))
        progress((n + 1) / len(models), f"{name}: segmented")
    return pts


def run(quick: bool, scene_dir: Path, threads: int | None, progress: Progress | None = None,
        config: BenchConfig | None = None) -> list[dict]:
    """The multi-immersion points (bench.json schema, sim/bench/runner.py)."""
    progress, cfg, threads = bench_setup(quick, threads, progress, config, QUICK, FULL)
    model = cfg.model or str(upright_cow(Path(scene_dir) / "spot_upright.obj"))
    parts = [("dip stretch resolution", lambda p: _sweep(cfg, model, threads, p)),
             ("auto directions", lambda p: _auto(cfg, model, threads, p)),
             ("segmentation of real models", lambda p: _segmentation(cfg, threads, p))]
    return run_parts(parts, progress, "multi-immersion done")


def markdown(points: list[dict]) -> str:
    """The generic tables plus the search's comparison with the hand choice and the best single dip."""
    out = [generic_markdown(points)]
    sw = [p for p in points if p["case"] == "dip_stretch_resolution" and p["details"]["difference_vs_reference"]]
    if sw:
        out += ["", "Per-direction stretch against the reference run:", "",
                "| run | run time (s) | mean abs Δσ1 | p95 | max | mean relative | coverage (ref) |",
                "|---|---|---|---|---|---|---|"]
        for p in sw:
            d = p["details"]["difference_vs_reference"]
            out.append(f"| {p['label']} | {fmt_secs(p['runtime_s'])} | {d['mean_abs']:.3f} | {d['p95_abs']:.3f} | "
                       f"{d['max_abs']:.2f} | {100 * d['mean_relative']:.1f} % | {100 * d['coverage']:.1f} % "
                       f"({100 * d['coverage_reference']:.1f} %) |")
    sg = [p for p in points if p["case"] == "segmentation_real_models"]
    if sg:
        out += ["", "Segmentation of three upright dips (islands: count / area / next to unreached surface):", "",
                "| run | dips + segmentation (s) | regions | islands | seam (mm) | mean σ1 | p95 σ1 |",
                "|---|---|---|---|---|---|---|"]
        for p in sg:
            d = p["details"]
            out.append(f"| {p['label']} | {fmt_secs(d['timings_s']['fast_dips'])} + "
                       f"{fmt_secs(d['timings_s']['segmentation'])} | {d['regions']} | {d['islands']} / "
                       f"{d['island_area_mm2']:.0f} mm² / {d['islands_next_to_unreached']} | {p['error']:.0f} | "
                       f"{d['mean_stretch']:.3f} | {d['p95_stretch']:.2f} |")
    au = [p for p in points if p["case"] == "auto_search"]
    if au:
        out += ["", "Automatic directions (coverage of the reachable surface; σ1 worst / p99 / mean):", "",
                "| run | search (s) | chosen | coverage | σ1 | hand choice | hand coverage | hand σ1 | best single σ1 |",
                "|---|---|---|---|---|---|---|---|---|"]
        for p in au:
            d = p["details"]
            h, s = d["hand_choice"], d["best_single"]

            def trio(x):
                return f"{x['worst_stretch']:.2f} / {x['p99_stretch']:.2f} / {x['mean_stretch']:.2f}"

            hand = (f"{', '.join(h['labels'])} | {100 * h['coverage']:.2f} % | {trio(h)}" if h else "– | – | –")
            out.append(f"| {p['label']} | {fmt_secs(p['runtime_s'])} | {', '.join(d['chosen'])} | "
                       f"{100 * d['coverage']:.2f} % | {trio(d)} | {hand} | {trio(s)} |")
        n3 = [p for p in au if p["parameters"]["n"] == 3 and p["parameters"]["refine"] == 0
              and p["parameters"]["settings"] == "search"]
        if n3:
            p = n3[0]
            ok = "meets" if p["runtime_s"] <= 60.0 else "misses"
            shared = " (candidate runs shared with N = 1, 2)" if p["details"]["shared_evaluation"] else ""
            out += ["", f"N = 3: {p['runtime_s']:.1f} s for {p['details']['runs']} fast runs and the exact search "
                    f"({ok} the 60 s target{shared}, {p['details']['threads']} threads); unreachable surface "
                    f"{100 * p['details']['unreachable_area_fraction']:.2f} % of the area."]
        for p in au:
            c = p["details"].get("search_settings_choice_at_fast_settings")
            if c:
                out += ["", f"Searched at FAST_SETTINGS ({p['runtime_s']:.1f} s) the search chooses "
                        f"{', '.join(p['details']['chosen'])} (worst σ1 {p['details']['worst_stretch']:.2f}, p99 "
                        f"{p['details']['p99_stretch']:.2f}); the SEARCH_SETTINGS choice {', '.join(c['labels'])} "
                        f"has there worst σ1 {c['worst_stretch']:.2f}, p99 {c['p99_stretch']:.2f}, coverage "
                        f"{100 * c['coverage']:.2f} %."]
    return "\n".join(out)
