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
from pathlib import Path
from typing import Callable

import numpy as np

from fabsim import _core

from fabsim.sim import model_io, pattern_image
from fabsim.sim.errors import Cancelled, InputError, SolverError
from fabsim.sim.hydrographics.film import FilmFrame, boundary_values, mesh_film_domain, stokes_velocity
from fabsim.sim.hydrographics.inputs import HydrographInputs, read_pose_file, STOKES_STRETCH_LIMIT
from fabsim.sim.hydrographics.pixel_map import FLOATING, LANDED, LEFT, LOST, NEEDS_PARTICLE, Lattice, PixelGrid, area_ratio_on_grid, lattice_to_pixels, stretch_on_grid
from fabsim.sim.hydrographics.section import MeshSlicer
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.report import Report
from fabsim.sim.hydrographics.viscous_sheet import ViscousFilm
from fabsim.sim.pattern_image import cmyk_to_rgb, rgb_to_cmyk

Progress = Callable[[float, str], None]
MM_PER_INCH = 25.4
# the object's footprint must stay this far inside the taped frame
FILM_MARGIN_MM = 2.0
# ink thickness per unit of total ink t = C+M+Y+K (§3.3.4)
INK_MM_PER_UNIT = 0.05
# the lattice tracked during the simulation is this much coarser than the map's
COARSE_FACTOR = 4
# own particles of torn lattice triangles start from the lattice's state at the
# last checkpoint (every LATTICE_CHECKPOINT steps) before the triangle deformed
# by more than this edge ratio
LATTICE_CHECKPOINT = 8
LATTICE_START_DISTORTION = 1.5
WAITING = 5  # particle status: not started yet (skipped by the core)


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


def _euler_xyz(r: np.ndarray) -> tuple:
    """Degrees (rx, ry, rz) with r = Rz Ry Rx (model_io._rotation_xyz's convention)."""
    ry = -math.asin(max(-1.0, min(1.0, r[2, 0])))
    if abs(r[2, 0]) < 1 - 1e-12:
        rx, rz = math.atan2(r[2, 1], r[2, 2]), math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: rz absorbs the x rotation
        rx, rz = 0.0, math.atan2(-r[0, 1], r[1, 1])
    return tuple(math.degrees(a) for a in (rx, ry, rz))


def _check_normals(path: str) -> None:
    """Eq 3.1 reads θ off the model's normals: a face without a normal (zero
    area) or an inconsistently or inward oriented mesh is an input error here
    (load_mold would repair the orientation silently; the film would then be
    simulated on a model the user did not mean)."""
    import trimesh

    try:
        raw = model_io.read_mesh_file(path)
    except Exception:  # load_mold reports unreadable files with its own message
        return
    if not isinstance(raw, trimesh.Trimesh) or len(raw.faces) == 0 or not np.all(np.isfinite(raw.vertices)):
        return  # load_mold names these problems
    m = trimesh.Trimesh(vertices=np.asarray(raw.vertices), faces=np.asarray(raw.faces), process=False)
    m.merge_vertices(merge_tex=True, merge_norm=True)
    ext = float(np.ptp(m.vertices, axis=0).max()) if len(m.vertices) else 0.0
    deg = int(np.count_nonzero(m.area_faces <= 1e-12 * max(ext, 1e-300) ** 2))
    if deg:
        raise InputError(path, f"{deg} degenerate faces (zero area, no normal): eq 3.1 needs a normal on every "
                         "face; remove them or repair the mesh")
    if not m.is_winding_consistent:
        raise InputError(path, "flipped normals: the faces are not consistently oriented (some face inwards); "
                         "eq 3.1 needs outward normals")
    if m.is_watertight and m.volume < 0:
        raise InputError(path, "flipped normals: every face points inwards (negative enclosed volume); "
                         "eq 3.1 needs outward normals")


def _raw_scaled_vertices(path: str, units: str, scale: float) -> np.ndarray:
    import trimesh

    raw = model_io.read_mesh_file(path)
    return np.asarray(raw.vertices, dtype=np.float64) * model_io.UNIT_SCALE_MM[units] * float(scale)


def _pose_model(inp: HydrographInputs, frame: FilmFrame) -> tuple["model_io.MoldMesh", dict]:
    """Load and place the model in the film frame; checks it against the film."""
    pose_info = {"source": "--pose", "pose": list(inp.pose)}
    matrix = None
    pose = tuple(float(v) for v in inp.pose)
    if inp.pose_file:
        pf = read_pose_file(inp.pose_file)
        if "matrix" in pf:
            matrix = pf["matrix"]
            pose = _euler_xyz(matrix[:3, :3]) + (0.0, 0.0, 0.0)
            pose_info = {"source": str(inp.pose_file), "matrix": matrix.tolist(), "rotation_deg": list(pose[:3])}
        else:
            pose = pf["pose"]
            pose_info = {"source": str(inp.pose_file), "pose": list(pose)}
        if matrix is None and pose[5] < 0:
            raise InputError(inp.pose_file, f"TZ = {pose[5]:g} mm: the object must start above the water (TZ >= 0)")
    rx, ry, rz, tx, ty, tz = pose
    # load_mold rotates about the bounding-box centre, centres the footprint at
    # the offset and puts the lowest point on z = 0: exactly the pose's meaning.
    # Its work-area check is the thermoformer's; the film check is below.
    if Path(inp.model_path).is_file():  # (a missing file: load_mold says so)
        _check_normals(inp.model_path)
    mold = model_io.load_mold(inp.model_path, texture=inp.texture_path, units=inp.units, scale=inp.scale,
                             rotate_deg=(rx, ry, rz), offset_mm=(tx, ty), work_area_mm=1e9)
    if matrix is None:
        mold.vertices = mold.vertices + np.array([0.0, 0.0, tz])
    else:
        # the measured placement: the bounding box of R·v + t (load_mold
        # centred it; only a translation separates the two)
        placed = _raw_scaled_vertices(inp.model_path, inp.units, inp.scale) @ matrix[:3, :3].T + matrix[:3, 3]
        lo_t, hi_t = placed.min(axis=0), placed.max(axis=0)
        lo_m, hi_m = mold.vertices.min(axis=0), mold.vertices.max(axis=0)
        shift = np.r_[0.5 * (lo_t[:2] + hi_t[:2]) - 0.5 * (lo_m[:2] + hi_m[:2]), lo_t[2] - lo_m[2]]
        mold.vertices = mold.vertices + shift
        if lo_t[2] < 0:
            raise InputError(inp.pose_file, f"the calibrated pose puts the object's lowest point {-lo_t[2]:.1f} mm "
                             "below the water: it must start above the film")
    lo, hi = mold.bounds
    ext = hi - lo
    fw, fh = (frame.width_mm, frame.height_mm)
    where = inp.pose_file or inp.model_path
    if ext[0] > fw - 2 * FILM_MARGIN_MM or ext[1] > fh - 2 * FILM_MARGIN_MM:
        raise InputError(where, f"object footprint {ext[0]:.1f} x {ext[1]:.1f} mm is larger than the film "
                         f"({frame.describe()}, less {FILM_MARGIN_MM:g} mm margins)")
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    if not np.all(frame.contains(corners, FILM_MARGIN_MM)):
        raise InputError(where, f"the pose puts the object's footprint x {lo[0]:.1f}..{hi[0]:.1f}, "
                         f"y {lo[1]:.1f}..{hi[1]:.1f} mm outside the film ({frame.describe()} centred on 0,0, "
                         f"{FILM_MARGIN_MM:g} mm margin)")
    if lo[2] >= inp.travel_mm:
        raise InputError(where, f"the object starts {lo[2]:.1f} mm above the water but the motor travels only "
                         f"{inp.travel_mm:g} mm (--travel): it never reaches the water")
    if hi[2] > inp.travel_mm:
        raise InputError(where, f"the object's top is {hi[2]:.1f} mm above the water but the motor travels only "
                         f"{inp.travel_mm:g} mm (--travel): it never goes fully under")
    pose_info["start_gap_mm"] = float(lo[2])
    return mold, pose_info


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


def _pixel_grid(frame: FilmFrame, dpi: int) -> PixelGrid:
    px = MM_PER_INCH / float(dpi)
    cols = int(round(frame.width_mm / px))
    rows = int(round(frame.height_mm / px))
    return PixelGrid(rows, cols, px, (-0.5 * cols * px, -0.5 * rows * px))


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
    n_px = grid.rows * grid.cols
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
            from scipy.ndimage import binary_dilation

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


def _colours(mold, res: _PassResult, grid: PixelGrid, colour_weight=None) -> tuple[np.ndarray, np.ndarray]:
    """The pattern: (rows,cols,3) uint8 RGB in image order (row 0 = largest y;
    white where nothing lands) and the (n_px,) has-colour mask (core order).
    colour_weight(face (k,), bary (k,3)) -> (k,) in [0,1]: multi-immersion's
    hook (sim/multi_immersion, eq 3.7): the colour printed is w·c + (1 - w)·white
    in CMYK; None (single immersion): w = 1."""
    n = len(res.status)
    img = np.full((n, 3), 255, dtype=np.uint8)
    has = np.zeros(n, dtype=bool)
    li = np.flatnonzero(res.status == LANDED)
    if len(li):
        hc = ~mold.capped_faces[res.face[li]]
        if mold.colour_source == "uv-texture" and mold.projection is None:
            c = np.asarray(_core.film_texture_colours(res.face[li].astype(np.int32), res.bary[li], mold.corner_uv,
                                                      np.ascontiguousarray(mold.texture, dtype=np.uint8)))
        else:
            c, hc2 = model_io.mold_colors_at(mold, res.face[li], res.bary[li], res.point[li])
            hc &= hc2
            c = np.clip(np.round(c * 255), 0, 255).astype(np.uint8)
        if colour_weight is not None:  # multi-immersion hook (additive; None leaves the pattern as it was)

            w = np.clip(np.asarray(colour_weight(res.face[li], res.bary[li]), dtype=np.float64), 0.0, 1.0)
            cm = rgb_to_cmyk(c.astype(np.float64) / 255.0) * w[:, None]
            c = np.clip(np.round(cmyk_to_rgb(cm) * 255), 0, 255).astype(np.uint8)
        img[li[hc]] = c[hc]
        has[li] = hc
    return img.reshape(grid.rows, grid.cols, 3)[::-1].copy(), has


def _ink_thickness_field(pattern_rgb: np.ndarray, grid: PixelGrid, base_mm: float):
    """h0(x) = base + 0.05·t mm (§3.3.4), t = C+M+Y+K of the pattern pixel at film
    point x (nearest pixel; outside the pattern: base). Returns (callable, stats)."""
    cmyk = rgb_to_cmyk(pattern_rgb[::-1].astype(np.float64) / 255.0)  # back to core row order
    t = cmyk.sum(axis=2)
    h = base_mm + INK_MM_PER_UNIT * t

    def h0_at(xy):
        xy = np.asarray(xy, dtype=np.float64)
        c = np.floor((xy[:, 0] - grid.origin[0]) / grid.px).astype(np.int64)
        r = np.floor((xy[:, 1] - grid.origin[1]) / grid.px).astype(np.int64)
        ok = (c >= 0) & (c < grid.cols) & (r >= 0) & (r < grid.rows)
        out = np.full(len(xy), base_mm)
        out[ok] = h[r[ok], c[ok]]
        return out

    return h0_at, {"ink_total_max": float(t.max()), "ink_total_mean": float(t.mean()),
                   "delta_h_max_mm": float(INK_MM_PER_UNIT * t.max()), "blank": bool(t.max() <= 1e-9)}


def _stretch_rate(res: _PassResult) -> float:
    """Largest local stretch rate σ1 - 1 over the map (torn triangles left out)."""
    s = res.stretch[np.isfinite(res.stretch)]
    return float(s.max() - 1.0) if len(s) else 0.0


def hydrograph(inputs: HydrographInputs, progress: Progress | None = None,
               cancel: Callable[[], bool] | None = None, colour_weight=None) -> HydrographResult:
    """Simulate one immersion and build the pattern.

    colour_weight: multi-immersion's hook (see _colours): the pattern, and so
    the ink thickness of the viscous pass (§3.3.4), is the weighted print of
    one dip; None (the default) for a single immersion.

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
    rep.operator("boundary_velocity", True, "eq 3.1 on Γs, u = 0 on the taped frame Γv")
    rep.operator("remesh_per_step", True, "§3.3.5.1: Ω re-triangulated every step with Triangle")
    rep.operator("pixel_map", True, "§3.3.6: " + ("one particle per printer pixel" if inp.pixel_map == "particles"
                 else f"a tracked lattice ({inp.track_spacing_mm:g} mm) interpolated to the pixels, one particle "
                      "per pixel where the lattice triangle is torn or only partly landed"))

    with rep.stage("load"):
        mold, pose_info = _pose_model(inp, frame)
        if mold.colour_source == "none":
            rep.warn("the model has no texture or colours: the pattern will be blank")
        for note in mold.notes:
            rep.warn(f"model: {note}")
        bvh = _core.MeshBVH(mold.vertices, mold.faces)
        slicer = MeshSlicer(mold.vertices, mold.faces)
    rep.set("pose", pose_info)
    if cancel and cancel():
        raise Cancelled("cancelled")
    grid = _pixel_grid(frame, inp.dpi)
    n_px = grid.rows * grid.cols

    passes = []
    chosen = inp.film_model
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
    passes.append(res)
    rate1 = _stretch_rate(res)
    need_viscous = (inp.film_model == "viscous" and first == "stokes") or \
                   (inp.film_model == "auto" and rate1 > inp.stokes_stretch_limit)
    if inp.film_model == "auto":
        chosen = "viscous" if need_viscous else "stokes"
        reason = (f"Stokes pass: largest local stretch rate {rate1:.3f} "
                  f"{'>' if need_viscous else '<='} {inp.stokes_stretch_limit:g} (thesis §3.3.5.2)")
        if forced and not need_viscous:
            reason += "; --all-operators: the viscous sheet runs anyway"
    need_viscous |= forced
    if need_viscous:
        h0_at = None
        if (inp.ink_thickness or forced) and (not blank or forced):
            with rep.stage("pattern"):
                img1, _ = _colours(mold, res, grid, colour_weight)
            h0_at, ink = _ink_thickness_field(img1, grid, inp.thickness_mm)
            if ink["blank"] and not forced:
                h0_at, ink, ink_blank = None, None, True
        res = _simulate_pass("viscous", inp, mold, slicer, frame, grid, bvh, rep, progress, cancel, h0_at=h0_at,
                             frac=(0.35, 0.55), label="pass 2, ")
        passes.append(res)
    sim_time = time.perf_counter() - t_start
    used = res.model
    rep.operator("stokes_film", any(p.model == "stokes" for p in passes),
                 "eq 3.2: each velocity component solves Laplace (P1 FEM, LDLᵀ)"
                 + (" — pass 1, to estimate the pattern and its ink thickness" if used == "viscous" else "")
                 if any(p.model == "stokes" for p in passes) else "--film-model viscous without ink pass: the "
                 "viscous sheet alone")
    if used == "viscous":
        rep.operator("viscous_sheet", True, "eq 3.3-3.5: membrane energy with Green strain (Batty et al.), one "
                     "implicit Euler step per time step (Newton), Stokes-Rayleigh rest state = previous step")
        rep.operator("thickness_update", True, "§3.3.4: h = h0·A0/A per triangle from the tracked rest position")
        rep.operator("vertex_reuse", True, "§3.3.5.1: the previous step's film vertices seed the new "
                     "triangulation; other vertices get the state interpolated (barycentric)")
    else:
        rep.operator("viscous_sheet", False, f"stretch stays small: {reason}" if inp.film_model == "auto"
                     else "--film-model stokes")
        rep.operator("thickness_update", False, "the Stokes model has no thickness term (§3.3.2)")
        rep.operator("vertex_reuse", False, "the Stokes solve carries no state between steps: nothing to "
                     "interpolate, so previous vertices need not be kept")
    if ink is not None:
        rep.operator("ink_thickness", True, f"§3.3.4 second pass: h0 = {inp.thickness_mm:g} + 0.05·t mm from the "
                     f"Stokes pattern's CMYK (Δh up to {ink['delta_h_max_mm']:.3f} mm)"
                     + (" — forced by --all-operators on a blank pattern" if ink["blank"] else ""))
    elif used != "viscous":
        rep.operator("ink_thickness", False, "ink thickness feeds only the viscous sheet (the Stokes model has no "
                     "thickness term)")
    elif blank or ink_blank:
        rep.operator("ink_thickness", False, "the pattern is blank (no texture or colours): no ink, uniform film")
    else:
        rep.operator("ink_thickness", False, "switched off (--no-ink-thickness): uniform film")

    with rep.stage("pattern"):
        img, has = _colours(mold, res, grid, colour_weight)

    st, summ = res.status, res.summ
    landed = st == LANDED
    floating = int(np.count_nonzero(st == FLOATING))
    outside = int(np.count_nonzero(~frame.contains(grid.centres()))) if frame.kind == "circle" else 0
    n_film = n_px - outside
    area_f = model_io._face_areas(mold.vertices, mold.faces)
    surf_area = float(np.sum(area_f[~mold.capped_faces]))
    tri = summ["tri_counts"]
    rep.set("mesh", {"model_vertices": len(mold.vertices), "model_faces": len(mold.faces),
                     "film_triangles": {"min": int(min(tri)), "mean": float(np.mean(tri)), "max": int(max(tri))},
                     "pixels": {"rows": grid.rows, "cols": grid.cols, "pixel_mm": grid.px, "count": n_px}})
    rep.set("steps", res.steps)
    rep.set("film_model", {"requested": inp.film_model, "used": used, "reason": reason,
                           "stokes_stretch_rate_max": rate1 if passes[0].model == "stokes" else None,
                           "passes": [p.model for p in passes],
                           "rule": f"auto: Stokes while the local stretch rate stays <= {inp.stokes_stretch_limit:g}"})
    if ink is not None:
        rep.set("ink", ink)
    rep.set("film", {"frame": frame.describe(), "area_mm2": frame.area_mm2,
                     "youngs_modulus_mpa": inp.youngs_modulus_mpa, "poisson": inp.poisson,
                     "density_kg_m3": inp.density_kg_m3, "thickness_mm": inp.thickness_mm,
                     "thickness_min_mm": summ["thickness_min_mm"]})
    rep.set("dip", {"speed_mm_s": inp.dip_speed_mm_s, "depth_mm": slicer.zmax - slicer.zmin,
                    "time_s": (slicer.zmax - slicer.zmin) / inp.dip_speed_mm_s, "depth_step_mm": inp.depth_step_mm,
                    "dt_s": inp.depth_step_mm / inp.dip_speed_mm_s, "steps": len(res.steps)})
    rep.set("pixel_map", res.map_info)
    rep.set("particles", {"landed": int(landed.sum()), "never_landed": floating, "lost": res.map_info["lost"],
                          "landed_fraction_of_film": float(landed.sum() / max(n_film, 1)),
                          "coloured": int(has.sum())})
    fin = np.isfinite(res.stretch)
    stretch_stats = ({"max": float(np.nanmax(res.stretch)), "mean": float(np.nanmean(res.stretch)),
                      "p99": float(np.nanpercentile(res.stretch, 99)),
                      "max_rate": float(np.nanmax(res.stretch)) - 1.0,
                      "area_ratio_max": float(np.nanmax(res.area_ratio)),
                      "area_ratio_mean": float(np.nanmean(res.area_ratio)),
                      "definition": "largest singular value σ1 of the film->surface Jacobian of φ (eq 3.6) on the "
                                    "tracking grid's triangles (torn ones at seams left out); stretch rate = σ1 - 1"}
                     if fin.any() else None)
    rep.set("stretch", stretch_stats)
    faces_hit = np.unique(res.face[landed])
    rep.set("coverage", {"surface_area_mm2": surf_area,
                         "fraction": float(area_f[faces_hit].sum() / max(surf_area, 1e-300)) if len(faces_hit) else 0.0,
                         "definition": "area fraction of the model's faces that film pixels landed on"})
    rep.set("theta", {"max_deg": math.degrees(summ["theta_max_seen"]), "bound_deg": inp.theta_max_deg,
                      "bounded_fraction_of_boundary_points": summ["bounded_pts"] / max(summ["total_pts"], 1),
                      "first_bounded_depth_mm": summ["first_bound"]})
    err = {"solver_relative_residual_max": summ["max_residual"],
           "landing_projection_gap_max_mm": res.map_info["landing_gap_mm"],
           "particles_lost": res.map_info["lost"],
           "time_discretisation": f"explicit Euler particles, depth step {inp.depth_step_mm:g} mm "
                                  "(first order: halve it to estimate)",
           "contour_edge_mm": inp.contour_edge_mm}
    if used == "stokes":
        err["laplace_relative_residual_max"] = summ["max_residual"]
    else:
        err["newton_iterations_total"] = summ["newton_iterations"]
        err["newton_steps_not_converged"] = summ["newton_not_converged"]
        err["steps_with_inverted_triangles"] = summ["inverted_steps"]
        err["boundary_move_per_step_max_mm"] = summ["boundary_move_max_mm"]
    rep.set("error", err)
    rep.update("timings_s", {"simulation_loop": sim_time})
    if summ["first_bound"] is not None:
        b, tot = summ["bounded_pts"], summ["total_pts"]
        rep.warn(f"eq 3.1's θ exceeded {inp.theta_max_deg:g}° on {b} of {tot} boundary points "
                 f"({100 * b / max(tot, 1):.1f} %), first at depth {summ['first_bound']:.1f} mm: the "
                 "boundary speed was bounded there (thesis §3.6.1.3: expect larger errors where it happens)")
    if summ["last_area"] > 4.0 * inp.contour_edge_mm ** 2:
        rep.warn(f"the last cross-section before the object went under still covered {summ['last_area']:.0f} mm² "
                 "(a flat top): the film closing over it is not simulated, that part stays uncovered")
    if res.map_info["lost"]:
        rep.warn(f"{res.map_info['lost']} particles left the film mesh away from the object and were dropped")
    if stretch_stats and used == "stokes" and stretch_stats["max_rate"] > STOKES_STRETCH_LIMIT:
        rep.warn(f"max film stretch σ1 = {stretch_stats['max']:.2f} (stretch rate {stretch_stats['max_rate']:.2f}) "
                 f"exceeds the rate {STOKES_STRETCH_LIMIT} up to which the thesis trusts the Stokes model "
                 "(§3.3.5.2); --film-model viscous or auto would be more accurate there")
    if summ["inverted_steps"] and summ["boundary_move_max_mm"] > inp.contour_edge_mm:
        rep.warn(f"the contact line pulled the viscous film by up to {summ['boundary_move_max_mm']:.2f} mm in one "
                 f"step, more than the {inp.contour_edge_mm:g} mm film triangles next to it: triangles inverted in "
                 f"{summ['inverted_steps']} steps; a smaller --depth-step keeps the viscous sheet well resolved")
    if summ["newton_not_converged"]:
        rep.warn(f"the viscous step's Newton solve stopped short of its tolerance in {summ['newton_not_converged']} "
                 "steps (kept; see error.newton_*)")
    if summ["thickness_min_mm"] is not None and summ["thickness_min_mm"] < 0.1 * inp.thickness_mm:
        rep.warn(f"the film thinned to {summ['thickness_min_mm']:.2g} mm (< 10 % of {inp.thickness_mm:g} mm): "
                 "it would likely tear there")
    if not landed.any():
        rep.warn("no particle landed on the object")
    if not 1.0 <= inp.dip_speed_mm_s <= 10.0:
        rep.warn(f"dip speed {inp.dip_speed_mm_s:g} mm/s is outside 1-10 mm/s (the thesis dips at 5 mm/s, its motor "
                 "reaches 10): the Stokes map does not depend on the speed, and the viscous sheet's viscosity is "
                 "fitted at 5 mm/s; the activated film's ageing over a slow dip is not modelled")
    if inp.thickness_mm < 0.2 or inp.thickness_mm > 2.0:
        rep.warn(f"film thickness {inp.thickness_mm:g} mm is far from the thesis' 0.5 mm PVA film; Y = "
                 f"{inp.youngs_modulus_mpa:g} MPa was fitted for that film")
    progress(0.92, "pattern done")
    return HydrographResult(inputs=inp, report=rep, mold=mold, frame=frame, pixel_mm=grid.px,
                            shape=(grid.rows, grid.cols), origin_xy=grid.origin,
                            status=st.reshape(grid.rows, grid.cols),
                            landed_point=res.point.reshape(grid.rows, grid.cols, 3),
                            landed_face=res.face.reshape(grid.rows, grid.cols), pattern_rgb=img,
                            stretch=res.stretch, area_ratio=res.area_ratio, film_model_used=used,
                            steps=res.steps, passes=passes)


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


def _model_colours(mold) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex texture colours (n,3) in [0,1] and has-colour mask."""
    nv = len(mold.vertices)
    f = mold.faces
    vf = np.empty(nv, dtype=np.int64)
    vc = np.empty(nv, dtype=np.int64)
    vf[f.reshape(-1)] = np.repeat(np.arange(len(f)), 3)
    vc[f.reshape(-1)] = np.tile(np.arange(3), len(f))
    bary = np.zeros((nv, 3))
    bary[np.arange(nv), vc] = 1.0
    return model_io.mold_colors_at(mold, vf, bary, mold.vertices)


def _reached_vertices(res: HydrographResult) -> np.ndarray:
    reached = np.zeros(len(res.mold.vertices), dtype=bool)
    faces_hit = np.unique(res.landed_face[res.landed_face >= 0])
    reached[res.mold.faces[faces_hit].reshape(-1)] = True
    return reached


def _preview_colours(res: HydrographResult) -> np.ndarray:
    """The transferred pattern on the model: its texture where the film reached
    it, faded by the film's area stretch A'/A (the ink spreads over a larger
    area, §3.7), dark grey where no film arrived."""
    rgb, has = _model_colours(res.mold)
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
                    from fabsim.sim.preview import render_mesh_preview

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
