"""Real-time water drops on deformable surface meshes (thesis ch. 2, SPEC §A).

One pipeline function, `droplets(inputs, progress, cancel)`, called the same way
by the CLI and the tests; `run_droplets` also writes `report.json` (and, with
`save_frames`, `frames/00000.ply` ...) into a folder atomically.

A time step applies the operators in the thesis order (Fig 2.2), each in the C++
core (`fabsim._core.drop_*`):

1. external forces (§2.3.1): gravity and inertia, solid projection with the
   inelastic update (eq 2.1) and friction (eq 2.2), the solid's support of a
   resting drop (not in the thesis, see core/drops/external_forces.h), viscous damping (eq 2.3);
2. implicit mean-curvature flow (§2.3.2, eq 2.5), IC-preconditioned CG;
3. contact angle (§2.3.3, eq 2.8), with receding/advancing hysteresis;
4. volume correction (§2.3.4): rigid velocity removed, local (eq 2.9-2.11)
   and/or global (d = ΔV/A) correction, rigid velocity added back;
5. tangential relaxation (not in the thesis: keeps triangles shaped);
6. merging (§2.4.3): boxes, edge–face tests, Boolean union (sim/droplets/merge.py);
7. remeshing (§2.4.1) with the pinch-off split (§2.4.2) inside it.

Scenes (sim/droplets/scenes.py): `shrinking-sphere` (eq 2.4 verification: pure
curvature flow, r² = r0² − 4γt until r = r0/2), `sessile` (a drop relaxing to a
spherical cap of its volume at the contact angle, gravity off by default),
`two-drops`, `hydrophilic-impact`, `lotus-leaf`, `rain-on-glass`, `faucet`,
`drop-on-model --model FILE`.

Units: mm, s, mm/s², degrees at the interface. `surface_tension` is the
curvature-flow coefficient γ of eq 2.4 [mm²/s].
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from fabsim import _core

from fabsim.sim import resource_guard
from fabsim.sim.errors import Cancelled, InputError, SolverError
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.report import Report, plain
from fabsim.sim.droplets.inputs import DropletInputs, PIN_SPEED_MM_S
from fabsim.sim.options import format_value, option_name
from fabsim.sim.droplets.merge import merge_touching, rebuild_mesh
from fabsim.sim.droplets.scenes import BUILDERS
from fabsim.sim.ply_io import write_ply

Progress = Callable[[float, str], None]


@dataclass
class DropletResult:
    inputs: DropletInputs
    report: Report
    V: np.ndarray                        # (n,3) final positions [mm]
    F: np.ndarray                        # (m,3)
    history: dict = field(default_factory=dict)  # per-frame series (time, radius, volume, angle ...)
    frames: list = field(default_factory=list)   # [(V, F)] per frame when save_frames


# ---------------------------------------------------------------- meshes

class DropSim:
    """One scene's drop mesh, solids and parameters; `step()` applies the operators in the
    thesis order (Fig 2.2: §2.3 deformation, then §2.4 topology: merge, then remesh with the
    pinch-off split inside it) and accumulates their time in `timings` (s per operator)."""

    def __init__(self, V, F, *, dt, gamma, solids=None, gravity=0.0, gravity_dir=(0.0, 0.0, -1.0),
                 damping=0.4, viscosity=0.05, friction=0.0, theta_r=None, theta_a=None, contact_gain=0.0,
                 pin_speed=PIN_SPEED_MM_S,
                 volume_correction="global", relaxation=0.0, inertia=True, cg_tolerance=1e-8,
                 cg_max_iterations=200, remesh=None, merge=True, check_mesh=False, support=True,
                 fold_repair=True, preconditioner="ic", merge_cull_boxes=True, resample=True):
        self.mesh = _core.DropMesh(V, F)
        self.solids = solids
        self.dt, self.gamma = float(dt), float(gamma)
        gd = np.asarray(gravity_dir, float)
        self.g = float(gravity) * gd / np.linalg.norm(gd)
        self.mu, self.eta, self.friction = float(damping), float(viscosity), float(friction)
        self.theta_r, self.theta_a, self.alpha = theta_r, theta_a, float(contact_gain)
        self.pin_speed = float(pin_speed)
        # θr = θa = 180°: no adhesion, the flow may lift contact points off (mean_curvature_flow)
        self.non_wetting = solids is not None and theta_r is not None and min(theta_r, theta_a) >= 180.0
        self.volume_mode = volume_correction
        self.relaxation = float(relaxation)
        self.inertia = inertia
        self.cg_tolerance, self.cg_max_iterations = cg_tolerance, cg_max_iterations
        # remesh: None (off) or dict(l_min, l_max, patch_weight, flips, split_necks)
        self.remesh = remesh
        self.merge = merge
        self.merge_cull_boxes = merge_cull_boxes
        self.support = support
        self.fold_repair = fold_repair
        self.resample = resample
        self._fold_streak = 0   # consecutive steps that ended with folds left after the repair
        self.preconditioner = preconditioner
        # bound on one vertex's curvature-flow displacement per step: the longest edge
        # the remesher allows (an honest step never moves a vertex by an edge)
        self.max_displacement = float(remesh["l_max"]) if remesh else 0.0
        self.check_mesh = check_mesh
        self.timings: dict[str, float] = {}
        self.t = 0.0
        self.steps = 0
        self.cg_worst = dict(iterations=0, residual=0.0, unconverged_steps=0)
        self.eta_capped = False
        self.last_angles = (np.zeros(0, np.int32), np.zeros(0))
        self.topology = dict(merges=0, merges_postponed=0, pinch_offs=0, tetrahedra_removed=0, fragments_removed=0,
                             collapses=0,
                             splits=0, flips=0, refused_collapses=0, volume_removed_mm3=0.0,
                             folds_repaired=0, creases_repaired=0, fold_repairs_grown=0, pins_released_sliding=0, remesh_capped_steps=0, flow_displacements_capped=0,
                             volume_steps_capped=0, film_vertices_held=0, remesh_repeated=0,
                             drops_resampled=0)
        self.health_worst = dict(non_manifold_edges=0, inconsistent_edges=0, inverted_faces=0,
                                 degenerate_faces=0, non_finite_vertices=0)
        self.health_bad_steps = 0
        self.min_angle_deg = 180.0
        self.hooks = []   # callables(sim) run at the start of each step (spawning, wiper, removal)

    @property
    def F(self):
        return self.mesh.F

    def _timed(self, name, fn, *args, **kw):
        t = time.perf_counter()
        out = fn(*args, **kw)
        self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t
        return out

    def step(self) -> None:
        for h in self.hooks:
            h(self)
        m, dt = self.mesh, self.dt
        if m.n_faces == 0:
            self.t += dt
            self.steps += 1
            return
        if self.inertia:  # §2.3.1
            self._timed("external_forces", _core.drop_gravity, m, self.g, dt)
            if self.solids is not None:
                sc = self._timed("external_forces", _core.drop_solid_contact, m, self.solids, dt, self.friction)
                self.topology["film_vertices_held"] += sc["film_held"]
                if self.support:
                    self._timed("external_forces", _core.drop_rigid_support, m, dt)
            if self.mu > 0 or self.eta > 0:
                eta = self._timed("external_forces", _core.drop_viscous_damping, m, dt, self.mu, self.eta)
                self.eta_capped |= eta < self.eta
        st = self._timed("mean_curvature_flow", _core.drop_mean_curvature_flow, m, self.gamma, dt,
                         self.cg_tolerance, self.cg_max_iterations, self.inertia, self.max_displacement,
                         self.preconditioner, self.non_wetting)
        self.topology["flow_displacements_capped"] += st["capped"]
        self.cg_worst["iterations"] = max(self.cg_worst["iterations"], st["iterations"])
        self.cg_worst["residual"] = max(self.cg_worst["residual"], st["residual"])
        if not st["converged"]:
            self.cg_worst["unconverged_steps"] += 1
        if self.solids is not None and self.theta_r is not None:
            ids, ang, sliding = self._timed("contact_angle", _core.drop_contact_angle, m, self.theta_r,
                                            self.theta_a, self.alpha, dt, True, self.pin_speed)
            self.last_angles = (ids, ang)
            self.topology["pins_released_sliding"] += sliding
        if self.volume_mode != "none":
            vc = self._timed("volume_correction", _core.drop_volume_correction, m, dt,
                             self.volume_mode == "local+global", True)
            self.topology["volume_steps_capped"] += vc["capped"]
        if self.relaxation > 0:
            self._timed("tangential_relaxation", _core.drop_tangential_relaxation, m, self.relaxation)
        if self.merge and m.n_drops > 1:  # §2.4.3 before the remeshing

            new, merged, postponed = self._timed("merging", merge_touching, m, self.merge_cull_boxes)
            self.topology["merges"] += merged
            self.topology["merges_postponed"] += postponed
            self.mesh = m = new
        if self.remesh is not None:  # §2.4.1 with §2.4.2 inside
            self._remesh_pass()
        if self.fold_repair and self.inertia:
            fr = self._timed("fold_repair", _core.drop_repair_folds, self.mesh, 20, FOLD_CREASE_DEG, FOLD_GROW_RINGS)
            self.topology["folds_repaired"] += fr["found"]
            self.topology["creases_repaired"] += fr["creases"]
            self.topology["fold_repairs_grown"] += fr["grown"]
            # A fold the local repair cannot undo (a crease after a crash, caps across a neck)
            # has had its corners moved to their ring centroids, which leaves edges outside
            # [l_min, l_max]: the remeshing runs again there and the repair after it (twice at
            # most; counted in bounded.remesh_repeated).
            for _ in range(REPAIR_REPEATS):
                if not fr["remaining"] or self.remesh is None:
                    break
                self._remesh_pass()
                fr = self._timed("fold_repair", _core.drop_repair_folds, self.mesh, 100, FOLD_CREASE_DEG, FOLD_GROW_RINGS)
                self.topology["fold_repairs_grown"] += fr["grown"]
                self.topology["remesh_repeated"] += 1
            # A free drop still folded after the repair for RESAMPLE_AFTER_STEPS steps in a row (a
            # crumpled patch on a big merged drop running off the plate) is resampled (Müller 2009).
            if self.remesh is not None and self.resample:
                self._fold_streak = self._fold_streak + 1 if fr["remaining"] else 0
                if self._fold_streak >= RESAMPLE_AFTER_STEPS:
                    self._resample_folded()
        if self.check_mesh:
            self._timed("mesh_check", self._check)
        self.t += dt
        self.steps += 1

    def _resample_folded(self):
        """Resample the free drops that hold folded faces (core/drops/resample.cpp: winding-number
        inside/outside on a grid of RESAMPLE_SPACING h, marching tetrahedra), then remesh once (the
        extraction's slivers) and repair folds; attached drops are left alone."""
        m = self.mesh
        faces = np.asarray(_core.drop_folded_faces(m), dtype=np.int64)
        if not len(faces):
            return
        dv, att = m.drop_of_vertex, np.asarray(m.attached, bool)
        folded = np.unique(dv[m.F[faces, 0]])
        held = np.unique(dv[att & (dv >= 0)])
        free = [int(d) for d in folded if d not in held]
        if not free:
            return
        h = 0.5 * (self.remesh["l_min"] + self.remesh["l_max"])
        st = self._timed("resample", _core.drop_resample, m, free, RESAMPLE_SPACING * h)
        if not st["drops"]:
            return
        self.topology["drops_resampled"] += st["drops"]
        self._fold_streak = 0
        self._remesh_pass()
        fr = self._timed("fold_repair", _core.drop_repair_folds, self.mesh, 100, FOLD_CREASE_DEG, FOLD_GROW_RINGS)
        self.topology["fold_repairs_grown"] += fr["grown"]

    def _remesh_pass(self):
        r = self.remesh
        st = self._timed("remeshing", _core.drop_remesh, self.mesh, r["l_min"], r["l_max"], r.get("patch_weight", 1.0),
                         r.get("flips", True), r.get("split_necks", True))
        for k in ("pinch_offs", "tetrahedra_removed", "fragments_removed", "collapses", "splits", "flips",
                  "refused_collapses"):
            self.topology[k] += st[k]
        self.topology["volume_removed_mm3"] += st["volume_removed"]
        self.topology["remesh_capped_steps"] += int(st["capped"])

    def _check(self):
        h = _core.drop_mesh_health(self.mesh)
        bad = False
        for k in self.health_worst:
            self.health_worst[k] = max(self.health_worst[k], h[k])
            bad |= h[k] > 0
        self.health_bad_steps += bad
        self.min_angle_deg = min(self.min_angle_deg, h["min_angle_deg"])
        if h["non_finite_vertices"]:
            raise SolverError(f"droplets: non-finite vertex position at step {self.steps + 1}")

    def contact_angles(self):
        """(vertex ids, angles in degrees) of the contact points, measured, nothing moved."""
        ids, ang, _ = _core.drop_contact_angle(self.mesh, 0.0, 180.0, 0.0, self.dt, False)
        return ids, ang


# ---------------------------------------------------------------- the pipeline

# α of eq 2.8 per mm of drop radius [1/s² per rad]: the contact line of a 1 mm drop
# accelerates at 1000 mm/s² per radian of angle error.
CONTACT_GAIN_PER_MM = 1000.0
# bytes per surface triangle (resource_guard): the mesh, its operators and the CG's vectors,
# a measured peak with margin
DROP_BYTES_PER_TRIANGLE = 3000
G_MM_S2 = 9810.0

# One place for each scene's defaults (the user's options override them).
# damping μ: the thesis' 0.3-0.5 /s where the scene is dynamic; the verification drops use
# μ = 50/s so they come to rest within the run (their shape modes ring at tens of rad/s).
SCENE_DEFAULTS = {
    # frames: until r0/2 for the defaults (t = 3 r0² / 16 γ = 0.1875 s at dt 1 ms)
    # remesh off: the verification measures the flow's error alone (the icosphere stays uniform)
    "shrinking-sphere": dict(frames=190, surface_tension=1.0, edge_length=0.08, gravity=0.0, damping=0.0,
                             remesh=False),
    "sessile": dict(frames=600, surface_tension=1.0, edge_length=0.1, gravity=0.0, damping=50.0),
    "two-drops": dict(frames=300, surface_tension=1.0, edge_length=0.1, gravity=0.0, damping=0.4,
                      impact_speed=20.0),
    "hydrophilic-impact": dict(frames=400, surface_tension=1.0, edge_length=0.1, gravity=G_MM_S2, damping=5.0,
                               impact_speed=200.0),
    "lotus-leaf": dict(frames=400, surface_tension=1.0, edge_length=0.12, gravity=G_MM_S2, damping=5.0,
                       impact_speed=100.0, drops=12, tilt_deg=10.0),
    "rain-on-glass": dict(frames=600, surface_tension=1.0, edge_length=0.12, gravity=G_MM_S2, damping=5.0,
                          drops=40, tilt_deg=60.0),
    # faucet: gravity is in the moving frame's stretching (stretch_rate), not in g
    "faucet": dict(frames=200, surface_tension=1.0, edge_length=0.06, gravity=0.0, damping=0.4,
                   column_radius=0.3, column_length=32.0, stretch_rate=15.0),
    "drop-on-model": dict(frames=400, surface_tension=1.0, edge_length=0.12, gravity=G_MM_S2, damping=5.0,
                          drops=8),
}
SCENES = tuple(SCENE_DEFAULTS)


def _validate(inp: DropletInputs) -> dict:
    if inp.scene not in SCENES:
        raise InputError(None, f"unknown scene '{inp.scene}' (known: {', '.join(SCENES)})")
    d = dict(SCENE_DEFAULTS[inp.scene])
    keys = set(d) | {"impact_speed", "drops", "tilt_deg", "column_radius", "column_length", "remesh", "stretch_rate"}
    p = {k: (getattr(inp, k) if getattr(inp, k, None) is not None else d.get(k)) for k in keys}
    checks = [("frames", p["frames"] >= 1), ("dt", inp.dt > 0 and math.isfinite(inp.dt)),
              ("surface_tension", p["surface_tension"] > 0 and math.isfinite(p["surface_tension"])),
              ("edge_length", p["edge_length"] > 0 and math.isfinite(p["edge_length"])),
              ("radius", inp.radius > 0 and math.isfinite(inp.radius)),
              ("steps_per_frame", inp.steps_per_frame >= 1), ("damping", p["damping"] >= 0),
              ("gravity", p["gravity"] >= 0 and math.isfinite(p["gravity"])),
              ("viscosity", inp.viscosity >= 0), ("friction", inp.friction >= 0),
              ("pin_speed", inp.pin_speed >= 0 and not math.isnan(inp.pin_speed)),
              ("contact_angle", 0.0 <= inp.contact_angle <= 180.0),
              ("patch_weight", inp.patch_weight > 0 and math.isfinite(inp.patch_weight)),
              ("relaxation", 0.0 <= inp.relaxation <= 1.0),
              ("contact_gain", inp.contact_gain is None or (inp.contact_gain >= 0 and math.isfinite(inp.contact_gain))),
              ("impact_speed", p["impact_speed"] is None or (p["impact_speed"] >= 0 and math.isfinite(p["impact_speed"]))),
              ("drops", p["drops"] is None or 1 <= p["drops"] <= 2000),
              ("tilt_deg", p["tilt_deg"] is None or 0 <= p["tilt_deg"] < 90),
              ("column_radius", p["column_radius"] is None or p["column_radius"] > 0),
              ("column_length", p["column_length"] is None or p["column_length"] > 0),
              ("stretch_rate", p["stretch_rate"] is None or (p["stretch_rate"] >= 0 and math.isfinite(p["stretch_rate"])))]
    for name, ok in checks:
        if not ok:
            raise InputError(None, f"{option_name(DropletInputs, name)}: out of range")
    if inp.volume_correction not in ("none", "global", "local+global"):
        raise InputError(None, "--volume-correction must be none, global or local+global")
    size = p["column_radius"] if inp.scene == "faucet" else inp.radius
    if p["edge_length"] > size:
        raise InputError(None, f"--edge-length {p['edge_length']} mm is larger than the drop radius {size} mm")
    th = inp.contact_angle
    th_r = inp.receding_angle if inp.receding_angle is not None else th
    th_a = inp.advancing_angle if inp.advancing_angle is not None else th
    if not 0 <= th_r <= th_a <= 180:
        raise InputError(None, f"--receding-angle {th_r:g}, --advancing-angle {th_a:g}: need 0 ≤ receding ≤ advancing "
                               "≤ 180°")
    p["contact"] = (th_r, th_a)
    if p["remesh"] is None:
        p["remesh"] = True
    resource_guard.check([surface_need(inp, p)])
    return p


def surface_need(inp: DropletInputs, p: dict) -> resource_guard.Need:
    """The drops' surface mesh (resource_guard): area over the area of a triangle of
    edge --edge-length, with room for the remesher's shorter edges."""
    h, mm = p["edge_length"], format_value
    if inp.scene == "faucet":
        rc, length = p["column_radius"], p["column_length"]
        area = 2 * math.pi * rc * (length + 2 * rc)
        what = f"--column-radius {mm(rc)} mm, --column-length {mm(length)} mm"
    else:
        n = p["drops"] or (2 if inp.scene == "two-drops" else 1)
        area, what = n * 4 * math.pi * inp.radius ** 2, f"{n} drop(s) of --radius {mm(inp.radius)} mm"
    triangles = 2 * area / (math.sqrt(3) / 4 * h * h)
    return resource_guard.Need(f"the drop surface (--edge-length {mm(h)} mm over {what})", triangles, "triangles",
                               DROP_BYTES_PER_TRIANGLE)


def build_drop_sim(inputs: DropletInputs, p: dict | None = None):
    """The scene's drops, solids and operators as a DropSim ready to step: what `droplets()`
    runs, and what the live view (sim/droplets/view.py) steps interactively.
    p: the resolved parameters of `_validate(inputs)` (computed when None).
    Returns (sim, scene, setup) with setup = dict(remesh, volume_correction, contact_gain)."""
    p = _validate(inputs) if p is None else p
    gamma, dt = float(p["surface_tension"]), float(inputs.dt)
    scene = BUILDERS[inputs.scene](p, inputs)

    if not scene.pieces:
        raise InputError(None, f"{inputs.scene}: no drop could be placed")
    mesh0 = rebuild_mesh(scene.pieces, [0.0] * len(scene.pieces))
    h = p["edge_length"]
    remesh = None
    if p["remesh"]:
        remesh = dict(l_min=REMESH_L_MIN * h, l_max=REMESH_L_MAX * h,
                      patch_weight=inputs.patch_weight if scene.solids is not None else 1.0,
                      flips=True, split_necks=inputs.split)
    alpha = inputs.contact_gain if inputs.contact_gain is not None else CONTACT_GAIN_PER_MM * inputs.radius
    vmode = scene.volume_correction or inputs.volume_correction
    sim = DropSim(mesh0.V, mesh0.F, dt=dt, gamma=gamma, solids=scene.solids, gravity=p["gravity"],
                  gravity_dir=scene.gravity_dir, damping=p["damping"], viscosity=inputs.viscosity,
                  friction=inputs.friction, pin_speed=inputs.pin_speed,
                  theta_r=scene.contact[0] if scene.contact else None,
                  theta_a=scene.contact[1] if scene.contact else None, contact_gain=alpha,
                  volume_correction=vmode, relaxation=inputs.relaxation if scene.inertia else 0.0,
                  inertia=scene.inertia, cg_tolerance=inputs.cg_tolerance,
                  cg_max_iterations=inputs.cg_max_iterations, remesh=remesh,
                  merge=inputs.merge, check_mesh=inputs.check_mesh, support=inputs.support,
                  preconditioner=inputs.preconditioner, merge_cull_boxes=not inputs.all_operators)
    sim.mesh.velocity = mesh0.velocity
    if inputs.scene in ("sessile",):
        sim.mesh.rest_volume = [scene.notes["volume_mm3"]]
    sim.hooks = list(scene.hooks)
    return sim, scene, dict(remesh=remesh, volume_correction=vmode, contact_gain=alpha)


def droplets(inputs: DropletInputs, progress: Progress | None = None,
             cancel: Callable[[], bool] | None = None) -> DropletResult:
    progress = progress or (lambda f, m: None)
    p = _validate(inputs)
    if inputs.threads:
        _core.set_num_threads(int(inputs.threads))
    frames = int(p["frames"])
    report = Report("droplets", dict(inputs=asdict(inputs), resolved=p))
    history: dict[str, list] = {"t": [], "triangles": [], "drops": [], "volume": [], "rest_volume": []}
    saved = []

    with report.stage("setup"):
        sim, scene, setup = build_drop_sim(inputs, p)
        remesh, vmode, alpha = setup["remesh"], setup["volume_correction"], setup["contact_gain"]
        report.update("inputs", dict(contact_gain=alpha, scene=scene.notes,
                                     receding_angle=scene.contact[0] if scene.contact else None,
                                     advancing_angle=scene.contact[1] if scene.contact else None,
                                     remesh=remesh, volume_correction_used=vmode))
        _operators(report, inputs, p, scene, sim, remesh, vmode, alpha)
        history["volume0"] = float(sum(sim.mesh.volumes()))

    frame_times, step_times = [], []
    max_volume_drift = 0.0
    with report.stage("simulate"):
        for frame in range(frames):
            if cancel is not None and cancel():
                raise Cancelled("droplets run cancelled")
            tf = time.perf_counter()
            for _ in range(inputs.steps_per_frame):
                ts = time.perf_counter()
                sim.step()
                step_times.append(time.perf_counter() - ts)
                if not np.isfinite(sim.mesh.V).all():
                    raise SolverError(f"droplets: non-finite vertex position at step {sim.steps}")
            frame_times.append(time.perf_counter() - tf)
            m = sim.mesh
            vols = m.volumes()
            rest = float(sum(m.rest_volume))
            history["t"].append(sim.t)
            history["triangles"].append(m.n_faces)
            history["drops"].append(m.n_drops)
            history["volume"].append(float(sum(vols)))
            history["rest_volume"].append(rest)
            if rest > 0 and vmode != "none":
                max_volume_drift = max(max_volume_drift, abs(float(sum(vols)) - rest) / rest)
            if scene.frame_measure:
                scene.frame_measure(sim, history)
            if inputs.save_frames:
                saved.append((m.V.copy(), m.F.copy()))
            progress((frame + 1) / frames, f"frame {frame + 1}/{frames}")

    with report.stage("measure"):
        m = sim.mesh
        report.set("mesh", dict(vertices=m.n_vertices, triangles=m.n_faces, drops=m.n_drops,
                                triangles_over_time=history["triangles"], drops_over_time=history["drops"],
                                min_angle_deg=sim.min_angle_deg if inputs.check_mesh else None))
        st = np.asarray(step_times) if step_times else np.zeros(1)
        ft = np.asarray(frame_times) if frame_times else np.zeros(1)
        report.set("performance", dict(steps=sim.steps, frames=frames, steps_per_s=float(len(st) / max(st.sum(), 1e-12)),
                                       mean_step_s=float(st.mean()), worst_step_s=float(st.max()),
                                       mean_frame_s=float(ft.mean()), worst_frame_s=float(ft.max()),
                                       cg=sim.cg_worst, threads=_core.get_num_threads()))
        for name, t in sim.timings.items():
            report.data["timings_s"]["op_" + name] = t
        report.set("topology", dict(sim.topology))
        err: dict = dict(simulated_time_s=sim.t, mesh_health_worst=dict(sim.health_worst),
                         mesh_bad_steps=sim.health_bad_steps,
                         inverted_triangles=sim.health_worst["inverted_faces"],
                         non_manifold_edges=sim.health_worst["non_manifold_edges"])
        if vmode != "none":
            rest = history["rest_volume"][-1]
            err.update(volume_relative_drift_max=max_volume_drift,
                       volume_relative_drift_final=abs(history["volume"][-1] / rest - 1.0) if rest > 0 else None)
        if scene.final_measure:
            scene.final_measure(sim, history, err, report)
        report.set("error", err)
        if sim.health_bad_steps:
            report.warn(f"mesh check failed after {sim.health_bad_steps} steps: {sim.health_worst}")
        if sim.cg_worst["unconverged_steps"]:
            report.warn(f"CG did not reach {inputs.cg_tolerance:g} in {sim.cg_worst['unconverged_steps']} steps")
        if sim.eta_capped:
            report.warn("η of eq 2.3 was capped for the explicit Laplacian's stability")
        if sim.topology["merges_postponed"]:
            report.warn(f"{sim.topology['merges_postponed']} merges postponed (the union failed, §2.4.3)")
        report.set("bounded", _bounded(sim, inputs))
    report.finish(ok=True)
    history.pop("volume0", None)
    return DropletResult(inputs=inputs, report=report, V=m.V, F=m.F, history=history, frames=saved)


# A fold left after the local repair: remesh + repair again at most this often per step.
REPAIR_REPEATS = 2

# A free-surface edge whose dihedral (angle between the face normals, degrees; 0 flat) exceeds
# this is a near-fold and repaired like a fold: the flow folds a fresh merge seam to 177-179°
# for some steps before a triangle there inverts. 177 chosen on lotus-leaf seeds 0-9 (175-179.5: 4-10):
# 8 -> 6, held-out seeds 10-19 12 -> 2 bad steps of 400; 170 (26 at seeds 0-9) moves so many
# vertices that the repair itself folds the mesh (faucet mesh-health test fails).
FOLD_CREASE_DEG = 177.0

# A fold that outlasts the corner moves (a crumpled fresh seam) is repaired again over a region
# grown by up to this many rings of free vertices, kept only when it leaves fewer folds
# (core/drops/fold_repair.cpp). Default runs, lotus-leaf seeds 0-19 / rain-on-glass seeds 0-8, bad steps:
# 0 rings 8 / 17, 2 rings 3 / 8, 3 rings 1 / 6, 5 rings 1 / 6; growing without the keep-if-fewer
# rule: 2 / 16 with one run of a seam pushed through itself (14 bad steps in a row).
FOLD_GROW_RINGS = 3

# A free drop whose folds outlast the repair for this many steps in a row is resampled
# (core/drops/resample.cpp: generalized winding number on a grid of RESAMPLE_SPACING h, marching
# tetrahedra; the fallback of surface trackers, Müller 2009). The grid spacing is below the
# remesher's l_max = 1.5 h so the extraction keeps every feature the mesh can hold. Default runs,
# bad steps: rain-on-glass seeds 0-19 28 -> 10 (2 drops resampled, seeds 10 and 16; the 10 left
# are on drops still touching the plate, which are not resampled), lotus-leaf seeds 0-19 1 -> 1.
RESAMPLE_AFTER_STEPS = 2
RESAMPLE_SPACING = 0.7

# Remeshing thresholds per target edge h: collapse below h/2, split above 3/2 h — the
# thesis' ratio l_max = 3 l_min (§2.4.1) around the scene's edge length.
REMESH_L_MIN = 0.5
REMESH_L_MAX = 1.5


def _bounded(sim, inputs) -> dict:
    """What the run had to bound to stay finite (stiff cases name it here)."""
    return dict(eta_capped_for_explicit_laplacian=bool(sim.eta_capped),
                cotangent_clamp=float(_core.drop_cot_clamp()) if hasattr(_core, "drop_cot_clamp") else 1e3,
                cg_unconverged_steps=int(sim.cg_worst["unconverged_steps"]),
                collapses_refused=int(sim.topology["refused_collapses"]),
                merges_postponed=int(sim.topology["merges_postponed"]),
                tetrahedra_removed=int(sim.topology["tetrahedra_removed"]),
                fragments_removed=int(sim.topology["fragments_removed"]),
                film_vertices_held=int(sim.topology["film_vertices_held"]),
                remesh_repeated=int(sim.topology["remesh_repeated"]),
                folded_triangles_repaired=int(sim.topology["folds_repaired"]),
                crease_edges_repaired=int(sim.topology["creases_repaired"]),
                fold_repairs_grown=int(sim.topology["fold_repairs_grown"]),
                drops_resampled=int(sim.topology["drops_resampled"]),
                pins_released_sliding=int(sim.topology["pins_released_sliding"]),
                remesh_passes_capped=int(sim.topology["remesh_capped_steps"]),
                flow_displacements_capped=int(sim.topology["flow_displacements_capped"]),
                global_volume_steps_capped=int(sim.topology["volume_steps_capped"]),
                rigid_support=bool(sim.support and sim.solids is not None))


def _operators(report, inputs, p, scene, sim, remesh, vmode, alpha):
    off = dict(scene.operators_off)
    op = report.operator
    if scene.inertia:
        op("external_forces", True, "gravity/inertia (§2.3.1)" + ("" if p["gravity"] else "; gravity is 0 in this scene"))
        if scene.solids is not None:
            op("solid_contact", True, "projection with the inelastic update (eq 2.1)")
            op("friction", inputs.friction > 0, f"eq 2.2, ε = {inputs.friction:g} mm/s² on attached vertices"
               if inputs.friction > 0 else "ε = 0 (--friction): the tangential update is the identity")
            op("rigid_support", inputs.support, "not in the thesis: the solid's support carried through the drop "
               "(the surface-only drop has no interior to carry it; without it a drop under gravity squashes "
               "without bound)" if inputs.support else "switched off (--no-support)")
        else:
            op("solid_contact", False, off.pop("solid_contact", "no solid in the scene"))
            op("friction", False, "no solid in the scene")
        op("viscous_damping", p["damping"] > 0 or inputs.viscosity > 0,
           f"eq 2.3, μ = {p['damping']:g}/s, η = {inputs.viscosity:g} mm²/s")
    else:
        op("external_forces", False, off.pop("external_forces"))
    off.pop("external_forces", None)
    op("mean_curvature_flow", True, "eq 2.5, CG with " + ("incomplete-Cholesky" if inputs.preconditioner == "ic"
       else "diagonal (--preconditioner jacobi, not the thesis')") + " preconditioning, attached vertices held"
       + (" except contact points the flow lifts off (θr = θa = 180°: no adhesion)" if sim.non_wetting
          else " except point contacts the flow lifts off"))
    if scene.contact is not None and scene.solids is not None:
        pin = (f"; contact points inside [θr, θa] sliding slower than {inputs.pin_speed:g} mm/s pinned (no velocity "
               "along the solid), the wetted patch too while the whole line is"
               if scene.contact[0] < scene.contact[1] else "; θr = θa: no band, nothing pinned")
        op("contact_angle", True, f"eq 2.8, θr = {scene.contact[0]}°, θa = {scene.contact[1]}°, α = {alpha:g} mm/s²/rad"
           + pin)
    else:
        op("contact_angle", False, off.pop("contact_angle", "no solid in the scene"))
    off.pop("contact_angle", None)
    if vmode == "none":
        op("volume_correction", False, off.pop("volume_correction", "switched off (--volume-correction none)"))
    else:
        op("volume_correction", True, f"{vmode} (§2.3.4) around the rigid velocity")
    off.pop("volume_correction", None)
    if remesh is not None:
        op("remeshing", True, f"§2.4.1 heap-ordered collapse < {remesh['l_min']:.3g} mm, split > {remesh['l_max']:.3g} mm, "
           f"Delaunay flips, contact line never flipped, contact-patch length weight {remesh['patch_weight']:g}")
        if inputs.split:
            op("splitting", True, "§2.4.2 A–B–E cut inside the short-edge removal, tetrahedra removed")
        else:
            op("splitting", False, "switched off (--no-split)")
    else:
        op("remeshing", False, "switched off (--no-remesh)" if inputs.remesh is False else
           "off in this scene by default: the verification measures the curvature flow alone (--remesh turns it on)")
        op("splitting", False, "part of the remeshing, which is off")
    if "merging" in off:
        op("merging", False, off.pop("merging"))
    elif inputs.merge and inputs.all_operators:
        op("merging", True, "§2.4.3 forced by --all-operators: edge–face tests on every pair of drops, boxes apart "
           "or not, manifold3d Boolean union, postponed when it fails")
    elif inputs.merge:
        op("merging", True, "§2.4.3: per-drop boxes, edge–face tests where boxes overlap (no test when they are "
           "apart), manifold3d Boolean union, postponed when it fails")
    else:
        op("merging", False, "switched off (--no-merge)")
    op("tangential_relaxation", sim.relaxation > 0,
       "not in the thesis: vertices slide in their tangent plane towards the one-ring centroid (contact "
       "points fixed), keeping triangles shaped between remeshing passes" if sim.relaxation > 0 else "off")
    op("self_intersection", False, "§2.4.3: not needed in real time, surface tension removes it")
    resample = remesh is not None and sim.fold_repair and sim.inertia and sim.resample
    op("resampling", resample,
       f"not in the thesis: a free drop still folded after the fold repair {RESAMPLE_AFTER_STEPS} steps in a row "
       f"is re-extracted (Müller 2009) from its generalized winding number on a {RESAMPLE_SPACING:g} h grid by "
       "marching tetrahedra, then remeshed (bounded.drops_resampled)" if resample else
       "last-resort resampling of a folded drop: needs the remeshing and the fold repair of a dynamic scene")
    for k, why in off.items():
        op(k, False, why)


def run_droplets(inputs: DropletInputs, out_dir: str | Path, progress: Progress | None = None,
                 cancel: Callable[[], bool] | None = None) -> dict:
    """Run the scene and write `report.json` (+ `frames/%05d.ply`) into `out_dir` atomically."""
    return write_droplet_outputs(droplets(inputs, progress, cancel), out_dir)


def write_droplet_outputs(result: DropletResult, out_dir: str | Path) -> dict:
    """`report.json` (with the per-frame history) and, when the inputs asked to save
    frames, `frames/%05d.ply` (mm) into `out_dir` atomically; returns the report."""
    with atomic_output_dir(out_dir) as tmp:
        if result.inputs.save_frames:
            (tmp / "frames").mkdir()
            for k, (V, F) in enumerate(result.frames):
                write_ply(tmp / "frames" / f"{k:05d}.ply", V, F)
        result.report.data["history"] = {k: v for k, v in result.history.items()}
        result.report.data = plain(result.report.data)
        (tmp / "report.json").write_text(result.report.to_json())
    return result.report.data
