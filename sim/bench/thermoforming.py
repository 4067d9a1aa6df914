"""The thermoforming part of `fabsim bench` (sim/bench/runner.py): fixed sweeps, each
point's run time (the run's report `timings_s.total`) beside its error.

`run(quick, scene_dir, threads, progress)` returns the points; `markdown(points)`
renders one table per case, run time beside each error, and a "what
dominates" line from the per-stage timings.

Cases (the quick variant in brackets):

a. `free_inflation_hencky`  clamped circular elastic sheet, max area
   16/8/4/2 mm² [16/8/4]; error = relative apex deflection vs Hencky's
   analytic solution at the last pressure.
b. `hemisphere_refinement`  a closed r 25 mm hemisphere with a projected
   checker texture, max area 8/4/2/1 mm² [8/4/2]; error = mean pattern
   displacement (mm) against the finest run.
c. `linear_solver`  the 2 mm² [4 mm²] hemisphere with cg and ldlt; error =
   pattern displacement between the two; the faster one is named.
d. `speed_10k`  a ~10k-triangle sheet (2 mm² over the 110 mm work area) over
   a 60×60×25 mm ellipsoidal dome, thesis defaults (300 DPI); total wall time
   against the 20 s target and the per-stage split.
e. `operators_left_out`  the 2 mm² [4 mm²] hemisphere with friction μ = 0.8
   (default) vs stick_on_contact (friction operator left out) vs μ = 0 vs
   --all-operators (air-pocket tracking forced on a mold that cannot trap air);
   error = pattern displacement to the default; the report's `operators.left_out`
   says why.
f. `vent_placement`  a dish with a spherical-cap cavity, max area 8/4/2 [8/4] mm²;
   error = distance of the nearest vent from the cavity's deepest point (analytic),
   with the air still trapped after the vented passes beside it.

g. `real_molds`  the bundled models (Spot, Bob, the cat, the Earth sphere) as a user
   brings them: scaled to 60 mm, stood upright from their files' y-up, default
   settings at 2 mm² [8 mm²]; error = the worst step's relative Newton
   residual, beside the steps retried, unconverged sub-steps, vents, trapped
   air, web and undercut areas and warnings (a run the divergence guard stops
   is a point with its message).

Runs with identical inputs are simulated once and shared between cases (the
hemisphere at the solver-case resolution with cg and μ = 0.8 is the same run
in b, c and e).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

import trimesh

from fabsim.resources import model_path
from fabsim.sim.bench.tables import dominant_stage, fmt_secs, fmt_value, stage_split
from fabsim.sim.errors import SolverError
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.pattern import pattern_difference_mm
from fabsim.sim.thermoforming.pipeline import thermoform

Progress = Callable[[float, str], None]

PIPELINE = "thermoform"
# Stages that are bookkeeping, not work, in the "what dominates" line.
_NOT_STAGES = ("total",)

# Print resolution of the pattern in the hemisphere sweeps: the displacement
# metric is a mean over pixels, 150 DPI (0.17 mm pixels) resolves it well below
# the differences measured, and keeps the pattern stage from dominating the
# sweeps. The speed benchmark (d) uses the thesis' 300 DPI.
SWEEP_DPI = 150


# --------------------------------------------------------------------------- scenes

def write_hemisphere_stl(path: Path, radius_mm: float = 25.0, segments: int = 128) -> Path:
    """Closed hemisphere (flat base at z = 0) built with manifold3d."""
    from manifold3d import Manifold

    side = 2.4 * radius_mm
    m = Manifold.sphere(radius_mm, segments) ^ Manifold.cube([side, side, radius_mm + 5.0]).translate(
        [-side / 2, -side / 2, 0.0])
    return _write_manifold(m, path)


def write_dome_stl(path: Path, size_xy_mm: float = 60.0, height_mm: float = 25.0, segments: int = 96) -> Path:
    """Closed ellipsoidal cap, footprint size_xy × size_xy, height height_mm."""
    from manifold3d import Manifold

    a = 0.5 * size_xy_mm
    side = 2.4 * a
    m = Manifold.sphere(1.0, segments).scale([a, a, height_mm]) ^ Manifold.cube(
        [side, side, height_mm + 5.0]).translate([-side / 2, -side / 2, 0.0])
    return _write_manifold(m, path)


DISH_DEEPEST = np.array([0.0, 0.0, 12.0])


def write_dish_stl(path: Path, radius_mm: float = 30.0, height_mm: float = 20.0, cavity_radius_mm: float = 12.0,
                   cavity_depth_mm: float = 8.0, segments: int = 96) -> Path:
    """A round block with a spherical-cap cavity in its top: its deepest point,
    DISH_DEEPEST, is where the vent belongs."""
    from manifold3d import Manifold

    R = (cavity_radius_mm ** 2 + cavity_depth_mm ** 2) / (2 * cavity_depth_mm)
    m = Manifold.cylinder(height_mm, radius_mm, radius_mm, segments) - Manifold.sphere(R, segments).translate(
        [0.0, 0.0, height_mm - cavity_depth_mm + R])
    return _write_manifold(m, path)


def _write_manifold(m, path: Path) -> Path:
    import trimesh

    mesh = m.to_mesh()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(mesh.tri_verts, dtype=np.int64)
    trimesh.Trimesh(v, f, process=False).export(path)
    return path


def write_checker_texture(path: Path, size_px: int = 512, cells: int = 16) -> Path:
    """Procedural texture: a red/dark checker with x (green) and y (blue) gradients."""
    from PIL import Image

    y, x = np.mgrid[0:size_px, 0:size_px]
    cell = max(1, size_px // cells)
    chk = ((x // cell + y // cell) % 2) == 0
    img = np.zeros((size_px, size_px, 3), np.uint8)
    img[..., 0] = np.where(chk, 230, 30)
    img[..., 1] = (x * 255 // max(1, size_px - 1)).astype(np.uint8)
    img[..., 2] = (y * 255 // max(1, size_px - 1)).astype(np.uint8)
    Image.fromarray(img).save(path)
    return path


# --------------------------------------------------------------------------- case definitions

@dataclass
class BenchCase:
    """One sweep: runs (label -> inputs) and how a point's error is computed."""

    name: str
    title: str
    error_kind: str
    runs: dict[str, ThermoformInputs]
    parameters: dict[str, dict]                  # label -> what varies, for the table
    kind: str                                    # hencky | vs_reference | pair | speed
    reference_label: str | None = None
    notes: list[str] = field(default_factory=list)


@dataclass
class BenchConfig:
    """Resolutions of every case; `quick` and `full` below, tests pass a tiny one."""

    hencky_areas: tuple[float, ...]
    hemisphere_areas: tuple[float, ...]          # coarse → fine; the last is the reference
    solver_area: float
    speed_area: float
    operators_area: float
    vent_areas: tuple[float, ...] = (8.0, 4.0)
    real_molds_area: float = 2.0
    sweep_dpi: int = SWEEP_DPI
    speed_dpi: int = 300
    overrides: dict[str, Any] = field(default_factory=dict)   # applied to every run (tests: fewer steps)
    cases: tuple[str, ...] = ("free_inflation_hencky", "hemisphere_refinement", "linear_solver",
                              "speed_10k", "operators_left_out", "vent_placement", "real_molds")


FULL = BenchConfig(hencky_areas=(16.0, 8.0, 4.0, 2.0), hemisphere_areas=(8.0, 4.0, 2.0, 1.0),
                   solver_area=2.0, speed_area=2.0, operators_area=2.0, vent_areas=(8.0, 4.0, 2.0))
# Quick: the reduced levels. Measured on the 2-core machine while
# other jobs ran: ~2 min with --threads 1; with 2 OpenMP threads on a loaded
# machine the CG solves slow down up to ~9x (same iteration counts), see
# benchmarks/README.md.
QUICK = BenchConfig(hencky_areas=(16.0, 8.0, 4.0), hemisphere_areas=(8.0, 4.0, 2.0),
                    solver_area=4.0, speed_area=2.0, operators_area=4.0, real_molds_area=8.0)

CASES = BenchConfig.__dataclass_fields__["cases"].default


def config_for(quick: bool, cases) -> BenchConfig:
    """The quick or full configuration restricted to the named cases."""
    unknown = set(cases) - set(CASES)
    if unknown:
        raise ValueError(f"unknown thermoforming bench case(s) {sorted(unknown)} (known: {', '.join(CASES)})")
    return replace(QUICK if quick else FULL, cases=tuple(dict.fromkeys(cases)))


# The bundled models as users bring them (resources/models): file; each is Y-up
# (as most modelling tools write), stood upright on the bed with --up y.
REAL_MOLDS = {"spot": ("spot", "spot_triangulated.obj"), "bob": ("bob", "bob_tri.obj"),
              "cat": ("cat", "cat-low-resolution.obj"), "earth": ("earth", "earth_sphere.obj")}
REAL_MOLD_SIZE_MM = 60.0
REAL_MOLD_UP = "y"


def real_mold_inputs(name: str, **kw) -> ThermoformInputs:
    """A bundled model scaled to REAL_MOLD_SIZE_MM largest extent and stood upright."""
    path = model_path(*REAL_MOLDS[name])
    extent = float(np.max(trimesh.load(str(path), force="mesh", process=False).extents))
    return ThermoformInputs(mold_path=str(path), scale=REAL_MOLD_SIZE_MM / extent, up=REAL_MOLD_UP, **kw)


def build_cases(cfg: BenchConfig, scene_dir: Path, threads: int | None) -> list[BenchCase]:
    hemi = scene_dir / "hemisphere_r25.stl"
    dome = scene_dir / "dome_60x60x25.stl"
    tex = scene_dir / "checker.png"
    needs_mold = any(c != "free_inflation_hencky" for c in cfg.cases)
    if needs_mold:
        write_hemisphere_stl(hemi)
        write_checker_texture(tex)
    if "speed_10k" in cfg.cases:
        write_dome_stl(dome)
    dish = scene_dir / "dish_cavity_r12_d8.stl"
    if "vent_placement" in cfg.cases:
        write_dish_stl(dish)

    base = dict(preview=False, threads=threads, **cfg.overrides)
    hemi_base = ThermoformInputs(mold_path=str(hemi), texture_path=str(tex), projection="top",
                                 dpi=cfg.sweep_dpi, **base)
    cases: list[BenchCase] = []
    for name in cfg.cases:
        if name == "free_inflation_hencky":
            fi = ThermoformInputs(no_mold=True, sheet_shape="circle", yield_stress_pa=math.inf, **base)
            runs = {f"{a:g} mm²": replace(fi, max_area_mm2=a) for a in cfg.hencky_areas}
            cases.append(BenchCase(
                name, "a. Free inflation of a clamped elastic circle vs Hencky",
                "relative apex deflection vs Hencky", runs,
                {k: {"max_area_mm2": v.max_area_mm2, "clamp_diameter_mm": v.resolved_sheet_size_mm(),
                     "pressure_pa": v.resolved_pressure_pa()} for k, v in runs.items()},
                kind="hencky"))
        elif name == "hemisphere_refinement":
            runs = {f"{a:g} mm²": replace(hemi_base, max_area_mm2=a) for a in cfg.hemisphere_areas}
            ref = f"{cfg.hemisphere_areas[-1]:g} mm²"
            cases.append(BenchCase(
                name, "b. Hemisphere (r 25 mm) mesh refinement", "pattern displacement vs finest (mm)", runs,
                {k: {"max_area_mm2": v.max_area_mm2, "dpi": v.dpi} for k, v in runs.items()},
                kind="vs_reference", reference_label=ref))
        elif name == "linear_solver":
            runs = {s: replace(hemi_base, max_area_mm2=cfg.solver_area, linear_solver=s) for s in ("cg", "ldlt")}
            cases.append(BenchCase(
                name, f"c. Linear solver, hemisphere at {cfg.solver_area:g} mm²",
                "pattern displacement between cg and ldlt (mm)", runs,
                {k: {"linear_solver": k, "max_area_mm2": cfg.solver_area, "dpi": cfg.sweep_dpi} for k in runs},
                kind="pair"))
        elif name == "speed_10k":
            runs = {f"{cfg.speed_area:g} mm²": ThermoformInputs(
                mold_path=str(dome), texture_path=str(tex), projection="top", max_area_mm2=cfg.speed_area,
                dpi=cfg.speed_dpi, **base)}
            cases.append(BenchCase(
                name, "d. Speed: ~10k-triangle sheet over a 60×60×25 mm dome (target ≤ 20 s)",
                "max penetration into the mold (mm), the method's own estimate", runs,
                {k: {"max_area_mm2": v.max_area_mm2, "dpi": v.dpi, "mold": "ellipsoidal dome 60×60×25 mm"}
                 for k, v in runs.items()},
                kind="speed"))
        elif name == "operators_left_out":
            d = replace(hemi_base, max_area_mm2=cfg.operators_area)
            runs = {"friction μ=0.8": d, "stick_on_contact": replace(d, stick_on_contact=True),
                    "friction μ=0": replace(d, friction=0.0), "--all-operators": replace(d, all_operators=True)}
            cases.append(BenchCase(
                name, f"e. Operators left out, hemisphere at {cfg.operators_area:g} mm²",
                "pattern displacement vs default μ=0.8 (mm)", runs,
                {k: {"friction": v.friction, "stick_on_contact": v.stick_on_contact,
                     "all_operators": v.all_operators, "max_area_mm2": v.max_area_mm2, "dpi": v.dpi}
                 for k, v in runs.items()},
                kind="vs_reference", reference_label="friction μ=0.8"))
        elif name == "vent_placement":
            runs = {f"{a:g} mm²": ThermoformInputs(mold_path=str(dish), max_area_mm2=a, **base)
                    for a in cfg.vent_areas}
            cases.append(BenchCase(
                name, "f. Vent placement: a dish with a spherical-cap cavity (r 12 mm, 8 mm deep)",
                "distance of the cavity's vent from its deepest point (mm)", runs,
                {k: {"max_area_mm2": v.max_area_mm2, "pocket_threshold_mm3": v.pocket_threshold_mm3}
                 for k, v in runs.items()},
                kind="vent"))
        elif name == "real_molds":
            runs = {m: real_mold_inputs(m, max_area_mm2=cfg.real_molds_area, **base) for m in REAL_MOLDS}
            cases.append(BenchCase(
                name, f"g. Real molds: the bundled models at {REAL_MOLD_SIZE_MM:g} mm, upright, "
                      f"{cfg.real_molds_area:g} mm² sheet",
                "worst step's relative Newton residual (converged: below the tolerance 1e-6)", runs,
                {k: {"max_area_mm2": v.max_area_mm2, "scale": round(v.scale, 4), "up": v.up}
                 for k, v in runs.items()},
                kind="real_mold"))
        else:
            raise ValueError(f"unknown bench case {name!r}")
    return cases


# --------------------------------------------------------------------------- running

@dataclass
class _Run:
    report: dict
    pattern: Any                 # PatternResult | None
    wall_s: float


def _inputs_key(inp: ThermoformInputs) -> str:
    return json.dumps(inp.as_dict(), sort_keys=True, default=str)


def _run_one(inp: ThermoformInputs, progress: Progress) -> _Run:
    """One run; a run the solver stops (SolverError) is kept as a report with
    its message under `failed`, so a sweep over real molds shows it."""
    t = time.perf_counter()
    try:
        res = thermoform(inp, progress=progress)
    except SolverError as exc:
        wall = time.perf_counter() - t
        return _Run(report={"failed": exc.one_line(), "timings_s": {"total": wall}, "ok": False}, pattern=None,
                    wall_s=wall)
    data = res.report.finish(ok=True)
    return _Run(report=data, pattern=res.pattern, wall_s=time.perf_counter() - t)


def _details(rep: dict) -> dict:
    err = rep.get("error", {})
    mesh = rep.get("mesh", {})
    d = {
        "timings_s": rep.get("timings_s", {}),
        "sheet_faces": mesh.get("sheet_faces"),
        "sheet_vertices": mesh.get("sheet_vertices"),
        "solver": rep.get("solver", {}),
        "newton_residual_relative_max": err.get("newton_residual_relative_max"),
        "threads": rep.get("threads"),
        "warnings": rep.get("warnings", []),
    }
    if "mold_coverage_above_2mm" in err:
        d["coverage"] = err.get("mold_coverage_above_2mm")
        d["max_penetration_mm"] = err.get("max_penetration_mm")
    left = rep.get("operators", {}).get("left_out", {})
    if "friction" in left:
        d["friction_left_out"] = left["friction"]
    if "air_pocket_tracking" in left:
        d["air_pocket_tracking_left_out"] = left["air_pocket_tracking"]
    air = rep.get("air_pockets") or {}
    # the two deterministic pieces of the saving: the tracking the forced run did, and
    # the depression check that let the scene-driven run leave it out
    if (air.get("depressions") or {}).get("time_s") is not None:
        d["depression_check_s"] = air["depressions"]["time_s"]
    if (air.get("first_pass") or {}).get("tracking_time_s") is not None:
        d["air_pocket_tracking_s"] = air["first_pass"]["tracking_time_s"]
    return d


def _pattern_diff(a, b) -> dict | None:
    if a is None or b is None:
        return None
    return pattern_difference_mm(a, b)


def _points_for_case(case: BenchCase, runs: dict[str, _Run]) -> list[dict]:
    pts = []

    def point(label: str, error, reference: str, extra: dict | None = None) -> dict:
        r = runs[label]
        det = _details(r.report)
        det["case_kind"] = case.kind
        if extra:
            det.update(extra)
        total = r.report.get("timings_s", {}).get("total")
        return {"pipeline": PIPELINE, "case": case.name, "case_title": case.title, "label": label,
                "parameters": case.parameters[label],
                "runtime_s": float(total) if total is not None else float(r.wall_s),
                "error": None if error is None else float(error), "error_kind": case.error_kind,
                "reference": reference, "details": det}

    if case.kind == "hencky":
        for label, r in runs.items():
            rel = (r.report.get("free_inflation") or {}).get("hencky_relative_error") or []
            fi = r.report.get("free_inflation") or {}
            extra = {"apex_mm": (fi.get("apex_height_mm") or [None])[-1],
                     "hencky_apex_mm": (fi.get("hencky_apex_mm") or [None])[-1]}
            pts.append(point(label, rel[-1] if rel else None, "Hencky (analytic membrane solution)", extra))
    elif case.kind == "vs_reference":
        ref = runs[case.reference_label]
        for label, r in runs.items():
            diff = _pattern_diff(r.pattern, ref.pattern)
            err = 0.0 if label == case.reference_label else (diff or {}).get("mean_mm")
            pts.append(point(label, err, f"run '{case.reference_label}'" + (" (itself)" if label ==
                             case.reference_label else ""), {"pattern_difference": diff}))
    elif case.kind == "pair":
        a, b = list(runs)
        diff = _pattern_diff(runs[a].pattern, runs[b].pattern)
        err = (diff or {}).get("mean_mm")
        pts.append(point(a, err, f"run '{b}'", {"pattern_difference": diff}))
        pts.append(point(b, err, f"run '{a}'", {"pattern_difference": diff}))
    elif case.kind == "vent":
        for label, r in runs.items():
            vents = [np.asarray(v["position_mm"]) for v in r.report.get("vents", {}).get("vents", [])]
            err = min((float(np.linalg.norm(v - DISH_DEEPEST)) for v in vents), default=None)
            second = r.report.get("air_pockets", {}).get("second_pass", {})
            pts.append(point(label, err, "the cavity's deepest point (0, 0, 12) mm, analytic",
                             {"vents": len(vents), "trapped_volume_at_end_mm3": second.get("trapped_volume_at_end_mm3")}))
    elif case.kind == "real_mold":
        for label, r in runs.items():
            pts.append(point(label, r.report.get("error", {}).get("newton_residual_relative_max"),
                             "Newton's tolerance (relative)", _real_mold_figures(r.report)))
    elif case.kind == "speed":
        for label, r in runs.items():
            err = r.report.get("error", {}).get("max_penetration_mm")
            pts.append(point(label, err, "exact mold distance (BVH)", {"target_s": 20.0}))
    return pts


def _real_mold_figures(rep: dict) -> dict:
    """What an operator asks of a run on a real mold: did it converge, what was
    retried, what is left (air, webs, undercuts), what was said."""
    solver, second = rep.get("solver", {}), rep.get("air_pockets", {}).get("second_pass", {})
    web, undercut = rep.get("web") or {}, rep.get("undercut") or {}
    return {"ok": rep.get("ok"), "failed": rep.get("failed"),
            "steps": solver.get("steps"),
            "steps_retried": (solver.get("substeps_total", 0) - solver.get("steps", 0)) if solver else None,
            "unconverged_substeps": len(rep.get("unconverged", [])) if "failed" not in rep else None,
            "vents": len(rep.get("vents", {}).get("vents", [])) if "vents" in rep else None,
            "trapped_volume_at_end_mm3": second.get("trapped_volume_at_end_mm3"),
            "web_area_mm2": web.get("area_mm2"), "undercut_area_mm2": undercut.get("area_mm2"),
            "self_contact": rep.get("self_contact"),
            "warnings_count": len(rep.get("warnings", []))}


def run_cases(cases: list[BenchCase], progress: Progress | None = None) -> list[dict]:
    """Simulate every distinct run once (shared between cases) and build the points."""
    progress = progress or (lambda f, m: None)
    cache: dict[str, _Run] = {}
    todo = []
    for c in cases:
        for label, inp in c.runs.items():
            k = _inputs_key(inp)
            if k not in [t[0] for t in todo]:
                todo.append((k, c.name, label, inp))
    n = max(1, len(todo))
    t0 = time.perf_counter()
    for i, (k, cname, label, inp) in enumerate(todo):
        msg = f"bench {i + 1}/{n}: {cname} {label}"
        progress(i / n, msg)
        cache[k] = _run_one(inp, lambda f, m, i=i, msg=msg: progress((i + min(max(f, 0.0), 1.0)) / n,
                                                                      f"{msg}: {m}"))
        progress((i + 1) / n, f"{msg}: {cache[k].report['timings_s']['total']:.1f} s "
                              f"(bench {time.perf_counter() - t0:.0f} s)")
    points = []
    for c in cases:
        points += _points_for_case(c, {label: cache[_inputs_key(inp)] for label, inp in c.runs.items()})
    return points


# --------------------------------------------------------------------------- outputs

def markdown(points: list[dict]) -> str:
    """One table per case (in the order the points come), run time beside each error."""
    cases = list(dict.fromkeys(p["case"] for p in points))
    lines = ["Run time = the run's report `timings_s.total` (simulation and pattern, no file writing, "
             "no preview). Runs with identical inputs are shared between cases.", ""]
    for name in cases:
        pts = [p for p in points if p["case"] == name]
        kind = pts[0]["details"]["case_kind"]
        lines += [f"### {pts[0]['case_title']}", "", f"Error: {pts[0]['error_kind']}.", ""]
        hdr = ["run", "triangles", "run time (s)", "error", "reference", "dominant stage"]
        extra_cols = []
        if any("coverage" in p["details"] for p in pts):
            extra_cols = ["coverage", "penetration (mm)"]
        if kind == "hencky":
            extra_cols = ["apex (mm)", "Hencky apex (mm)"]
        lines.append("| " + " | ".join(hdr + extra_cols) + " |")
        lines.append("|" + "---|" * (len(hdr) + len(extra_cols)))
        for p in pts:
            d = p["details"]
            st, s, share = dominant_stage(d["timings_s"])
            row = [p["label"], fmt_value(d.get("sheet_faces")), fmt_secs(p["runtime_s"]), fmt_value(p["error"]),
                   p["reference"], f"{st} {fmt_secs(s)} s ({100 * share:.0f} %)"]
            if kind == "hencky":
                row += [fmt_value(d.get("apex_mm"), 4), fmt_value(d.get("hencky_apex_mm"), 4)]
            elif extra_cols:
                row += [fmt_value(d.get("coverage"), 4), fmt_value(d.get("max_penetration_mm"))]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
        lines += _case_summary(name, kind, pts)
        lines.append("")
    return "\n".join(lines) + "\n"


def _threads(n) -> str:
    return f"{n} native thread{'' if n == 1 else 's'}"


def _case_summary(name: str, kind: str, pts: list[dict]) -> list[str]:
    out = []
    tot: dict[str, float] = {}
    for p in pts:
        for k, v in stage_split(p["details"]["timings_s"]).items():
            tot[k] = tot.get(k, 0.0) + v
    if tot:
        s = sum(tot.values())
        top = sorted(tot.items(), key=lambda kv: -kv[1])[:3]
        out.append("What dominates: " + ", ".join(f"{k} {100 * v / s:.0f} %" for k, v in top)
                   + " of the stage time in this case.")
    if kind == "pair" and len(pts) == 2:
        fast, slow = sorted(pts, key=lambda p: p["runtime_s"])
        out.append(f"Faster: **{fast['label']}** ({fast['runtime_s']:.1f} s vs {slow['label']} "
                   f"{slow['runtime_s']:.1f} s, ×{slow['runtime_s'] / max(fast['runtime_s'], 1e-9):.2f}); "
                   f"results differ by {fmt_value(fast['error'])} mm mean pattern displacement.")
    if kind == "speed":
        for p in pts:
            ok = p["runtime_s"] <= p["details"].get("target_s", 20.0)
            st, s, share = dominant_stage(p["details"]["timings_s"])
            split = ", ".join(f"{k} {v:.1f} s" for k, v in sorted(stage_split(p["details"]["timings_s"]).items(),
                                                                  key=lambda kv: -kv[1]))
            th = _threads(p["details"].get("threads"))
            out.append(f"{p['details'].get('sheet_faces')} triangles: **{p['runtime_s']:.1f} s** total "
                       f"({'meets' if ok else 'misses'} the 20 s target with {th}); "
                       f"split: {split}. Dominant: {st} ({100 * share:.0f} %).")
    if kind == "real_mold":
        out += ["", "| model | ok | run time (s) | steps | retried | unconverged | vents | trapped air (mm³) | "
                    "web (mm²) | undercut (mm²) | warnings |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for p in pts:
            d = p["details"]
            if d.get("failed"):
                out.append(f"| {p['label']} | stopped | {p['runtime_s']:.1f} | {d['failed']} |||||||")
                continue
            out.append("| " + " | ".join([p["label"], str(d.get("ok")), f"{p['runtime_s']:.1f}"] + [
                fmt_value(d.get(k)) for k in ("steps", "steps_retried", "unconverged_substeps", "vents",
                                              "trapped_volume_at_end_mm3", "web_area_mm2", "undercut_area_mm2",
                                              "warnings_count")]) + " |")
    if name == "operators_left_out":
        for p in pts:
            why = p["details"].get("friction_left_out")
            if why:
                out.append(f"- {p['label']}: friction left out — {why}")
        forced = [p for p in pts if p["parameters"].get("all_operators")]
        base = [p for p in pts if p["label"] == "friction μ=0.8"]
        if forced and base:
            f, b = forced[0], base[0]
            why = b["details"].get("air_pocket_tracking_left_out", "–")
            out.append(f"- air-pocket tracking left out on this dome ({why}): {b['runtime_s']:.2f} s against "
                       f"{f['runtime_s']:.2f} s with --all-operators; the patterns differ by "
                       f"{fmt_value(f['error'])} mm.")
            trk, chk = f["details"].get("air_pocket_tracking_s"), b["details"].get("depression_check_s")
            if trk is not None and chk is not None:
                out.append(f"  Measured inside the runs (free of the machine's load on the totals): the tracking "
                           f"the forced run did took {trk:.3f} s; the depression check that left it out "
                           f"{chk:.3f} s.")
    return out


def run(quick: bool, scene_dir: Path, threads: int | None, progress: Progress | None = None,
        config: BenchConfig | None = None) -> list[dict]:
    """The thermoforming points (bench.json schema, sim/bench/runner.py); scenes are written into scene_dir."""
    return run_cases(build_cases(config or (QUICK if quick else FULL), scene_dir, threads), progress)
