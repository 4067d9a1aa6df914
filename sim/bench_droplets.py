"""Error against run time for the water drops (thesis ch. 2), for `fabsim bench`.

`run(quick, scene_dir, threads, progress)` returns one dict per measured point (the
contract of sim/bench.py): pipeline, case, case_title, label, parameters, runtime_s,
error, error_kind, reference, details (with `timings_s` per operator and `triangles`).

Cases
- shrinking_sphere_refinement: edge length × dt sweep of the pure curvature flow against
  eq 2.4's r² = r0² − 4γt (until r = r0/2).
- sessile_contact_angle: 60/90/120° drops at two resolutions against the spherical cap of
  their volume (sphere-fit angle error).
- volume_correction_modes: a bar-shaped drop relaxing (Fig 2.8) with global vs
  local+global correction: volume drift and how much surface motion (ripples) is kept.
- speed_20k_50k: steps per second of whole steps (all operators, no rendering, no mesh
  check) with ~20k and ~50k triangles of sessile drops on a plane; error: the worst drop's
  volume drift over the timed steps.
- operators_left_out: rain on glass with merge tests only where drop boxes overlap against
  --all-operators (every pair tested): time saved, and the same final mesh.
The quick set runs in well under a minute on 2 cores.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Callable

import numpy as np

from fabsim import _core

from .droplets import DropletInputs, DropSim, droplets
from .droplets_merge import rebuild_mesh
from .droplets_scenes import capsule_piece, sphere_piece

PIPELINE = "droplets"


def _point(case, title, label, params, runtime, error, kind, reference, details):
    return dict(pipeline=PIPELINE, case=case, case_title=title, label=label, parameters=params,
                runtime_s=float(runtime), error=None if error is None else float(error), error_kind=kind,
                reference=reference, details=details)


def _op_timings(report) -> dict:
    t = report.data["timings_s"]
    return {k[3:] if k.startswith("op_") else k: float(v) for k, v in t.items()}


def shrinking_sphere(quick: bool, threads):
    edges = (0.2, 0.1) if quick else (0.2, 0.1, 0.05)    # icospheres of 320, 1280, 5120 triangles
    dts = (2e-3, 1e-3) if quick else (2e-3, 1e-3, 5e-4)
    out = []
    for h in edges:
        for dt in dts:
            t0 = time.perf_counter()
            r = droplets(DropletInputs(scene="shrinking-sphere", edge_length=h, dt=dt, threads=threads,
                                       frames=int(math.ceil(3 / 16 / dt)) + 1, check_mesh=False))
            rt = time.perf_counter() - t0
            e = r.report.data["error"]
            out.append(_point("shrinking_sphere_refinement", "Shrinking sphere: radius against eq 2.4",
                              f"h={h:g} mm, dt={dt:g} s", dict(edge_length_mm=h, dt_s=dt, gamma_mm2_s=1.0), rt,
                              e["radius_relative_error_max"], "radius_relative_error_max",
                              "r² = r0² − 4γt (eq 2.4) until r = r0/2",
                              dict(timings_s=_op_timings(r.report), triangles=r.report.data["mesh"]["triangles"],
                                   steps=r.report.data["performance"]["steps"])))
    return out


def sessile(quick: bool, threads):
    edges = (0.15,) if quick else (0.15, 0.1)
    frames = 300 if quick else 600
    out = []
    for h in edges:
        for angle in (60.0, 90.0, 120.0):
            t0 = time.perf_counter()
            r = droplets(DropletInputs(scene="sessile", contact_angle=angle, edge_length=h, frames=frames,
                                       threads=threads, check_mesh=False))
            rt = time.perf_counter() - t0
            e = r.report.data["error"]
            out.append(_point("sessile_contact_angle", "Sessile drop: contact angle against the spherical cap",
                              f"θ={angle:g}°, h={h:g} mm", dict(contact_angle_deg=angle, edge_length_mm=h,
                                                               frames=frames, dt_s=1e-3),
                              rt, abs(e["contact_angle_sphere_fit_deg"] - angle), "contact_angle_abs_error_deg",
                              "spherical cap of the drop's volume at θ (gravity off)",
                              dict(timings_s=_op_timings(r.report), triangles=r.report.data["mesh"]["triangles"],
                                   height_mm=e["height_mm"], height_reference_mm=e["height_reference_mm"],
                                   base_radius_mm=e["base_radius_mm"],
                                   base_radius_reference_mm=e["base_radius_reference_mm"],
                                   volume_relative_drift_max=e["volume_relative_drift_max"])))
    return out


def volume_modes(quick: bool, threads):
    """Fig 2.8: a bar-shaped drop relaxing. Both modes against the recorded volume; the
    ripples kept are measured as the mean speed of the non-rigid surface motion."""
    steps = 300 if quick else 1000
    h = 0.1
    out = []
    for mode in ("global", "local+global"):
        rng = np.random.default_rng(0)
        V, F, vel = capsule_piece(0.5, 2.0, h, rng, 0.0)
        if threads:
            _core.set_num_threads(int(threads))
        sim = DropSim(V, F, dt=1e-3, gamma=1.0, damping=0.4, viscosity=0.05, volume_correction=mode,
                      relaxation=0.5, remesh=dict(l_min=h / 2, l_max=1.5 * h))
        v0 = float(sim.mesh.volumes()[0])
        drift, motion = 0.0, []
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step()
            drift = max(drift, abs(float(sim.mesh.volumes()[0]) / v0 - 1))
            u = sim.mesh.velocity - sim.mesh.velocity.mean(0)
            motion.append(float(np.linalg.norm(u, axis=1).mean()))
        rt = time.perf_counter() - t0
        m = np.asarray(motion)
        out.append(_point("volume_correction_modes", "Volume correction: global against local+global (Fig 2.8)",
                          mode, dict(mode=mode, steps=steps, dt_s=1e-3, edge_length_mm=h), rt, drift,
                          "volume_relative_drift_max", "recorded initial volume (§2.3.4)",
                          dict(timings_s=dict(sim.timings), triangles=sim.mesh.n_faces,
                               surface_motion_mean_mm_s=float(m.mean()),
                               surface_motion_late_mm_s=float(m[len(m) // 2:].mean()))))
    return out


def speed(quick: bool, threads, sizes=(20000, 50000), steps=None, preconditioners=("ic", "jacobi")):
    """Whole steps per second with ~sizes triangles: sessile drops (5120 triangles each at
    the start, ~5050 once resting, the contact patch meshed coarser) on a plane, gravity on,
    every operator active (merge tests run, boxes apart)."""
    steps = steps or (20 if quick else 60)
    out = []
    h = 0.066
    for target, pc in [(t, p) for t in sizes for p in preconditioners]:
        n = max(1, round(target / 5050))
        pieces = [sphere_piece(1.0, h, ((k % 5) * 3.2, (k // 5) * 3.2, 0.99)) for k in range(n)]
        m0 = rebuild_mesh(pieces, [0.0] * n)
        solids = _core.DropSolids()
        solids.add_plane([0, 0, 0], [0, 0, 1])
        if threads:
            _core.set_num_threads(int(threads))
        sim = DropSim(m0.V, m0.F, dt=1e-3, gamma=1.0, solids=solids, gravity=9810.0, damping=5.0,
                      theta_r=90.0, theta_a=90.0, contact_gain=1000.0, relaxation=0.5,
                      remesh=dict(l_min=h / 2, l_max=1.5 * h, patch_weight=0.5), preconditioner=pc)
        for _ in range(5):            # settle the first contact
            sim.step()
        sim.timings.clear()
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step()
        rt = time.perf_counter() - t0
        sps = steps / rt
        # the error these steps bought: each drop's volume against its rest volume (§2.3.4)
        drift = float(np.max(np.abs(np.asarray(sim.mesh.volumes()) / np.asarray(sim.mesh.rest_volume) - 1.0)))
        out.append(_point("speed_20k_50k", "Speed: whole steps per second (simulation only)",
                          f"{sim.mesh.n_faces} triangles, {pc}", dict(target_triangles=target, drops=n, steps=steps,
                                                                      threads=_core.get_num_threads(),
                                                                      preconditioner=pc),
                          rt, drift, "volume_relative_drift_max (end of the timed steps, worst drop)",
                          "each drop's rest volume; speed target issue 6: 20k ≥ 60 steps/s, 50k ≥ 30",
                          dict(timings_s={k: v / steps for k, v in sim.timings.items()}, triangles=sim.mesh.n_faces,
                               steps_per_s=sps, timings_per_step=True,
                               # the machine is shared: the load the number was measured under
                               load_average_1min=float(os.getloadavg()[0]), cpu_count=os.cpu_count())))
    return out


def operators_left_out(quick: bool, threads, frames: int | None = None):
    """Rain on glass: merge tests only where drop boxes overlap (scene-driven) against
    --all-operators (every pair of drops tested on all faces). Same merges, same mesh:
    the error is the largest vertex difference at the end (0 when the runs agree)."""
    frames = frames or (60 if quick else 200)
    runs = {}
    for forced in (False, True):
        t0 = time.perf_counter()
        r = droplets(DropletInputs(scene="rain-on-glass", frames=frames, threads=threads, all_operators=forced,
                                   check_mesh=False))
        runs[forced] = (r, time.perf_counter() - t0)
    a, b = runs[False][0], runs[True][0]
    same_shape = a.V.shape == b.V.shape and a.F.shape == b.F.shape
    diff = float(np.abs(a.V - b.V).max()) if same_shape else float("inf")
    out = []
    for forced, (r, rt) in runs.items():
        d = r.report.data
        det = dict(timings_s=_op_timings(r.report), triangles=d["mesh"]["triangles"],
                   merges=d["topology"]["merges"], drops_end=d["topology"].get("drops_end"),
                   operator_merging=d["operators"]["used"].get("merging"))
        if forced:
            det.update(scene_driven_runtime_s=runs[False][1], saving_s=rt - runs[False][1],
                       merging_s=d["timings_s"].get("op_merging"),
                       scene_driven_merging_s=a.report.data["timings_s"].get("op_merging"),
                       same_mesh_size=same_shape)
        out.append(_point("operators_left_out", "Rain on glass: merge tests only for drops whose boxes overlap, "
                          "against --all-operators", "--all-operators" if forced else "scene-driven",
                          dict(all_operators=forced, frames=frames, dt_s=1e-3), rt, diff if forced else None,
                          "max vertex difference against the scene-driven run (mm)",
                          "the scene-driven run (no merge test for drops whose boxes are apart)", det))
    return out


CASES = {"shrinking_sphere_refinement": shrinking_sphere, "sessile_contact_angle": sessile,
         "volume_correction_modes": volume_modes, "speed_20k_50k": speed, "operators_left_out": operators_left_out}


def run(quick: bool, scene_dir: Path, threads: int | None, progress: Callable[[float, str], None],
        cases: list[str] | None = None) -> list[dict]:
    """The droplet cases (all, or the named `cases`, a config for tests); `scene_dir` is
    unused (the scenes are generated)."""
    unknown = set(cases or ()) - set(CASES)
    if unknown:
        raise ValueError(f"unknown droplets bench case(s): {', '.join(sorted(unknown))}")
    cases = [(name, CASES[name]) for name in (cases or CASES)]
    points: list[dict] = []
    for k, (name, fn) in enumerate(cases):
        progress(k / len(cases), f"droplets: {name}")
        points += fn(quick, threads)
    progress(1.0, "droplets: done")
    return points
