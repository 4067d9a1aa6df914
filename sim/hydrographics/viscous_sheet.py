"""The nonlinear viscous sheet film model (thesis §3.3.3-§3.3.5, Algorithm 1).

Unlike the Stokes model the viscous sheet carries state from step to step,
per film vertex: its velocity u (inertia, eq 3.3), its rest position R on the
flat film before the dip (material coordinates) and its initial thickness h0
(the film's 0.5 mm plus the ink, §3.3.4). From R the thickness of every
triangle follows volume conservation exactly, h = h0·A0/A (A0 = the triangle's
area at rest, A now), without accumulating interpolation error step by step.

Each step (Algorithm 1): the new Ω is triangulated reusing the previous
step's moved interior vertices (§3.3.5.1: "part of the previous frame's
vertices as samples", keeping their state exact); other vertices get the
state by barycentric interpolation in the previous, moved mesh; eq 3.1 sets
the boundary; one implicit Euler step of eq 3.3 (core `viscous_sheet_step`,
Green-strain membrane energy eq 3.4, Newton) gives the step's velocity.

Units: mm, s, MPa, kg/m³.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fabsim import _core

from fabsim.sim.errors import SolverError
from fabsim.sim.hydrographics.film import FilmMesh, inside_even_odd


# Stokes-Rayleigh analogy (Batty et al.): an elastic step of modulus Y from
# the start-of-step state is a viscous step of viscosity ~ Y·dt. The thesis fits
# Y = 1.82 MPa at its own time step, which it does not state; fabsim reads Y as
# the modulus at dt = 0.1 s (its default: 0.5 mm per step at 5 mm/s) and scales
# it as Y·0.1 s/dt, so the sheet's viscosity (and the result) does not depend
# on the chosen time step.
REFERENCE_DT_S = 0.1


@dataclass
class _State:
    X: np.ndarray      # (n,2) vertex positions at the end of the last step [mm]
    F: np.ndarray      # (m,3) int32
    U: np.ndarray      # (n,2) last step's velocity [mm/s]
    R: np.ndarray      # (n,2) rest positions [mm]
    h0: np.ndarray     # (n,) initial thickness at R [mm]
    interior: np.ndarray  # (n,) bool: not on Γs or Γv


def _tri_area(P: np.ndarray, F: np.ndarray) -> np.ndarray:
    a, b, c = P[F[:, 0]], P[F[:, 1]], P[F[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def stretch_from_rest(R: np.ndarray, X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(m,) largest singular value of the rest -> current map per triangle."""
    Dm = np.stack([R[F[:, 1]] - R[F[:, 0]], R[F[:, 2]] - R[F[:, 0]]], axis=2)
    Ds = np.stack([X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]]], axis=2)
    det = np.linalg.det(Dm)
    ok = np.abs(det) > 1e-14
    out = np.full(len(F), np.nan)
    if ok.any():
        J = Ds[ok] @ np.linalg.inv(Dm[ok])
        out[ok] = np.linalg.svd(J, compute_uv=False)[:, 0]
    return out


# Most viscous steps converge in 3-5 Newton iterations; the steps where the contact line
# drags the film by several triangles took up to ~70 on the bundled models at 60 mm (Bob
# and the cat; a cap of 15 left 9 and 15 steps short, 50 still one). The cap only bounds a
# solve that stalls: an unconverged step makes the run not ok.
VISCOUS_NEWTON_MAX_ITER = 100


class ViscousFilm:
    """Film state and the viscous step, used by immersion.simulate_pass."""

    name = "viscous"

    def __init__(self, youngs_modulus_mpa=1.82, poisson=0.5, density_kg_m3=1300.0, thickness_mm=0.5,
                 h0_at=None, contour_edge_mm=1.0, newton_tol=1e-5, newton_max_iter=None,
                 reference_dt_s=REFERENCE_DT_S, frame=None):
        self.Y = float(youngs_modulus_mpa)
        self.dt_ref = float(reference_dt_s)
        self.frame = frame
        self.nu = float(poisson)
        self.rho = float(density_kg_m3)
        self.h_base = float(thickness_mm)
        self.h0_at = h0_at
        self.edge = float(contour_edge_mm)
        self.tol = newton_tol
        self.max_iter = VISCOUS_NEWTON_MAX_ITER if newton_max_iter is None else int(newton_max_iter)
        self.state: _State | None = None
        self._steiner: np.ndarray | None = None  # indices into state of the reused vertices

    def _h0(self, R):
        return self.h0_at(R) if self.h0_at is not None else np.full(len(R), self.h_base)

    # Algorithm 1 step 3: vertices of the previous step to keep
    def steiner_points(self, sec):
        st = self.state
        self._steiner = None
        if st is None or not sec.loops:
            return None
        idx = np.flatnonzero(st.interior)
        if not len(idx):
            return None
        P = st.X[idx]
        keep = ~inside_even_odd(P, sec.loops)
        if self.frame is not None:  # Triangle fails on points (almost) on a segment
            keep &= self.frame.contains(P, 0.5 * self.edge)
        # away from the new contact line: the boundary's own points are spaced
        # by the Γs edge; a reused vertex closer than that would make slivers
        from scipy.spatial import cKDTree

        bpts = np.concatenate(sec.loops)
        d, _ = cKDTree(bpts).query(P)
        keep &= d > 0.75 * self.edge
        idx, P = idx[keep], P[keep]
        if len(P) > 1:
            # thin out vertices the flow pushed together (converging film)
            pairs = cKDTree(P).query_pairs(0.4 * self.edge, output_type="ndarray")
            if len(pairs):
                drop = np.zeros(len(P), dtype=bool)
                for a, b in pairs:  # greedy: keep the lower index of each close pair
                    if not drop[a]:
                        drop[b] = True
                idx, P = idx[~drop], P[~drop]
        self._steiner = idx
        return P

    def _transfer(self, mesh: FilmMesh, n_boundary: int):
        """State (U, R, h0) on the new mesh's vertices."""
        n = len(mesh.V2)
        st = self.state
        if st is None:
            R = mesh.V2.copy()
            return np.zeros((n, 2)), R, self._h0(R)
        U = np.empty((n, 2))
        R = np.empty((n, 2))
        h0 = np.empty(n)
        done = np.zeros(n, dtype=bool)
        if self._steiner is not None and len(self._steiner):
            k = len(self._steiner)
            sl = slice(n_boundary, n_boundary + k)
            U[sl], R[sl], h0[sl] = st.U[self._steiner], st.R[self._steiner], st.h0[self._steiner]
            done[sl] = True
        rest = np.flatnonzero(~done)
        tri, bary = _core.locate_points_2d(st.X, st.F, mesh.V2[rest])
        tri, bary = np.asarray(tri), np.asarray(bary)
        inside = tri >= 0
        r_in = rest[inside]
        c = st.F[tri[inside]]
        w = bary[inside]
        U[r_in] = np.einsum("kc,kcd->kd", w, st.U[c])
        R[r_in] = np.einsum("kc,kcd->kd", w, st.R[c])
        h0[r_in] = np.einsum("kc,kc->k", w, st.h0[c])
        r_out = rest[~inside]
        if len(r_out):  # a sliver next to Γs the moved mesh does not cover: nearest vertex
            from scipy.spatial import cKDTree

            _, j = cKDTree(st.X).query(mesh.V2[r_out])
            U[r_out], R[r_out], h0[r_out] = st.U[j], st.R[j], st.h0[j]
        if self.h0_at is not None:
            h0 = self.h0_at(R)  # the ink is printed at the rest position: sample, do not blur
        return U, R, h0

    def velocity(self, mesh: FilmMesh, fixed: np.ndarray, values: np.ndarray, dt: float):
        # boundary vertices (markers != 0) come first in Triangle's output
        n_boundary = int(np.flatnonzero(mesh.marker == 0)[0]) if np.any(mesh.marker == 0) else len(mesh.V2)
        U0, R, h0 = self._transfer(mesh, n_boundary)
        F = mesh.F
        A = _tri_area(mesh.V2, F)
        A0 = np.abs(_tri_area(R, F))
        h0_t = h0[F].mean(axis=1)
        # volume kept per triangle (§3.3.4): h = h0·A0/A
        h = h0_t * A0 / np.maximum(np.abs(A), 1e-300)
        h = np.clip(h, 1e-4 * self.h_base, None)
        if dt <= 0:
            self.state = _State(mesh.V2.copy(), F, U0, R, h0, mesh.marker == 0)
            return np.zeros_like(U0), {"newton_iterations": 0, "converged": True}
        U, iters, g_rel, conv = _core.viscous_sheet_step(mesh.V2, F, h, U0, fixed, values, dt,
                                                         self.Y * self.dt_ref / dt, self.nu, self.rho, self.tol,
                                                         self.max_iter)
        U = np.asarray(U)
        if not np.all(np.isfinite(U)):
            raise SolverError("the viscous film step produced non-finite velocities")
        Xn = mesh.V2 + dt * U
        self.state = _State(Xn, F, U, R, h0, mesh.marker == 0)
        s = stretch_from_rest(R, Xn, F)
        An = _tri_area(Xn, F)
        # (rest areas ~0 come from film next to Γs that the moved mesh did not
        # cover and took its nearest vertex's state: no thickness to report)
        h_new = h0_t * A0 / np.maximum(np.abs(An), 1e-300)
        return U, {"newton_iterations": int(iters), "residual": float(g_rel), "converged": bool(conv),
                   "max_stretch_rate": float(np.nanmax(s) - 1.0) if np.isfinite(s).any() else 0.0,
                   "thickness_min_mm": float(h_new[A0 > 1e-9 * max(float(A0.max()), 1e-300)].min()), "inverted_triangles": int(np.count_nonzero(An <= 0))}
