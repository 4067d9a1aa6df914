"""Computational hydrographic printing (thesis ch. 3): from a textured model and
its pose over the film to the pre-distorted pattern printed on the film.

`hydrograph(inputs, progress, cancel)` runs the simulation (§3.3) and returns a
HydrographResult; `write_hydrograph_outputs` puts pattern.png, pattern_cmyk.tif,
coverage.png, stretch.png, preview.png and report.json in a folder atomically;
`run_hydrograph` does both (CLI, tests, GUI worker).

Per time step (Algorithm 1):
  1. lower the object by v_d·dt (here: raise the water plane in the object's
     frame), 2. cut it with the water plane: Γs (hydro_section, eq 3.1),
  3. triangulate Ω (hydro_film), 4. carry the film state over (viscous model),
  5. boundary values eq 3.1, 6. solve: Stokes eq 3.2 (hydro_film) or one
  implicit step of the viscous sheet eq 3.3-3.5 (hydro_viscous), 7. thickness
  (viscous), 8.-9. move the tracked film particles (core film_particles); a
  particle that the cross-section has swallowed has reached Γs and sticks to
  the object where it crossed the contact line: φ(x) = x̃ (§3.3.6).
Film models (`film_model`): 'stokes', 'viscous', or 'auto' = the thesis' rule
(§3.3.5.2): Stokes first; if its largest local stretch rate exceeds 0.3 the
viscous sheet is run again, with the ink thickness of the Stokes pattern
(§3.3.4, Δh = 0.05·t mm). The pixel map (hydro_pixel_map) interpolates a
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

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np
from scipy.ndimage import binary_dilation

from fabsim import _core

from fabsim.sim import model_io, pattern_image
from fabsim.sim.errors import Cancelled, InputError, SolverError
from fabsim.sim.hydrographics.film import FilmFrame, boundary_values, mesh_film_domain, stokes_velocity
from fabsim.sim.hydrographics.film_colours import MM_PER_INCH, ink_thickness_field, model_vertex_colours, pattern_colours, pixel_grid
from fabsim.sim.hydrographics.hydrograph_report import auto_reason, record_film_operators, record_film_sections, record_model_warnings, record_pattern_sections, record_setup_operators, record_warnings
from fabsim.sim.hydrographics.placement import pose_model
from fabsim.sim.hydrographics.pixel_map import FLOATING, LANDED, LEFT, LOST, NEEDS_PARTICLE, Lattice, area_ratio_on_grid, lattice_to_pixels, stretch_on_grid
from fabsim.sim.hydrographics.section import MeshSlicer
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.report import Report
from fabsim.sim.hydrographics.viscous_sheet import ViscousFilm
from fabsim.sim.preview import render_mesh_preview

Progress = Callable[[float, str], None]
FILM_SIZES_MM = {"a4": (210.0, 297.0), "a3": (297.0, 420.0)}
# the thesis' limit of the Stokes model (§3.3.5.2): local stretch rate σ1 - 1
STOKES_STRETCH_LIMIT = 0.3
FILM_MODELS = ("stokes", "viscous", "auto")
# the lattice tracked during the simulation is this much coarser than the map's
COARSE_FACTOR = 4
# own particles of torn lattice triangles start from the lattice's state at the
# last checkpoint (every LATTICE_CHECKPOINT steps) before the triangle deformed
# by more than this edge ratio
LATTICE_CHECKPOINT = 8
LATTICE_START_DISTORTION = 1.5
WAITING = 5  # particle status: not started yet (skipped by the core)
PIXEL_MAPS = ("lattice", "particles")


@dataclass
class HydrographInputs:
    """Everything one single-immersion run needs (defaults: the thesis' §3.6)."""

    model_path: str
    texture_path: str | None = None
    units: str = "mm"
    scale: float = 1.0
    pose: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)   # RX,RY,RZ deg, TX,TY,TZ mm (see module doc)
    pose_file: str | None = None                    # calibration JSON (overrides pose)
    film_size_mm: tuple = FILM_SIZES_MM["a4"]       # (width along x, height along y)
    film_frame: str = "rect"                        # 'rect' or 'circle:RADIUS'
    dip_speed_mm_s: float = 5.0                     # v_d
    travel_mm: float = 400.0                        # the vertical motor's stroke
    film_model: str = "stokes"                      # 'stokes' | 'viscous' | 'auto'
    ink_thickness: bool = True                      # §3.3.4 second pass for the viscous sheet
    stokes_stretch_limit: float = STOKES_STRETCH_LIMIT  # 'auto': largest stretch rate Stokes is trusted with
    dpi: int = 300
    pixel_map: str = "lattice"                      # 'lattice' | 'particles' (one per pixel)
    track_spacing_mm: float = 0.5                   # lattice spacing of the tracked film particles
    lattice_max_stretch: float = 4.0                # lattice triangles stretched more (edge > this x spacing)
                                                    # count as torn: their pixels get own particles
    depth_step_mm: float = 0.5                      # v_d·dt per step
    contour_edge_mm: float = 1.0                    # Γs edge (§3.3.5.1)
    min_angle_deg: float = 30.0
    max_area_mm2: float = 100.0                     # 1 cm²
    theta_max_deg: float = 170.0                    # bound of eq 3.1's θ
    youngs_modulus_mpa: float = 1.82                # Y of the viscous sheet (eq 3.4)
    poisson: float = 0.5
    density_kg_m3: float = 1300.0
    thickness_mm: float = 0.5
    preview: bool = True
    threads: int | None = None
    all_operators: bool = False                     # run what the scene does not need (benchmarks): the
                                                    # viscous sheet where Stokes suffices, the ink pass on a
                                                    # blank pattern

    def frame(self) -> FilmFrame:
        if self.film_frame == "rect":
            return FilmFrame("rect", float(self.film_size_mm[0]), float(self.film_size_mm[1]))
        if self.film_frame.startswith("circle:"):
            try:
                r = float(self.film_frame.split(":", 1)[1])
            except ValueError:
                raise InputError(None, f"--film-frame circle:RADIUS needs a number (got '{self.film_frame}')") from None
            if not (math.isfinite(r) and r > 0):
                raise InputError(None, f"--film-frame circle:RADIUS: the radius must be a positive number (got '{self.film_frame}')")
            return FilmFrame("circle", 2 * r, 2 * r, r)
        raise InputError(None, f"--film-frame must be 'rect' or 'circle:RADIUS' (got '{self.film_frame}')")

    def validate(self) -> None:
        def pos(name, v):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(None, f"{name} must be a positive finite number (got {v})")

        if self.model_path is None:
            raise InputError(None, "a MODEL file is needed")
        if len(self.pose) != 6 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in self.pose):
            raise InputError(None, f"--pose must be 6 finite numbers RX,RY,RZ,TX,TY,TZ (got {self.pose})")
        if self.pose[5] < 0:
            raise InputError(None, f"--pose TZ = {self.pose[5]:g} mm: the object must start above the water (TZ >= 0)")
        if len(self.film_size_mm) != 2:
            raise InputError(None, "--film-size must be WxH in mm")
        if isinstance(self.dip_speed_mm_s, (int, float)) and self.dip_speed_mm_s == 0:
            raise InputError(None, "--dip-speed 0: the object never reaches the water")
        for name, v in (("film width", self.film_size_mm[0]), ("film height", self.film_size_mm[1]),
                        ("--dip-speed", self.dip_speed_mm_s), ("--depth-step", self.depth_step_mm),
                        ("--contour-edge", self.contour_edge_mm), ("--max-area", self.max_area_mm2),
                        ("--scale", self.scale), ("--thickness", self.thickness_mm), ("--travel", self.travel_mm),
                        ("--track-spacing", self.track_spacing_mm), ("--youngs-modulus", self.youngs_modulus_mpa),
                        ("--density", self.density_kg_m3), ("--stokes-stretch-limit", self.stokes_stretch_limit),
                        ("lattice max stretch", self.lattice_max_stretch)):
            pos(name, float(v) if isinstance(v, (int, float)) else v)
        if not (isinstance(self.dpi, int) and 1 <= self.dpi <= 2400):
            raise InputError(None, f"--dpi must be an integer in 1..2400 (got {self.dpi})")
        if not (0 < self.min_angle_deg <= 34):
            raise InputError(None, f"min angle {self.min_angle_deg}° outside (0, 34]: Triangle cannot guarantee it")
        if not (90 < self.theta_max_deg < 180):
            raise InputError(None, f"--theta-max (the θ bound) {self.theta_max_deg}° must lie in (90, 180)")
        if not (isinstance(self.poisson, (int, float)) and 0 <= self.poisson <= 0.5):
            raise InputError(None, f"--poisson must lie in [0, 0.5] (got {self.poisson})")
        if self.film_model not in FILM_MODELS:
            raise InputError(None, f"--film-model must be one of {', '.join(FILM_MODELS)} (got '{self.film_model}')")
        if self.film_model != "stokes":
            import importlib.util

            if importlib.util.find_spec("fabsim.sim.hydrographics.viscous_sheet") is None:
                raise InputError(None, f"--film-model {self.film_model}: the viscous sheet is not built in")
        if self.pixel_map not in PIXEL_MAPS:
            raise InputError(None, f"--pixel-map must be one of {', '.join(PIXEL_MAPS)} (got '{self.pixel_map}')")
        if self.dip_speed_mm_s > 50:
            raise InputError(None, f"--dip-speed {self.dip_speed_mm_s} mm/s is far outside the thesis' 0-10 mm/s")
        self.frame()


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


def parse_film_size(text: str) -> tuple[float, float]:
    """'a4' | 'a3' | 'WxH' (mm) -> (W, H)."""
    t = text.strip().lower()
    if t in FILM_SIZES_MM:
        return FILM_SIZES_MM[t]
    try:
        w, h = (float(v) for v in t.split("x"))
    except ValueError:
        raise InputError(None, f"--film-size must be a4, a3 or WxH in mm (got '{text}')") from None
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise InputError(None, f"--film-size must be positive (got '{text}')")
    return (w, h)


def _levels(zmin: float, zmax: float, step: float) -> np.ndarray:
    """Water heights in the object frame, first contact excluded, ending just
    below the top so the last cap of the object is still seen as a contour."""
    height = zmax - zmin
    n = max(1, int(math.ceil(height / step - 1e-9)))
    lv = zmin + height * np.arange(1, n + 1) / n
    last = zmax - min(1e-3 * step, 1e-4 * height)
    lv[-1] = last
    return np.r_[lv, zmax + 0.5 * step]  # a final level past the top: nothing left to cut


class StokesFilm:
    """Eq 3.2 per step: no state is carried between meshes (§3.3.2)."""

    name = "stokes"

    def steiner_points(self, sec):
        return None

    def velocity(self, mesh, fixed, values, dt):
        U, res = stokes_velocity(mesh, fixed, values)
        return U, {"laplace_residual": res}


def _resolve_landings(idx, P, P_prev, h0, h1, bvh, status, landed_pt, landed_face, landed_bary, lost_tol):
    """Where the particles idx crossed Γs between water levels h0 and h1 (each (k,) or scalar).

    The particle went from (P_prev, h0) to (P, h1) in the object frame while
    the signed distance to the object changed sign; the crossing is taken by
    linear interpolation of that distance, then projected on the surface.
    Returns (number lost, largest projection gap [mm]).
    """
    if len(idx) == 0:
        return 0, 0.0
    p0 = np.c_[P_prev[idx], np.broadcast_to(h0, len(idx))]
    p1 = np.c_[P[idx], np.broadcast_to(h1, len(idx))]
    s0 = np.asarray(bvh.signed_distance(p0))
    s1 = np.asarray(bvh.signed_distance(p1))
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where((s0 > 0) & (s1 < 0), s0 / (s0 - s1), np.where(s0 <= 0, 0.0, 1.0))
    q = p0 + alpha[:, None] * (p1 - p0)
    dist, face, bary, point = (np.asarray(a) for a in bvh.closest_points(q))
    lost = (s1 > lost_tol) | ~np.isfinite(dist)
    ok = ~lost
    status[idx[ok]] = LANDED
    status[idx[lost]] = LOST
    landed_pt[idx[ok]] = point[ok]
    landed_face[idx[ok]] = face[ok]
    landed_bary[idx[ok]] = bary[ok]
    return int(lost.sum()), float(np.max(dist[ok])) if ok.any() else 0.0


@dataclass
class Tracked:
    """Film particles moved through one immersion and where they landed."""

    start: np.ndarray        # (k,2) film positions at the start [mm]
    status: np.ndarray       # (k,) uint8 FLOATING / LANDED / LOST
    point: np.ndarray        # (k,3) landing points [mm] (NaN unless landed)
    face: np.ndarray         # (k,) int32
    bary: np.ndarray         # (k,3)
    lost: int = 0
    landing_gap_mm: float = 0.0
    left_step: np.ndarray | None = None
    checkpoints: dict | None = None


def _track(history, h_all, P0, status0, bvh, lost_tol, cancel=None, start=None, checkpoint_every=0) -> Tracked:
    """Move particles through a recorded flow (list of (V2, F, U, dt)) and land them.

    P0 (k,2): positions at each particle's start step `start` (k,) (default 0:
    the film at rest). checkpoint_every K > 0: keep every particle's position at
    the start of steps 0, K, 2K, ... in Tracked.checkpoints.
    """
    P = np.array(P0, dtype=np.float64, order="C")
    P_prev = P.copy()
    status = np.array(status0, dtype=np.uint8)
    waiting = None
    if start is not None and np.any(start > 0):
        start = np.asarray(start)
        waiting = (start > 0) & (status == FLOATING)
        status[waiting] = WAITING  # skipped by the core until their step comes
    left_step = np.full(len(P), -1, dtype=np.int32)
    checkpoints = {}
    # nothing moves before the earliest start (each step rebuilds a point-location grid)
    k_first = int(start[status != LOST].min()) if start is not None and np.any(status != LOST) else 0
    for k, (V2, F, U, dt) in enumerate(history):
        if k < k_first and not checkpoint_every:
            continue
        if waiting is not None:
            go = waiting & (start == k)
            if go.any():
                status[go] = FLOATING
                waiting &= ~go
        if checkpoint_every and k % checkpoint_every == 0:
            checkpoints[k] = P.copy()
        left = np.asarray(_core.advect_film_particles(V2, F, U, P, P_prev, status, dt))
        left_step[left] = k
        if cancel and cancel():
            raise Cancelled("cancelled")
    tr = _land(P, P_prev, status, left_step, h_all, bvh, lost_tol, P0)
    tr.left_step = left_step
    tr.checkpoints = checkpoints
    return tr


def _cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z of the cross product of (k,2) vectors."""
    return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]


def _own_particle_starts(need, grid, lat, active, tra, n_nodes, every):
    """Start step and position of the own particle of each flagged pixel.

    Before the first corner of its lattice triangle reaches Γs the triangle is
    still whole and moves smoothly: the pixel's particle is placed by its
    barycentric weights in the corners' positions at the latest checkpoint at
    which every corner was still floating and the triangle had not deformed by
    more than LATTICE_START_DISTORTION (edge ratio, no flip), and moved on from
    there; triangles with a corner that was not tracked start at rest.
    """
    cols = grid.cols
    c, r = need % cols, need // cols
    x = grid.origin[0] + (c + 0.5) * grid.px
    y = grid.origin[1] + (r + 0.5) * grid.px
    gx, gy = (x - lat.x0) / lat.sx, (y - lat.y0) / lat.sy
    i = np.clip(np.floor(gx).astype(np.int64), 0, lat.nx - 2)
    j = np.clip(np.floor(gy).astype(np.int64), 0, lat.ny - 2)
    fx, fy = gx - i, gy - j
    a = j * lat.nx + i
    b, d = a + 1, a + lat.nx
    e = d + 1
    low = fx + fy <= 1.0
    corners = np.stack([np.where(low, a, e), np.where(low, b, d), np.where(low, d, b)], axis=1)
    w = np.stack([np.where(low, 1 - fx - fy, fx + fy - 1), np.where(low, fx, 1 - fx), np.where(low, fy, 1 - fy)],
                 axis=1)
    act = np.full(n_nodes, -1, dtype=np.int64)
    act[active] = np.arange(len(active))
    ca = act[corners]
    known = np.all(ca >= 0, axis=1)
    ls = np.where(ca >= 0, tra.left_step[np.maximum(ca, 0)], -1).astype(np.int64)
    ls = np.where(ls < 0, np.iinfo(np.int64).max, ls)  # never left
    first = ls.min(axis=1)
    start = np.zeros(len(need), dtype=np.int64)
    pos = grid.centres(need)
    rest = lat.points()[corners]                      # (k,3,2)
    r01 = np.linalg.norm(rest[:, 1] - rest[:, 0], axis=1)
    r02 = np.linalg.norm(rest[:, 2] - rest[:, 0], axis=1)
    r12 = np.linalg.norm(rest[:, 2] - rest[:, 1], axis=1)
    rest_area = _cross2(rest[:, 1] - rest[:, 0], rest[:, 2] - rest[:, 0])
    todo = known.copy()
    for k in sorted(tra.checkpoints, reverse=True):
        if k == 0 or not todo.any():
            continue
        cand = todo & (first > k)
        if not cand.any():
            continue
        X = tra.checkpoints[k][ca[cand]]                 # (q,3,2)
        e01 = np.linalg.norm(X[:, 1] - X[:, 0], axis=1) / r01[cand]
        e02 = np.linalg.norm(X[:, 2] - X[:, 0], axis=1) / r02[cand]
        e12 = np.linalg.norm(X[:, 2] - X[:, 1], axis=1) / r12[cand]
        ar = _cross2(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]) / rest_area[cand]
        lim = LATTICE_START_DISTORTION
        ok = ((np.maximum.reduce([e01, e02, e12]) <= lim) & (np.minimum.reduce([e01, e02, e12]) >= 1 / lim)
              & (ar > 0))
        idx = np.flatnonzero(cand)[ok]
        start[idx] = k
        pos[idx] = np.einsum("qc,qcd->qd", w[idx], X[ok])
        todo[idx] = False
    return start, pos


def _land(P, P_prev, status, left_step, h_all, bvh, lost_tol, P0) -> Tracked:
    n = len(P)
    pt = np.full((n, 3), np.nan)
    fc = np.full(n, -1, dtype=np.int32)
    bc = np.zeros((n, 3))
    left = np.flatnonzero(status == LEFT)
    ks = left_step[left]
    lost, gap = _resolve_landings(left, P, P_prev, h_all[ks], h_all[ks + 1], bvh, status, pt, fc, bc, lost_tol)
    return Tracked(start=np.asarray(P0), status=status, point=pt, face=fc, bary=bc, lost=lost, landing_gap_mm=gap)


def _immerse(inp, slicer, frame, film, P0, status0, bvh, rep, progress, cancel, record_history,
             frac=(0.05, 0.85), label=""):
    """One simulated immersion (Algorithm 1) with `film` ('stokes' or viscous).

    P0 (k,2): film particles tracked during the run (the lattice, or one per
    pixel). Returns (Tracked, history or None, per-step list, summary dict).
    """
    outline = frame.outline(spacing_mm=min(10.0, math.sqrt(2 * inp.max_area_mm2)))
    theta_max = math.radians(inp.theta_max_deg)
    levels = _levels(slicer.zmin, slicer.zmax, inp.depth_step_mm)
    h_all = np.r_[slicer.zmin, levels]
    P = np.array(P0, dtype=np.float64, order="C")
    P_prev = P.copy()
    status = np.array(status0, dtype=np.uint8)
    left_step = np.full(len(P), -1, dtype=np.int32)
    history = [] if record_history else None
    steps = []
    summ = {"max_residual": 0.0, "bounded_pts": 0, "total_pts": 0, "first_bound": None, "theta_max_seen": 0.0,
            "last_area": 0.0, "tri_counts": [], "newton_iterations": 0, "newton_not_converged": 0,
            "max_local_stretch_rate": 0.0, "thickness_min_mm": None, "inverted_steps": 0, "boundary_move_max_mm": 0.0}
    lost_tol = 2.0 * inp.contour_edge_mm
    for k, h in enumerate(levels):
        if cancel and cancel():
            raise Cancelled("cancelled")
        depth = h - slicer.zmin
        with rep.stage("section"):
            sec = slicer.section(h, edge_mm=inp.contour_edge_mm, theta_max=theta_max)
        # next interval's duration: the film and the particles move with this step's field
        dt = (levels[k + 1] - h) / inp.dip_speed_mm_s if k + 1 < len(levels) else 0.0
        with rep.stage("film_mesh"):
            mesh = mesh_film_domain(outline, sec.loops, inp.max_area_mm2, inp.min_angle_deg,
                                    points=film.steiner_points(sec))
        with rep.stage(f"{film.name}_solve"):
            if sec.loops:
                fixed, values = boundary_values(mesh, len(outline), sec.loops, sec.velocity(inp.dip_speed_mm_s))
                U, info = film.velocity(mesh, fixed, values, dt)
            else:
                U, info = np.zeros((len(mesh.V2), 2)), {}
        if not np.all(np.isfinite(U)):
            raise SolverError(f"the {film.name} film solve produced non-finite velocities at depth {depth:.1f} mm")
        summ["max_residual"] = max(summ["max_residual"], float(info.get("laplace_residual", info.get("residual", 0.0))))
        summ["newton_iterations"] += int(info.get("newton_iterations", 0))
        summ["newton_not_converged"] += int(not info.get("converged", True))
        if "max_stretch_rate" in info:
            summ["max_local_stretch_rate"] = max(summ["max_local_stretch_rate"], info["max_stretch_rate"])
        summ["inverted_steps"] += int(info.get("inverted_triangles", 0) > 0)
        if len(U) and dt > 0 and film.name == "viscous" and sec.loops:
            summ["boundary_move_max_mm"] = max(summ["boundary_move_max_mm"], float(np.abs(values).max()) * dt)
        if "thickness_min_mm" in info:
            t = info["thickness_min_mm"]
            summ["thickness_min_mm"] = t if summ["thickness_min_mm"] is None else min(summ["thickness_min_mm"], t)
        # area of this level's cross-section (0 once the top is under): a
        # large last one is a flat top the film closes over
        summ["last_area"] = (sum(0.5 * float(np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1]))
                                 for q in sec.loops) if sec.loops else 0.0) if k + 1 < len(levels) else summ["last_area"]
        nb = sec.n_points
        nbd = int(sum(int(b.sum()) for b in sec.bounded))
        summ["bounded_pts"] += nbd
        summ["total_pts"] += nb
        if nbd and summ["first_bound"] is None:
            summ["first_bound"] = depth
        if nb:
            summ["theta_max_seen"] = max(summ["theta_max_seen"], float(max(t.max() for t in sec.theta)))
        with rep.stage("particles"):
            left = np.asarray(_core.advect_film_particles(mesh.V2, mesh.F, U, P, P_prev, status, dt))
        left_step[left] = k
        if history is not None:
            history.append((mesh.V2, mesh.F, np.ascontiguousarray(U), dt))
        summ["tri_counts"].append(len(mesh.F))
        umax = float(np.abs(U).max()) if len(U) else 0.0
        step = {"depth_mm": depth, "loops": len(sec.loops), "gamma_s_points": nb, "triangles": len(mesh.F),
                "bounded_points": nbd, "reached_gamma_s": int(len(left)), "max_speed_mm_s": umax}
        step.update({key: v for key, v in info.items() if key in ("laplace_residual", "newton_iterations",
                                                                 "residual", "max_stretch_rate", "thickness_min_mm")})
        steps.append(step)
        height = slicer.zmax - slicer.zmin
        progress(frac[0] + frac[1] * (k + 1) / len(levels),
                 f"{label}{film.name}: depth {min(depth, height):.1f} of {height:.1f} mm")
    with rep.stage("landing"):
        tracked = _land(P, P_prev, status, left_step, h_all, bvh, lost_tol, P0)
    summ["h_all"] = h_all
    summ["lost_tol"] = lost_tol
    return tracked, history, steps, summ


def _make_film(model: str, inp: HydrographInputs, h0_at=None, frame=None):
    if model == "stokes":
        return StokesFilm()

    return ViscousFilm(youngs_modulus_mpa=inp.youngs_modulus_mpa, poisson=inp.poisson,
                       density_kg_m3=inp.density_kg_m3, thickness_mm=inp.thickness_mm, h0_at=h0_at,
                       contour_edge_mm=inp.contour_edge_mm, frame=frame)


@dataclass
class _PassResult:
    model: str
    status: np.ndarray       # (n_px,) pixel status
    point: np.ndarray        # (n_px,3)
    face: np.ndarray
    bary: np.ndarray
    stretch: np.ndarray      # σ1 on the tracking grid (core order)
    area_ratio: np.ndarray
    grid_spacing: tuple      # (sx, sy) of that grid
    grid_face: np.ndarray    # landing faces on that grid (-1: none)
    steps: list
    summ: dict
    map_info: dict


def _simulate_pass(model, inp, mold, slicer, frame, grid, bvh, rep, progress, cancel, h0_at=None,
                   frac=(0.05, 0.85), label=""):
    """One immersion with `model` and the pixel map φ for every printer pixel."""
    max_edge = inp.lattice_max_stretch * inp.track_spacing_mm
    film = _make_film(model, inp, h0_at, frame)
    map_info = {"method": inp.pixel_map}
    if inp.pixel_map == "particles":
        P0 = grid.centres()
        st0 = np.where(frame.contains(P0), FLOATING, LOST).astype(np.uint8)
        tr, _, steps, summ = _immerse(inp, slicer, frame, film, P0, st0, bvh, rep, progress, cancel, False, frac, label)
        status, point, face, bary = tr.status, tr.point, tr.face, tr.bary
        sx = sy = grid.px
        land2 = (status == LANDED).reshape(grid.rows, grid.cols)
        pt2 = point.reshape(grid.rows, grid.cols, 3)
        gface = face.reshape(grid.rows, grid.cols)
        map_info.update({"tracked_particles": int(np.count_nonzero(st0 == FLOATING)), "lost": tr.lost,
                         "landing_gap_mm": tr.landing_gap_mm})
    else:
        lat = Lattice.over(grid, inp.track_spacing_mm)
        P0 = lat.points()
        st0 = np.where(frame.contains(P0), FLOATING, LOST).astype(np.uint8)
        # Most of the film never reaches the object. A coarse lattice (4x the
        # spacing) rides along with the simulation; afterwards the fine lattice
        # is replayed through the recorded flow only where the coarse one
        # landed (dilated by two coarse cells): the same particles, a third
        # of the work.
        coarse = Lattice.over(grid, COARSE_FACTOR * inp.track_spacing_mm)
        Pc = coarse.points()
        stc = np.where(frame.contains(Pc), FLOATING, LOST).astype(np.uint8)
        trc, history, steps, summ = _immerse(inp, slicer, frame, film, Pc, stc, bvh, rep, progress, cancel, True,
                                             frac, label)
        with rep.stage("lattice_replay"):
            reach = binary_dilation((trc.status == LANDED).reshape(coarse.ny, coarse.nx), iterations=2)
            ci = np.clip(np.rint((P0[:, 0] - coarse.x0) / coarse.sx).astype(np.int64), 0, coarse.nx - 1)
            cj = np.clip(np.rint((P0[:, 1] - coarse.y0) / coarse.sy).astype(np.int64), 0, coarse.ny - 1)
            active = np.flatnonzero(reach[cj, ci] & (st0 == FLOATING))
            tra = _track(history, summ["h_all"], P0[active], st0[active], bvh, summ["lost_tol"], cancel,
                         checkpoint_every=LATTICE_CHECKPOINT)
            n0 = len(P0)
            tr = Tracked(start=P0, status=st0.copy(), point=np.full((n0, 3), np.nan),
                         face=np.full(n0, -1, dtype=np.int32), bary=np.zeros((n0, 3)), lost=tra.lost,
                         landing_gap_mm=tra.landing_gap_mm)
            tr.status[active], tr.point[active], tr.face[active], tr.bary[active] = (tra.status, tra.point,
                                                                                    tra.face, tra.bary)
        with rep.stage("pixel_map"):
            t0 = time.perf_counter()
            status, point, face, bary = lattice_to_pixels(bvh, lat, tr.status, tr.point, tr.face, tr.bary, grid,
                                                          max_edge)
            t_interp = time.perf_counter() - t0
            need = np.flatnonzero(status == NEEDS_PARTICLE)
            t0 = time.perf_counter()
            lost_px, gap_px = 0, 0.0
            if len(need):
                stn = np.where(frame.contains(grid.centres(need)), FLOATING, LOST).astype(np.uint8)
                k0, Pn = _own_particle_starts(need, grid, lat, active, tra, len(P0), LATTICE_CHECKPOINT)
                trn = _track(history, summ["h_all"], Pn, stn, bvh, summ["lost_tol"], cancel, start=k0)
                status[need] = trn.status
                point[need] = trn.point
                face[need] = trn.face
                bary[need] = trn.bary
                lost_px, gap_px = trn.lost, trn.landing_gap_mm
            t_replay = time.perf_counter() - t0
        sx, sy = lat.sx, lat.sy
        land2 = (tr.status == LANDED).reshape(lat.ny, lat.nx)
        pt2 = tr.point.reshape(lat.ny, lat.nx, 3)
        gface = tr.face.reshape(lat.ny, lat.nx)
        map_info.update({"lattice": {"nx": lat.nx, "ny": lat.ny, "spacing_mm": [sx, sy],
                                     "tracked_particles": int(len(active)),
                                     "coarse_spacing_mm": [coarse.sx, coarse.sy],
                                     "landed": int(np.count_nonzero(tr.status == LANDED)), "lost": tr.lost},
                         "max_edge_mm": max_edge,
                         "pixels_with_own_particle": int(len(need)),
                         "pixels_with_own_particle_fraction_of_landed": float(
                             len(need) / max(int(np.count_nonzero(status == LANDED)), 1)),
                         "lost": lost_px + tr.lost, "landing_gap_mm": max(gap_px, tr.landing_gap_mm),
                         "timings_s": {"interpolate_project": t_interp, "own_particles": t_replay}})
    stretch = stretch_on_grid(pt2, land2, sx, sy, max_edge)
    area = area_ratio_on_grid(pt2, land2, sx, sy, max_edge)
    return _PassResult(model, status, point, face, bary, stretch, area, (sx, sy), gface, steps, summ, map_info)


def _stretch_rate(res: _PassResult) -> float:
    """Largest local stretch rate σ1 - 1 over the map (torn triangles left out)."""
    s = res.stretch[np.isfinite(res.stretch)]
    return float(s.max() - 1.0) if len(s) else 0.0


@dataclass
class _FilmPasses:
    """The simulated passes of one immersion and why they were run."""

    passes: list             # _PassResult per pass; the last one gives the pattern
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
    res = _simulate_pass(first, inp, mold, slicer, frame, grid, bvh, rep, progress, cancel,
                         frac=(0.05, 0.85 if first == inp.film_model else 0.3), label="pass 1, ")
    passes = [res]
    rate1 = _stretch_rate(res)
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
        res = _simulate_pass("viscous", inp, mold, slicer, frame, grid, bvh, rep, progress, cancel, h0_at=h0_at,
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
    if cancel and cancel():
        raise Cancelled("cancelled")
    grid = pixel_grid(frame, inp.dpi)
    run = _film_passes(inp, mold, slicer, frame, grid, bvh, rep, progress, cancel, colour_weight)
    res = run.passes[-1]
    record_film_operators(rep, inp, run.passes, run.reason, run.ink, run.blank, run.ink_blank)
    with rep.stage("pattern"):
        img, has = pattern_colours(mold, res, grid, colour_weight)
    record_film_sections(rep, inp, mold, frame, grid, slicer, run.passes, run.reason, run.rate1, run.ink)
    stretch_stats = record_pattern_sections(rep, inp, mold, frame, grid, res, has, run.sim_time)
    record_warnings(rep, inp, res, stretch_stats, STOKES_STRETCH_LIMIT)
    progress(0.92, "pattern done")
    return HydrographResult(inputs=inp, report=rep, mold=mold, frame=frame, pixel_mm=grid.px,
                            shape=(grid.rows, grid.cols), origin_xy=grid.origin,
                            status=res.status.reshape(grid.rows, grid.cols),
                            landed_point=res.point.reshape(grid.rows, grid.cols, 3),
                            landed_face=res.face.reshape(grid.rows, grid.cols), pattern_rgb=img,
                            stretch=res.stretch, area_ratio=res.area_ratio, film_model_used=res.model,
                            steps=res.steps, passes=run.passes)


def _vertex_mean(mold, face: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Per-vertex mean of values carried by points on faces `face` (NaN: none)."""
    nv, nf = len(mold.vertices), len(mold.faces)
    ok = (face >= 0) & np.isfinite(value)
    s = np.bincount(face[ok], weights=value[ok], minlength=nf)
    c = np.bincount(face[ok], minlength=nf).astype(np.float64)
    vs = np.zeros(nv)
    vc = np.zeros(nv)
    for k in range(3):
        np.add.at(vs, mold.faces[:, k], s)
        np.add.at(vc, mold.faces[:, k], c)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(vc > 0, vs / vc, np.nan)


def _reached_vertices(res: HydrographResult) -> np.ndarray:
    reached = np.zeros(len(res.mold.vertices), dtype=bool)
    faces_hit = np.unique(res.landed_face[res.landed_face >= 0])
    reached[res.mold.faces[faces_hit].reshape(-1)] = True
    return reached


def _preview_colours(res: HydrographResult) -> np.ndarray:
    """The transferred pattern on the model: its texture where the film reached
    it, faded by the film's area stretch A'/A (the ink spreads over a larger
    area, §3.7), dark grey where no film arrived."""
    rgb, has = model_vertex_colours(res.mold)
    rgb = np.where(has[:, None], rgb, 0.8)
    p = res.passes[-1]
    ratio = _vertex_mean(res.mold, p.grid_face.reshape(-1), p.area_ratio.reshape(-1))
    ratio = np.where(np.isfinite(ratio), np.maximum(ratio, 1.0), 1.0)
    faded = 1.0 - (1.0 - rgb) / ratio[:, None]
    return np.where(_reached_vertices(res)[:, None], faded, np.array([0.35, 0.35, 0.38]))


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
        if res.inputs.preview:
            with rep.stage("preview"):
                try:
                    render_mesh_preview(tmp / "preview.png", res.mold.vertices, res.mold.faces,
                                        _preview_colours(res), size=(800, 600))
                    render_mesh_preview(tmp / "coverage.png", res.mold.vertices, res.mold.faces,
                                        _coverage_colours(res), size=(800, 600))
                    files += ["preview.png", "coverage.png"]
                except Exception as exc:  # no OpenGL context: the run itself is fine
                    rep.warn(f"preview.png/coverage.png not written: {' '.join(str(exc).split())[:200]}")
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
