"""One simulated immersion (thesis §3.3, Algorithm 1) and the pixel map it gives.

Per time step: 1. lower the object by v_d·dt (here: raise the water plane in the
object's frame), 2. cut it with the water plane: Γs (section.py, eq 3.1),
3. triangulate Ω (film.py), 4. carry the film state over (viscous model),
5. boundary values eq 3.1, 6. solve: Stokes eq 3.2 (film.py) or one implicit
step of the viscous sheet eq 3.3-3.5 (viscous_sheet.py), 7. thickness
(viscous), 8.-9. move the tracked film particles (core film_particles); a
particle that the cross-section has swallowed has reached Γs and sticks to the
object where it crossed the contact line: φ(x) = x̃ (§3.3.6).

`simulate_pass` runs one immersion with one film model and maps every printer
pixel: a tracked lattice interpolated to the pixels (pixel_map.py), with own
particles where the lattice tears, or one particle per pixel.
Frames and units: mm, s; the film frame as in placement.py, water at z = 0.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_dilation

from fabsim import _core

from fabsim.sim.errors import Cancelled, SolverError
from fabsim.sim.hydrographics.film import boundary_values, mesh_film_domain, stokes_velocity
from fabsim.sim.hydrographics.pixel_map import FLOATING, LANDED, LEFT, LOST, NEEDS_PARTICLE, Lattice, area_ratio_on_grid, lattice_to_pixels, stretch_on_grid
from fabsim.sim.hydrographics.viscous_sheet import ViscousFilm

# the lattice tracked during the simulation is this much coarser than the map's
COARSE_FACTOR = 4
# own particles of torn lattice triangles start from the lattice's state at the
# last checkpoint (every LATTICE_CHECKPOINT steps) before the triangle deformed
# by more than this edge ratio
LATTICE_CHECKPOINT = 8
LATTICE_START_DISTORTION = 1.5
WAITING = 5  # particle status: not started yet (skipped by the core)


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


def _make_film(model: str, inp, h0_at=None, frame=None):
    """The film model of a pass: 'stokes', or the viscous sheet with the material of `inp`."""
    if model == "stokes":
        return StokesFilm()

    return ViscousFilm(youngs_modulus_mpa=inp.youngs_modulus_mpa, poisson=inp.poisson,
                       density_kg_m3=inp.density_kg_m3, thickness_mm=inp.thickness_mm, h0_at=h0_at,
                       contour_edge_mm=inp.contour_edge_mm, frame=frame)


@dataclass
class PassResult:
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


def simulate_pass(model, inp, mold, slicer, frame, grid, bvh, rep, progress, cancel, h0_at=None,
                  frac=(0.05, 0.85), label=""):
    """One immersion with film model `model` ('stokes' | 'viscous') and the pixel map
    φ for every printer pixel of `grid`.

    inp: the run's HydrographInputs; mold, slicer, bvh: the posed model, its
    cross-sections and its BVH; frame: the film's FilmFrame; h0_at: the viscous
    sheet's initial thickness field (ink, §3.3.4) or None; frac, label: this
    pass's share of the progress bar and its message prefix. Timed stages go to
    `rep`. Raises SolverError, Cancelled."""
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
    return PassResult(model, status, point, face, bary, stretch, area, (sx, sy), gface, steps, summ, map_info)


def stretch_rate(res: PassResult) -> float:
    """Largest local stretch rate σ1 - 1 over the map (torn triangles left out)."""
    s = res.stretch[np.isfinite(res.stretch)]
    return float(s.max() - 1.0) if len(s) else 0.0


def stretch_limit_depth(res: PassResult, mold, zmin: float, limit: float) -> dict:
    """Where in the dip the map `res` stretches beyond `limit` (σ1 - 1): the depth
    (mm below the object's lowest point, so the dip's depth when the film landed
    there) of the first such landing, and the largest rate before and from it on.
    A landing point's depth is its face's centroid height above `zmin`."""
    rate = res.stretch - 1.0
    ok = np.isfinite(rate) & (res.grid_face >= 0)
    r = rate[ok]
    if not len(r):
        return {"first_depth_mm": None, "rate_max_before": 0.0, "rate_max_after": None}
    depth = mold.vertices[mold.faces[res.grid_face[ok]]][:, :, 2].mean(axis=1) - zmin
    over = r > limit
    if not over.any():
        return {"first_depth_mm": None, "rate_max_before": float(r.max()), "rate_max_after": None}
    first = float(depth[over].min())
    before = r[depth < first]
    return {"first_depth_mm": first, "rate_max_before": float(before.max()) if len(before) else 0.0,
            "rate_max_after": float(r[depth >= first].max())}
