"""Hydrographics benchmark points for `fabsim bench` (error against run time).

Cases (bench.json schema in sim/bench/runner.py):

- ``annulus_laplace``: the Stokes film around a vertical cylinder of radius a in
  a circular frame of radius b; exact radial velocity A·r + B/r; L2 error per
  mesh level (also the viscous sheet's single small step, same exact field).
- ``sphere_refinement``: the Ø80 mm sphere dipped north pole first at three
  (quick) or four (full) mesh/time-step levels; error = how far the landing
  point of the same film pixel moves along the meridian (the latitude lines)
  against the finest level, max over the northern and the southern half.
- ``pixel_map``: the lattice pixel map against one particle per pixel (the
  thesis' method) on the sphere; error = largest landing-point difference.
- ``operators_left_out``: a blank (untextured) sphere with the viscous sheet: the
  scene needs no ink pass, so the Stokes estimate pass before it is left out;
  against ``--all-operators`` (Stokes pass + ink field + viscous pass), the time
  saved and the largest landing-point difference (the same result: the ink field
  of a blank pattern is uniform).
- ``film_auto``: each bundled model (Y-up, stood up, 60 mm at its largest) as a
  plain run: what ``--film-model auto``, the default, chose and why, its run
  time and warnings (quick: 50 dpi, 1 mm depth step; full: the pipeline's own).
- ``speed_sphere``: the sphere at 300 dpi (A4, 8.7 million pixels) with the
  Stokes model and with the viscous sheet; no error (timings; the difference
  between the two models is in details).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from fabsim import _core
from fabsim.resources import model_path
from fabsim.sim.bench.tables import bench_setup, generic_markdown, run_parts
from fabsim.sim.hydrographics.film import boundary_values, FilmFrame, mesh_film_domain, stokes_velocity
from fabsim.sim.hydrographics.pipeline import hydrograph
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pixel_map import LANDED
from fabsim.sim.hydrographics.section import MeshSlicer
from fabsim.sim.model_io import read_raw_mesh

PIPELINE = "hydrographics"
Progress = Callable[[float, str], None]
SPHERE_RADIUS_MM = 40.0
# the bundled models (Y-up) as a user stands them up: 60 mm tall
BUNDLED_MODELS = (("spot", "spot_triangulated.obj"), ("bob", "bob_tri.obj"), ("cat", "cat-low-resolution.obj"),
                  ("earth", "earth_sphere.obj"))
BUNDLED_SIZE_MM = 60.0
Y_UP_POSE = (90.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass
class BenchConfig:
    annulus_edges: tuple = (4.0, 2.0, 1.0)
    sphere_levels: tuple = ((2.0, 400.0, 2.0), (1.0, 100.0, 1.0), (0.5, 25.0, 0.5))  # edge, max area, depth step
    sphere_dpi: int = 20
    pixel_map_dpi: int = 100
    speed_dpi: int = 300
    speed_models: tuple = ("stokes",)
    viscous_speed_dpi: int = 100
    left_out_dpi: int = 20
    left_out_level: tuple = (2.0, 400.0, 1.0)                 # edge, max area, depth step
    speed_depth_step_mm: float = 0.5
    speed_contour_edge_mm: float = 1.0
    # film_auto: the bundled models' plain runs; None = the pipeline's own value (as `fabsim hydrograph`)
    auto_models: tuple = BUNDLED_MODELS
    auto_dpi: int | None = 50
    auto_depth_step_mm: float | None = 1.0


QUICK = BenchConfig()
FULL = BenchConfig(annulus_edges=(4.0, 2.0, 1.0, 0.5),
                   sphere_levels=((2.0, 400.0, 2.0), (1.0, 100.0, 1.0), (0.5, 25.0, 0.5), (0.25, 6.25, 0.25)),
                   pixel_map_dpi=300, speed_models=("stokes", "viscous"), viscous_speed_dpi=300,
                   left_out_dpi=50, left_out_level=(1.0, 100.0, 0.5), auto_dpi=None, auto_depth_step_mm=None)


def _point(case, title, label, params, runtime, error, kind, reference, details):
    return {"pipeline": PIPELINE, "case": case, "case_title": title, "label": label, "parameters": params,
            "runtime_s": float(runtime), "error": None if error is None else float(error), "error_kind": kind,
            "reference": reference, "details": details}


def _l2(V2, F, U, exact) -> float:
    # 3-point midpoint rule (exact for quadratics): enough to see the P1 rate
    tri = V2[F]
    d1, d2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    total = 0.0
    for (i, j) in ((0, 1), (1, 2), (2, 0)):
        x = 0.5 * (tri[:, i] + tri[:, j])
        uh = 0.5 * (U[F[:, i]] + U[F[:, j]])
        total += np.sum(area / 3.0 * np.sum((uh - exact(x)) ** 2, axis=1))
    return float(math.sqrt(total))


def _annulus(cfg: BenchConfig, threads) -> list[dict]:
    import trimesh

    a, b, v_d = 15.0, 60.0, 5.0
    A, B = np.linalg.solve(np.array([[a, 1 / a], [b, 1 / b]]), [-v_d, 0.0])

    def exact(x):
        r = np.hypot(x[:, 0], x[:, 1])
        return ((A * r + B / r) / r)[:, None] * x

    cyl = trimesh.creation.cylinder(radius=a, height=40.0, sections=2048)
    slicer = MeshSlicer(np.asarray(cyl.vertices) + [0, 0, 20.0], np.asarray(cyl.faces))
    pts = []
    for model in ("stokes", "viscous"):
        for e in cfg.annulus_edges:
            t0 = time.perf_counter()
            sec = slicer.section(20.0, edge_mm=e)
            outline = FilmFrame("circle", 2 * b, 2 * b, b).outline(spacing_mm=e)
            mesh = mesh_film_domain(outline, sec.loops, max_area_mm2=0.5 * e * e)
            t1 = time.perf_counter()
            fixed, vals = boundary_values(mesh, len(outline), sec.loops, sec.velocity(v_d))
            if model == "stokes":
                U, _ = stokes_velocity(mesh, fixed, vals)
            else:  # one small step (dt 1 ms, no inertia): the linear limit of the sheet
                dt = 1e-3
                U = np.asarray(_core.viscous_sheet_step(mesh.V2, mesh.F, np.full(len(mesh.F), 0.5),
                                                        np.zeros((len(mesh.V2), 2)), fixed, vals, dt,
                                                        1.82 * 0.1 / dt, 0.5, 0.0)[0])
            t2 = time.perf_counter()
            err = _l2(mesh.V2, mesh.F, U, exact)
            pts.append(_point("annulus_laplace", "Film around a vertical cylinder in a circular frame: L2 error of "
                              "the velocity against A·r + B/r", f"{model}, edge {e:g} mm",
                              {"model": model, "edge_mm": e, "a_mm": a, "b_mm": b, "dip_speed_mm_s": v_d},
                              t2 - t0, err, "L2 velocity error (mm/s·mm)", "analytic A·r + B/r",
                              {"timings_s": {"mesh": t1 - t0, "solve": t2 - t1}, "film_vertices": len(mesh.V2),
                               "film_triangles": len(mesh.F), "threads": threads}))
    return pts


def _sphere_inputs(**kw):
    kw = {"model_path": str(model_path("earth", "earth_sphere.obj")), "scale": SPHERE_RADIUS_MM, **kw}
    return HydrographInputs(pose=(180, 0, 0, 0, 0, 0), preview=False, **kw)


def _polar(res) -> np.ndarray:
    """Polar angle from the north pole (the first point in the water) of each landing point."""
    c = 0.5 * (res.mold.bounds[0] + res.mold.bounds[1])
    v = res.landed_point - c
    with np.errstate(invalid="ignore"):
        return np.arccos(np.clip(-v[..., 2] / np.linalg.norm(v, axis=-1), -1, 1))


def meridian_shift(a, b) -> dict:
    """Meridional distance R·|Δ polar| between the landing points of the same
    film pixels in runs a and b (same dpi), over the northern and southern halves."""
    both = (a.status == LANDED) & (b.status == LANDED)
    pa, pb = _polar(a)[both], _polar(b)[both]
    d = SPHERE_RADIUS_MM * np.abs(pa - pb)
    north = pb < 0.5 * math.pi
    out = {}
    for name, sel in (("north", north), ("south", ~north)):
        if sel.any():
            out[name] = {"max_mm": float(d[sel].max()), "p99_mm": float(np.percentile(d[sel], 99)),
                         "median_mm": float(np.median(d[sel])), "pixels": int(sel.sum())}
    return out


def _details(rep: dict, threads) -> dict:
    # simulation_loop spans several stages: kept apart so the stage split adds up
    t = {k: v for k, v in rep["timings_s"].items() if k != "simulation_loop"}
    return {"timings_s": t, "simulation_loop_s": rep["timings_s"].get("simulation_loop"),
            "film_triangles": rep["mesh"]["film_triangles"],
            "pixels": rep["mesh"]["pixels"], "steps": rep["dip"]["steps"], "threads": threads,
            "film_model": rep["film_model"], "pixel_map": rep.get("pixel_map")}


def _sphere_refinement(cfg: BenchConfig, threads, progress) -> list[dict]:
    runs = []
    for i, (edge, area, step) in enumerate(cfg.sphere_levels):
        t0 = time.perf_counter()
        res = hydrograph(_sphere_inputs(dpi=cfg.sphere_dpi, contour_edge_mm=edge, max_area_mm2=area,
                                        depth_step_mm=step, film_model="stokes", threads=threads))
        runs.append((edge, area, step, res, time.perf_counter() - t0))
        progress((i + 1) / len(cfg.sphere_levels), f"sphere level {i + 1}: {runs[-1][4]:.1f} s")
    finest = runs[-1][3]
    pts = []
    for k, (edge, area, step, res, rt) in enumerate(runs):
        shift = meridian_shift(res, finest) if k + 1 < len(runs) else None
        nxt = meridian_shift(res, runs[k + 1][3]) if k + 1 < len(runs) else None
        det = _details(res.report.data, threads)
        det.update({"meridian_shift_vs_finest": shift, "meridian_shift_vs_next_level": nxt})
        pts.append(_point("sphere_refinement", "Ø80 mm sphere, north pole first (Stokes): latitude-line shift "
                          "against the finest mesh/time-step level, northern half",
                          f"edge {edge:g} mm, step {step:g} mm", {"contour_edge_mm": edge, "max_area_mm2": area,
                                                                  "depth_step_mm": step, "dpi": cfg.sphere_dpi},
                          rt, None if shift is None else shift["north"]["max_mm"],
                          "max meridional shift of the landing point, northern half (mm)",
                          f"finest level (edge {runs[-1][0]:g} mm, step {runs[-1][2]:g} mm)", det))
    return pts


def _pixel_map(cfg: BenchConfig, threads, progress) -> list[dict]:
    out = {}
    for j, method in enumerate(("particles", "lattice")):
        t0 = time.perf_counter()
        out[method] = (hydrograph(_sphere_inputs(dpi=cfg.pixel_map_dpi, pixel_map=method, film_model="stokes",
                                                 threads=threads)),
                       time.perf_counter() - t0)
        progress((j + 1) / 2, f"pixel map {method}: {out[method][1]:.1f} s")
    per, lat = out["particles"][0], out["lattice"][0]
    a, b = lat.status == LANDED, per.status == LANDED
    both = a & b
    d = np.linalg.norm(lat.landed_point[both] - per.landed_point[both], axis=1)
    pts = []
    for method, (res, rt) in out.items():
        rep = res.report.data
        t = rep["timings_s"]
        det = _details(rep, threads)
        # what the map costs on top of the film simulation
        det["pixel_map_cost_s"] = (t.get("lattice_replay", 0.0) + t.get("pixel_map", 0.0) + t.get("pattern", 0.0)
                                   if method == "lattice"
                                   else t.get("particles", 0.0) + t.get("landing", 0.0) + t.get("pattern", 0.0))
        if method == "lattice":
            det.update({"difference_mm": {"median": float(np.median(d)), "p99": float(np.percentile(d, 99)),
                                          "max": float(d.max())},
                        "pixels_landed_differently": int((a ^ b).sum()), "pixels_landed": int(b.sum())})
        pts.append(_point("pixel_map", f"Pixel map φ at {cfg.pixel_map_dpi} dpi (A4): tracked lattice "
                          "interpolated to the pixels against one particle per pixel", method,
                          {"dpi": cfg.pixel_map_dpi, "method": method}, rt,
                          float(d.max()) if method == "lattice" else None,
                          "max landing-point difference (mm)", "one particle per pixel (thesis §3.3.6)", det))
    return pts


def blank_sphere(scene_dir: Path) -> Path:
    """The bundled Ø2 UV sphere without its texture (PLY, no colours): a blank pattern."""
    import trimesh

    path = Path(scene_dir) / "blank_sphere.ply"
    if not path.exists():
        m = trimesh.load(str(model_path("earth", "earth_sphere.obj")), process=False, force="mesh")
        path.parent.mkdir(parents=True, exist_ok=True)
        trimesh.Trimesh(m.vertices, m.faces, process=False).export(str(path))
    return path


def _left_out(cfg: BenchConfig, threads, progress, scene_dir: Path) -> list[dict]:
    edge, area, step = cfg.left_out_level
    path = blank_sphere(scene_dir)
    runs = {}
    for j, forced in enumerate((False, True)):
        t0 = time.perf_counter()
        runs[forced] = (hydrograph(_sphere_inputs(dpi=cfg.left_out_dpi, film_model="viscous", threads=threads,
                                                  contour_edge_mm=edge, max_area_mm2=area, depth_step_mm=step,
                                                  all_operators=forced, model_path=str(path))),
                        time.perf_counter() - t0)
        progress((j + 1) / 2, f"blank sphere {'--all-operators' if forced else 'scene-driven'}: {runs[forced][1]:.1f} s")
    a, b = runs[False][0], runs[True][0]
    both = (a.status == LANDED) & (b.status == LANDED)
    d = np.linalg.norm(a.landed_point[both] - b.landed_point[both], axis=1) if both.any() else np.zeros(1)
    pts = []
    for forced, (res, rt) in runs.items():
        rep = res.report.data
        det = _details(rep, threads)
        det["operators_left_out"] = rep["operators"]["left_out"]
        if forced:
            det.update({"scene_driven_runtime_s": runs[False][1], "saving_s": rt - runs[False][1],
                        "landed_differently": int(((a.status == LANDED) ^ (b.status == LANDED)).sum()),
                        "difference_max_mm": float(d.max())})
        pts.append(_point("operators_left_out", "Blank Ø80 mm sphere, viscous sheet: the ink pass the scene does not "
                          "need left out, against --all-operators", "--all-operators" if forced else "scene-driven",
                          {"all_operators": forced, "film_model": "viscous", "dpi": cfg.left_out_dpi,
                           "contour_edge_mm": edge, "depth_step_mm": step}, rt,
                          float(d.max()) if forced else None,
                          "max landing-point difference against the scene-driven run (mm)",
                          "the scene-driven run (no ink pass on a blank pattern)", det))
    return pts


def _speed(cfg: BenchConfig, threads, progress) -> list[dict]:
    runs = {}
    models = list(cfg.speed_models)
    for j, model in enumerate(models):
        dpi = cfg.speed_dpi if model == "stokes" else cfg.viscous_speed_dpi
        t0 = time.perf_counter()
        runs[model] = (hydrograph(_sphere_inputs(dpi=dpi, film_model=model, threads=threads,
                                                 depth_step_mm=cfg.speed_depth_step_mm,
                                                 contour_edge_mm=cfg.speed_contour_edge_mm)),
                       time.perf_counter() - t0, dpi)
        progress((j + 1) / len(models), f"sphere {model}: {runs[model][1]:.1f} s")
    pts = []
    for model, (res, rt, dpi) in runs.items():
        det = _details(res.report.data, threads)
        det["target_s"] = 10.0 if model == "stokes" else 60.0
        if model == "viscous" and "stokes" in runs and runs["stokes"][2] == dpi:
            det["meridian_shift_vs_stokes"] = meridian_shift(res, runs["stokes"][0])
        pts.append(_point("speed_sphere", "Ø80 mm sphere, north pole first, A4 film: run time per film model",
                          f"{model}, {dpi} dpi", {"film_model": model, "dpi": dpi}, rt, None, "none",
                          "issue 4 targets: Stokes <= 10 s, viscous <= 60 s", det))
    return pts


def _film_auto(cfg: BenchConfig, threads, progress) -> list[dict]:
    """What a plain `fabsim hydrograph MODEL --scale S --pose 90,0,0,0,0,0` chooses
    under --film-model auto (the default) on each bundled model, 60 mm at its largest."""
    coarse = {k: v for k, v in (("dpi", cfg.auto_dpi), ("depth_step_mm", cfg.auto_depth_step_mm)) if v is not None}
    pts = []
    for j, (folder, name) in enumerate(cfg.auto_models):
        path = str(model_path(folder, name))
        v, _ = read_raw_mesh(path)
        scale = BUNDLED_SIZE_MM / float(np.max(v.max(axis=0) - v.min(axis=0)))
        t0 = time.perf_counter()
        res = hydrograph(HydrographInputs(model_path=path, scale=scale, pose=Y_UP_POSE, preview=False,
                                          threads=threads, **coarse))
        rt = time.perf_counter() - t0
        rep = res.report.finish(ok=True)
        det = _details(rep, threads)
        det.update({"warnings": rep["warnings"], "ok": rep["ok"], "not_ok": rep["not_ok"],
                    "stretch_max_rate": (rep["stretch"] or {}).get("max_rate")})
        pts.append(_point("film_auto", f"Bundled models at {BUNDLED_SIZE_MM:g} mm, upright: what --film-model auto "
                          "(the default) chose", folder, {"model": folder, "scale": scale, **coarse}, rt, None, "none",
                          "the Stokes stretch-rate limit (§3.3.5.2)", det))
        progress((j + 1) / len(cfg.auto_models), f"{folder}: {rep['film_model']['used']}, {rt:.1f} s")
    return pts


def run(quick: bool, scene_dir: Path, threads: int | None, progress: Progress | None = None,
        config: BenchConfig | None = None) -> list[dict]:
    """The hydrographics points (bench.json schema, sim/bench/runner.py)."""
    progress, cfg, threads = bench_setup(quick, threads, progress, config, QUICK, FULL)
    parts = [("annulus", lambda p: _annulus(cfg, threads)),
             ("sphere refinement", lambda p: _sphere_refinement(cfg, threads, p)),
             ("pixel map", lambda p: _pixel_map(cfg, threads, p)),
             ("operators left out", lambda p: _left_out(cfg, threads, p, scene_dir)),
             ("speed", lambda p: _speed(cfg, threads, p)),
             ("film auto", lambda p: _film_auto(cfg, threads, p))]

    return run_parts(parts, progress, "hydrographics done")


def markdown(points: list[dict]) -> str:
    """The generic tables (sim/bench/runner.py) plus what they cannot show: the
    southern half, the two finest levels, the pixel map's own cost, the targets."""
    out = [generic_markdown(points)]
    sph = [p for p in points if p["case"] == "sphere_refinement"]
    if len(sph) >= 2:
        out += ["", "Sphere refinement, meridional shift of the landing points (mm) against the finest level:", "",
                "| level | north max | north p99 | south max | south p99 |", "|---|---|---|---|---|"]
        for p in sph[:-1]:
            s = p["details"]["meridian_shift_vs_finest"]
            out.append(f"| {p['label']} | {s['north']['max_mm']:.2f} | {s['north']['p99_mm']:.2f} | "
                       f"{s.get('south', {}).get('max_mm', float('nan')):.2f} | "
                       f"{s.get('south', {}).get('p99_mm', float('nan')):.2f} |")
        s = sph[-2]["details"]["meridian_shift_vs_finest"]
        out += ["", f"Between the two finest levels the latitude lines move {s['north']['max_mm']:.2f} mm on the "
                f"northern half (issue 4: < 0.5 mm) and {s['south']['max_mm']:.2f} mm on the southern half."]
    lat = [p for p in points if p["case"] == "pixel_map" and p["label"] == "lattice"]
    per = [p for p in points if p["case"] == "pixel_map" and p["label"] == "particles"]
    if lat and per:
        d = lat[0]["details"]
        out += ["", f"Pixel map at {lat[0]['parameters']['dpi']} dpi: the lattice map costs "
                f"{d['pixel_map_cost_s']:.2f} s on top of the film simulation, one particle per pixel "
                f"{per[0]['details']['pixel_map_cost_s']:.2f} s; landing points differ by median "
                f"{d['difference_mm']['median']:.4f} mm, p99 {d['difference_mm']['p99']:.3f} mm, max "
                f"{d['difference_mm']['max']:.3f} mm ({d['pixels_landed_differently']} of {d['pixels_landed']} "
                "pixels landed differently)."]
    forced = [p for p in points if p["case"] == "operators_left_out" and p["parameters"]["all_operators"]]
    if forced:
        d = forced[0]["details"]
        out += ["", f"Blank sphere, viscous sheet: the scene-driven run (no ink pass) took "
                f"{d['scene_driven_runtime_s']:.2f} s, --all-operators {forced[0]['runtime_s']:.2f} s "
                f"({d['saving_s']:+.2f} s); landing points differ by at most {d['difference_max_mm']:.2g} mm "
                f"({d['landed_differently']} pixels landed differently)."]
    auto = [p for p in points if p["case"] == "film_auto"]
    if auto:
        out += ["", "Plain runs (`--film-model auto`, the default) on the bundled models, 60 mm upright:", "",
                "| model | Stokes rate max | beyond 0.3 from depth (mm) | auto ran | run time (s) | ok | warnings |",
                "|---|---|---|---|---|---|---|"]
        for p in auto:
            fm, d = p["details"]["film_model"], p["details"]
            beyond = [q["depth_mm"][0] for q in fm["parts"] if q["stokes_stretch_rate_max"] is not None
                      and q["stokes_stretch_rate_max"] > fm["stokes_stretch_limit"]]
            out.append(f"| {p['label']} | {fm['stokes_stretch_rate_max']:.2f} | "
                       f"{f'{beyond[0]:.1f}' if beyond else '-'} | {' + '.join(fm['passes'])} | "
                       f"{p['runtime_s']:.1f} | {d['ok']} | {len(d['warnings'])} |")
    for p in (p for p in points if p["case"] == "speed_sphere"):
        d = p["details"]
        ok = "meets" if p["runtime_s"] <= d["target_s"] else "misses"
        line = f"Sphere, {p['label']}: {p['runtime_s']:.1f} s ({ok} the {d['target_s']:g} s target"
        line += f", {d['threads']} threads)."
        if "meridian_shift_vs_stokes" in d:
            m = d["meridian_shift_vs_stokes"]
            line += (f" Against Stokes the landing points move {m['north']['median_mm']:.2f} mm (median; max "
                     f"{m['north']['max_mm']:.2f}) on the northern half, {m['south']['median_mm']:.2f} mm (max "
                     f"{m['south']['max_mm']:.2f}) on the southern half.")
        out += ["", line]
    return "\n".join(out)
