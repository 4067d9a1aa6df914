"""Error against run time for the water drops (thesis ch. 2), for `fabsim bench`.

`run(quick, scene_dir, threads, progress)` returns one dict per measured point (the
contract of sim/bench/runner.py): pipeline, case, case_title, label, parameters, runtime_s,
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

from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import DropSim, droplets
from fabsim.sim.droplets.merge import rebuild_mesh
from fabsim.sim.droplets.scenes import capsule_piece, sphere_piece
from fabsim.sim.bench.tables import run_parts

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


def column_mode_growth(wavelength_over_2pi_r: float, radius=0.3, length=12.0, edge=0.05, dt=1e-3, gamma=1.0,
                       amplitude=0.02, steps=40, fit_steps=30) -> dict:
    """Rayleigh–Plateau in the model: a resting column of `radius` with one sinusoidal radius
    perturbation of wavelength λ = wavelength_over_2pi_r · 2πr and relative `amplitude`
    (no damping, no viscosity, global volume correction, remeshing on). The mode's relative
    amplitude is fitted on the middle half of the column every step.

    The model's own dispersion relation: the curvature flow's displacement D = γ dt Δx is
    added to the velocity as D/dt, so a surface point accelerates at (γ/dt)·Δx (eq 2.4-2.5
    with the velocity update of §2.3.2). For r = r0 + ε cos kz that is ε'' = (γ/dt)(1/r0² − k²) ε
    (discretely ε_{n+1} − 2ε_n + ε_{n−1} = c ε_n, c = γ dt (1/r0² − k²)): modes longer than
    2πr grow (Plateau's criterion, as for real jets), shorter ones oscillate, and the fastest
    is the longest — unlike a real jet, whose interior flow makes long modes heavy and puts
    the fastest at λ = 9.01 r. Starting from rest the amplitude follows cosh(σt); σ is fitted
    to it. Returns the measured and the model's growth rate [1/s] and the amplitudes."""
    from scipy.optimize import minimize_scalar

    lam = wavelength_over_2pi_r * 2 * math.pi * radius
    k = 2 * math.pi / lam
    V, F, _ = capsule_piece(radius, length, edge, np.random.default_rng(0), 0.0)
    side = np.abs(V[:, 2]) <= length / 2
    V[side, :2] *= (1 + amplitude * np.cos(k * V[side, 2]))[:, None]
    sim = DropSim(V, F, dt=dt, gamma=gamma, damping=0.0, viscosity=0.0, volume_correction="global",
                  relaxation=0.5, remesh=dict(l_min=edge / 2, l_max=1.5 * edge))
    amps = []
    for _ in range(steps):
        P = sim.mesh.V
        mid = np.abs(P[:, 2]) < length / 4
        z, rr = P[mid, 2], np.hypot(P[mid, 0], P[mid, 1])
        c, *_ = np.linalg.lstsq(np.c_[np.ones_like(z), np.cos(k * z), np.sin(k * z)], rr, rcond=None)
        amps.append(math.hypot(c[1], c[2]) / c[0])
        sim.step()
    amps = np.asarray(amps)
    t = np.arange(len(amps)) * dt
    n = min(fit_steps, len(amps))
    sigma = minimize_scalar(lambda g: np.sum((np.log(amps[:n] / amps[0]) - np.log(np.cosh(g * t[:n]))) ** 2),
                            bounds=(0.0, 10.0 / dt), method="bounded").x
    c = gamma * dt * (1 / radius ** 2 - k ** 2)
    root = (2 + c + math.sqrt((2 + c) ** 2 - 4)) / 2 if c > 0 else 1.0
    return dict(wavelength_mm=lam, k_r=k * radius, growth_measured_1_s=float(sigma),
                growth_model_1_s=math.log(root) / dt, amplitude_start=float(amps[0]), amplitude_end=float(amps[-1]),
                amplitude_max=float(amps.max()), steps=steps, dt_s=dt, timings_s=dict(sim.timings),
                triangles=sim.mesh.n_faces)


def rayleigh_plateau(quick: bool, threads):
    """The column instability: (1) growth rates of single modes against the model's dispersion
    relation (column_mode_growth), (2) the faucet's pinched-off drops against Rayleigh–Plateau's
    fastest mode λ = 9.01 r (reported; the model has no reason to select it, see above)."""
    if threads:
        _core.set_num_threads(int(threads))
    out = []
    for q in ((0.7, 1.5, 3.0) if quick else (0.7, 1.2, 1.5, 2.0, 3.0, 4.0)):
        t0 = time.perf_counter()
        g = column_mode_growth(q)
        rt = time.perf_counter() - t0
        stable = g["growth_model_1_s"] == 0.0
        err = g["amplitude_end"] / g["amplitude_start"] if stable else \
            abs(g["growth_measured_1_s"] / g["growth_model_1_s"] - 1)
        out.append(_point("rayleigh_plateau", "Rayleigh–Plateau: column modes and the faucet's drops",
                          f"mode λ = {q:g}·2πr", dict(wavelength_over_2pi_r=q, radius_mm=0.3, edge_mm=0.05), rt, err,
                          "amplitude_end_over_start (stable mode)" if stable else "growth_rate_relative_error",
                          "ε'' = (γ/dt)(1/r² − k²) ε (the model's dispersion relation; Plateau: λ > 2πr grows)", g))
    t0 = time.perf_counter()
    r = droplets(DropletInputs(scene="faucet", frames=120 if quick else 200, threads=threads, check_mesh=False))
    rt = time.perf_counter() - t0
    e = r.report.data["error"]
    lm = e["drop_column_length_mean_mm"]
    out.append(_point("rayleigh_plateau", "Rayleigh–Plateau: column modes and the faucet's drops",
                      "faucet drops", dict(column_radius_mm=e["column_radius_mm"],
                                           column_length_mm=r.report.data["inputs"]["resolved"]["column_length"],
                                           frames=r.report.data["performance"]["frames"]), rt,
                      None if lm is None else abs(lm / e["rayleigh_plateau_wavelength_mm"] - 1),
                      "column_length_per_drop_relative_to_9.01r",
                      "Rayleigh–Plateau fastest mode λ = 9.01 r (not selected by the surface-only model)",
                      dict({k: e.get(k) for k in ("main_drops", "final_drops", "drop_column_length_mean_mm",
                                                  "drop_column_length_std_mm", "drop_spacing_mean_mm",
                                                  "drop_spacing_std_mm", "drop_gaps",
                                                  "rayleigh_plateau_wavelength_mm")},
                           timings_s=_op_timings(r.report), triangles=r.report.data["mesh"]["triangles"])))
    return out


CASES = {"shrinking_sphere_refinement": shrinking_sphere, "sessile_contact_angle": sessile,
         "volume_correction_modes": volume_modes, "speed_20k_50k": speed, "operators_left_out": operators_left_out,
         "rayleigh_plateau": rayleigh_plateau}


def run(quick: bool, scene_dir: Path, threads: int | None, progress: Callable[[float, str], None],
        cases: list[str] | None = None) -> list[dict]:
    """The droplet cases (all, or the named `cases`, a config for tests); `scene_dir` is
    unused (the scenes are generated)."""
    unknown = set(cases or ()) - set(CASES)
    if unknown:
        raise ValueError(f"unknown droplets bench case(s): {', '.join(sorted(unknown))}")
    parts = [(f"droplets: {name}", lambda p, fn=CASES[name]: fn(quick, threads)) for name in (cases or CASES)]
    return run_parts(parts, progress, "droplets: done")
