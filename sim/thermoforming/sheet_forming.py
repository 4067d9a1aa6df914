"""Quasi-static forming of the plastic sheet (thesis §4.3.2): a loading phase
(clamp descends, the sheet touches and slides on the mold with friction), then
a vacuum phase (pressure ramps up; a vertex that reaches d = h0/2 sticks there
for good). Each step: Newton in the core (`sheet_equilibrium`), then the plastic
update of every triangle past yield (`sheet_plastic_update`).

A step whose Newton solve fails is retried as two half steps (the load
interpolated), down to `max_substep_depth`; past that the run stops with a
`SolverError` saying where. Python only orchestrates: every per-element and
per-vertex loop is in the core.

Units: mm, N, MPa (N/mm²). Pressures arrive in Pa and are converted here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fabsim import _core

from fabsim.sim.errors import Cancelled, SolverError
from fabsim.sim.thermoforming.self_contact import SelfContactStats, safe_moves, safe_start, self_contact_scale
from fabsim.sim.thermoforming.sheet_mesh import SheetMesh, triangle_areas_mm2

PA_TO_MPA = 1e-6
# The divergence guard's stretch: a thermoforming sheet tears long before an
# edge reaches this many times its rest length (draw ratios of hot PE, PS and
# PETG stay below ~10); a longer edge is a numerical blow-up, not forming.
MAX_EDGE_STRETCH = 25.0
# A continued Newton round must halve the residual, else the
# step is split instead (slow but steady rounds are seen on wrinkled sheets)
PROGRESS_PER_CONTINUATION = 0.5
# Re-solves of one step after triangles turned over during it (_unload_new_folds)
FOLD_REFINEMENTS = 2
N_M3_TO_N_MM3 = 1e-9


@dataclass
class SdfField:
    """The solid the sheet meets: the mold's signed distance samples (nz, ny, nx)
    mm at origin + (i, j, k) * h (negative inside), interpolated with `order`
    (1 trilinear, 3 tricubic), and optionally the bed, the half-space z < bed_z,
    kept analytic."""

    values: np.ndarray
    origin: np.ndarray
    h: float
    order: int = 1
    bed_z: float | None = None
    exact_mold: Callable[[np.ndarray], np.ndarray] | None = None  # exact signed distance (BVH), optional
    closest_mold: Callable[[np.ndarray], tuple] | None = None     # exact closest points (BVH), optional

    def project_to_offset(self, points: np.ndarray, offset: float) -> np.ndarray:
        """Each point moved along the solid's normal to distance `offset` from
        mold ∪ bed (exact where a BVH is known, else along the field)."""
        p = np.ascontiguousarray(points, dtype=np.float64)
        if self.exact_mold is None or self.closest_mold is None:
            q = p.copy()
            for _ in range(6):
                d, g = self.eval(q)
                q = q + (offset - d)[:, None] * g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12) ** 2
            return q
        sd = np.asarray(self.exact_mold(p))
        cp = np.asarray(self.closest_mold(p)[3])
        v = p - cp
        nv = np.linalg.norm(v, axis=1, keepdims=True)
        _, g = self.eval_mold(p)
        g = g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
        n = np.where(nv > 1e-9, np.sign(sd)[:, None] * v / np.maximum(nv, 1e-300), g)
        q = cp + offset * n
        if self.bed_z is not None:
            bed = (p[:, 2] - self.bed_z) < sd
            q[bed] = np.c_[p[bed, :2], np.full(int(bed.sum()), self.bed_z + offset)]
        return q

    def exact(self, points: np.ndarray) -> np.ndarray:
        """Exact distance to mold ∪ bed where a BVH is known, else the interpolated field."""
        if self.exact_mold is None:
            return self.eval(points)[0]
        d = np.asarray(self.exact_mold(np.ascontiguousarray(points, dtype=np.float64)))
        if self.bed_z is not None:
            d = np.minimum(d, np.asarray(points)[:, 2] - self.bed_z)
        return d

    def eval_mold(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d, g = _core.sdf_eval(self.values, self.origin, float(self.h),
                              np.ascontiguousarray(points, dtype=np.float64), self.order)
        return np.asarray(d), np.asarray(g)

    def eval(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance to mold ∪ bed and the gradient of the nearer one."""
        d, g = self.eval_mold(points)
        if self.bed_z is None:
            return d, g
        db = np.asarray(points)[:, 2] - self.bed_z
        bed = db < d
        g = g.copy()
        g[bed] = (0.0, 0.0, 1.0)
        return np.where(bed, db, d), g


@dataclass
class SheetMaterial:
    youngs_mpa: float
    poisson: float
    thickness_mm: float
    yield_stress_pa: float      # inf: elastic only
    hardening_pa: float

    @property
    def ks(self) -> float:
        """k_s = Y h0 / (1 - nu^2), N/mm (eq 4.2)."""
        return self.youngs_mpa * self.thickness_mm / (1.0 - self.poisson ** 2)

    @property
    def bending_stiffness(self) -> float:
        """D = Y h0^3 / (12 (1 - nu^2)), N mm."""
        return self.youngs_mpa * self.thickness_mm ** 3 / (12.0 * (1.0 - self.poisson ** 2))

    @property
    def plastic(self) -> bool:
        return math.isfinite(self.yield_stress_pa)

    def yield_resultant(self) -> float:
        """sigma_0 h0 in N/mm: the thesis' sigma is the stress of eq 4.2 and sigma_0 a stress in Pa."""
        return self.yield_stress_pa * PA_TO_MPA * self.thickness_mm

    def hardening_resultant(self) -> float:
        return self.hardening_pa * PA_TO_MPA * self.thickness_mm


@dataclass
class FormingSettings:
    contact_stiffness_n_mm3: float = 5e8 * N_M3_TO_N_MM3
    friction: float = 0.8
    friction_eps_mm: float = 0.01
    stick_on_contact: bool = False
    newton_max_iterations: int = 50
    newton_rtol: float = 1e-6
    # a line-search trial whose energy change is below the energy's round-off is
    # judged by its residual (core: residual_fallback_rtol); off: the energy alone
    residual_line_search: bool = True
    linear_solver: str = "cg"
    max_substep_depth: int = 4       # a step that does not converge is split in halves down to 2^-4 of it
    newton_continuations: int = 9     # Newton restarted from its last iterate while it still makes progress
    chamber_walls: bool = True        # the forming chamber's side walls under the clamp frame (contact planes)
    max_step_mm: float = 1.0          # cap on one Newton iteration's move when a solid is present
    settle_tol_mm: float = 1e-3       # hold phase ends when no vertex moves more than this
    settle_steps: int = 5             # ... or when nothing attached over this many steps
    settle_creep_mm: float = 0.05     #     while no vertex moved more than this per step
    predictor: bool = True            # extrapolate the last loading step as the next initial guess
    bending: bool = True              # the sheet's physical bending stiffness (core/sheet/bending_hinges.h)
    self_contact: bool = True         # the sheet's self-contact barrier where a mold can fold it (self_contact.py)


@dataclass
class StepLog:
    phase: str
    clamp_z_mm: float
    pressure_pa: float
    newton_iterations: int
    residual_n: float
    residual_relative: float
    converged: bool               # every sub-step of it reached Newton's tolerance
    substeps: int
    attached: int
    yielded: int
    max_move_mm: float
    linear_iterations: int
    time_s: float


@dataclass
class FormingState:
    """Everything that evolves: positions, plastic state, attachment."""

    x: np.ndarray                 # (n,3) mm
    Fp: np.ndarray                # (m,2,2)
    attached: np.ndarray          # (n,) bool, stuck to the mold for good
    attach_step: np.ndarray       # (n,) int, step index of attachment (-1: never)

    def copy(self) -> "FormingState":
        return FormingState(self.x.copy(), self.Fp.copy(), self.attached.copy(), self.attach_step.copy())


@dataclass
class FormingRun:
    state: FormingState
    steps: list[StepLog] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    max_plastic_residual: float = 0.0
    max_fold_faces: int = 0       # most triangles at once turned over in a fold (no pressure on them)
    # sub-steps that ended unconverged even at the deepest split: (step, phase, clamp z mm, pressure Pa,
    # relative residual, residual N, worst vertex position mm); the run's report is then not ok
    unconverged: list = field(default_factory=list)
    loaded_state: FormingState | None = None  # the state at the end of the loading phase
    yielded_ever: np.ndarray | None = None
    self_contact: SelfContactStats | None = None  # None: self-contact off
    direct_solver_retries: int = 0   # solves the iterative solver left unconverged, tried again with LDLᵀ
    direct_solver_rescues: int = 0   # of those, solves LDLᵀ brought to the tolerance
    residual_judged_trials: int = 0  # line-search trials the energy could not resolve, judged by the residual


def _add_counts(more: dict, before: dict, g0: float) -> dict:
    """`more`, the info of a solve continuing `before`, with the work of both
    and the residual measured against the first start's."""
    more["iterations"] += before["iterations"]
    more["linear_iterations"] += before["linear_iterations"]
    more["grad_norm_initial"] = g0
    return more


def rest_geometry(sheet: SheetMesh) -> tuple[np.ndarray, np.ndarray]:
    """Dm^-1 (m,2,2) and rest areas A0 (m,) mm² of the flat sheet."""
    xy = sheet.rest_xy
    f = sheet.faces
    Dm = np.stack([xy[f[:, 1]] - xy[f[:, 0]], xy[f[:, 2]] - xy[f[:, 0]]], axis=2)  # (m,2,2) columns = edges
    det = Dm[:, 0, 0] * Dm[:, 1, 1] - Dm[:, 0, 1] * Dm[:, 1, 0]
    if np.any(det <= 0):
        raise SolverError("sheet mesh has inverted or degenerate rest triangles")
    return np.linalg.inv(Dm), 0.5 * det


def sheet_hinges(rest_xy: np.ndarray, faces: np.ndarray, bending_stiffness: float) -> tuple[np.ndarray, np.ndarray]:
    """Interior edges as hinges (a, b, c, d): edge a-b, c opposite in (a, b, c),
    d opposite in (b, a, d); and k_e = D 3|e|^2/(A1 + A2) from the flat sheet."""
    f = np.asarray(faces, dtype=np.int64)
    m = len(f)
    u = f.reshape(-1)
    v = f[:, [1, 2, 0]].reshape(-1)
    opp = f[:, [2, 0, 1]].reshape(-1)
    tri = np.repeat(np.arange(m), 3)
    n = int(f.max()) + 1
    key = np.minimum(u, v) * n + np.maximum(u, v)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    pair = np.nonzero(ks[1:] == ks[:-1])[0]
    i1, i2 = order[pair], order[pair + 1]
    hinges = np.stack([u[i1], v[i1], opp[i1], opp[i2]], axis=1).astype(np.int32)
    xy = np.asarray(rest_xy, dtype=np.float64)
    area = np.abs(triangle_areas_mm2(xy, f))
    e2 = np.sum((xy[hinges[:, 1]] - xy[hinges[:, 0]]) ** 2, axis=1)
    k = bending_stiffness * 3.0 * e2 / (area[tri[i1]] + area[tri[i2]])
    return np.ascontiguousarray(hinges), np.ascontiguousarray(k)


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """(k,2) int: each edge of the triangles (m,3) once, lower index first."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def triangle_areas(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    e1 = x[faces[:, 1]] - x[faces[:, 0]]
    e2 = x[faces[:, 2]] - x[faces[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)


def face_values_to_vertices(values: np.ndarray, faces: np.ndarray, n: int) -> np.ndarray:
    """(n,) sum over each vertex's incident faces of the per-face `values` (m,)."""
    return np.bincount(np.asarray(faces).reshape(-1), weights=np.repeat(values, 3), minlength=n)


def vertex_areas(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """One third of each vertex's one-ring area (the M of eq 4.8), mm²."""
    return face_values_to_vertices(triangle_areas(x, faces) / 3.0, faces, len(x))


class SheetFormer:
    """Runs the two phases on one sheet. Holds the fixed data of a run; the
    evolving data is the FormingState it returns."""

    def __init__(self, sheet: SheetMesh, material: SheetMaterial, settings: FormingSettings,
                 sdf: SdfField | None, progress: Callable[[float, str], None] | None = None,
                 cancel: Callable[[], bool] | None = None):
        self.sheet = sheet
        self.faces = np.ascontiguousarray(sheet.faces, dtype=np.int32)
        self.material = material
        self.settings = settings
        self.sdf = sdf
        self.Dm_inv, self.area0 = rest_geometry(sheet)
        self.progress = progress or (lambda f, m: None)
        self.cancel = cancel or (lambda: False)
        self.boundary = sheet.boundary.astype(bool)
        self.edge_mm = float(np.sqrt(np.mean(self.area0)) * 1.52)  # mean edge of a near-equilateral mesh
        # the clamp frame's opening: the sheet's square rest outline (its clamped rim)
        self.frame_half = 0.5 * float(np.ptp(sheet.rest_xy[:, 0]))
        self.ceiling_z: float | None = None  # the clamp's start height (form() sets it)
        self.edges = unique_edges(self.faces)
        self.rest_edge_mm = np.linalg.norm(sheet.rest_xy[self.edges[:, 0]] - sheet.rest_xy[self.edges[:, 1]], axis=1)
        if settings.bending:
            self.hinges, self.hinge_k = sheet_hinges(sheet.rest_xy, self.faces, material.bending_stiffness)
        else:
            self.hinges, self.hinge_k = np.zeros((0, 4), np.int32), np.zeros(0)
        self.rest_vertex_area = face_values_to_vertices(self.area0 / 3.0, self.faces, len(sheet.rest_xy))
        # Newton's absolute residual floor, N: far below any physical force on a vertex
        self.newton_atol = 1e-7 * material.ks * self.edge_mm
        self.delta = 0.5 * material.thickness_mm  # contact offset h0/2
        self._empty3 = np.zeros((0, 0, 0))
        self.step_index = 0
        self.run = None
        self.newton_times: dict[str, float] = {}  # where Newton's time goes, summed over the run
        self.air = None  # AirPocketForest of the current vacuum phase (sim/thermoforming/air_pockets.py)
        self.self_contact = None  # SelfContactScale while forming with self-contact (set by form())

    # ---- one Newton solve ------------------------------------------------
    def _newton(self, x0: np.ndarray, fixed: np.ndarray, Fp: np.ndarray, pressure_mpa: float,
                contact: bool, friction_data, pressure_weight: np.ndarray | None = None,
                atol: float | None = None, linear_solver: str | None = None,
                start: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
        """One Newton solve from x0. start (n,3) mm: the load step's first start
        (None: x0), its lagged data: the contact areas M of eq 4.8 and the
        positions the pressure's swept volumes are measured from."""
        start = x0 if start is None else start
        s = _core.NewtonSettings()
        s.max_iterations = self.settings.newton_max_iterations
        s.rtol = self.settings.newton_rtol
        s.atol = self.newton_atol if atol is None else atol
        s.linear_solver = linear_solver or self.settings.linear_solver
        if not self.settings.residual_line_search:
            s.residual_fallback_rtol = -1.0
        s.pressure = pressure_mpa
        if contact and self.sdf is not None:
            s.contact_stiffness = self.settings.contact_stiffness_n_mm3
            s.contact_offset = self.delta
            s.max_step = self.settings.max_step_mm
            s.sdf_order = int(self.sdf.order)
            if self.sdf.bed_z is not None:
                s.bed_contact = True
                s.bed_z = float(self.sdf.bed_z)
                s.frame_half = self.frame_half if self.settings.chamber_walls else 0.0
        if self.self_contact is not None:
            s.self_contact_dhat = self.self_contact.dhat_mm
            s.self_contact_kappa = self.self_contact.kappa_n_mm
        if friction_data is not None:
            s.friction_mu = self.settings.friction
            s.friction_eps = self.settings.friction_eps_mm
            lam, nrm, anchor = friction_data
        else:
            lam, nrm, anchor = np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
        B = np.ascontiguousarray(self.Dm_inv @ np.linalg.inv(Fp))
        if self.sdf is not None and contact:
            vals, org, h = self.sdf.values, self.sdf.origin, float(self.sdf.h)
        else:
            vals, org, h = self._empty3, np.zeros(3), 1.0
        M = self._contact_area(start)
        x, info = _core.sheet_equilibrium(
            np.ascontiguousarray(x0), self.faces, B, self.area0, np.ascontiguousarray(fixed),
            self.material.ks, self.material.poisson, M, vals, np.asarray(org, dtype=np.float64), h,
            np.ascontiguousarray(lam, dtype=np.float64), np.ascontiguousarray(nrm, dtype=np.float64),
            np.ascontiguousarray(anchor, dtype=np.float64), self.hinges, self.hinge_k,
            np.zeros(0) if pressure_weight is None else np.ascontiguousarray(pressure_weight, dtype=np.float64), s,
            np.ascontiguousarray(start))
        for key in ("time_assemble_s", "time_solve_s", "time_line_search_s"):
            self.newton_times[key] = self.newton_times.get(key, 0.0) + float(info[key])
        if self.run is not None:
            self.run.residual_judged_trials += int(info["line_search_residual_judged"])
        if self.self_contact is not None and self.run is not None:
            self.run.self_contact.add_newton(info)
        return np.asarray(x), dict(info)

    def _fold_faces(self, x: np.ndarray, fixed: np.ndarray) -> np.ndarray:
        """(m,) bool: free triangles whose outer side faces the solid. Where hoop
        compression at a concave foot folds the sheet, a layer turns over; in a
        real fold that layer is sandwiched between two others and no air
        reaches it. Loaded with the pressure it would be pushed away from the
        mold and, being yielded, flow without bound (seen on the truncated cone
        at 2 mm² before the sheet had self-contact, thesis §4.7)."""
        f = self.faces
        e1 = x[f[:, 1]] - x[f[:, 0]]
        e2 = x[f[:, 2]] - x[f[:, 0]]
        n = np.cross(e1, e2)
        _, g = self.sdf.eval(x[f].mean(axis=1))
        return (np.einsum("ij,ij->i", n, g) < 0.0) & ~fixed[f].all(axis=1)

    def _contact_area(self, x: np.ndarray) -> np.ndarray:
        """M of eq 4.8: a third of the one-ring area, never below the rest area,
        so a triangle crushed to a sliver cannot switch its vertices' contact off."""
        return np.maximum(vertex_areas(x, self.faces), self.rest_vertex_area)

    def divergence_guard(self, state: FormingState, phase: str, z: float, p: float) -> None:
        """The divergence guard. The sheet cannot leave the former's chamber (above
        the bed, inside the clamp frame's walls, below the clamp's start height),
        and no edge of a sheet can stretch MAX_EDGE_STRETCH times its rest length
        in one forming: either means the step blew up, and the run stops here
        instead of writing a wrong sheet."""
        x = state.x
        slack = self.delta + 0.5 * self.edge_mm  # within the contact offset of a wall, plus round-off
        out = (np.abs(x[:, 0]) > self.frame_half + slack) | (np.abs(x[:, 1]) > self.frame_half + slack)
        if self.sdf is not None and self.sdf.bed_z is not None:
            out |= x[:, 2] < self.sdf.bed_z - self.material.thickness_mm
        if self.ceiling_z is not None:
            out |= x[:, 2] > self.ceiling_z + slack
        place = f"step {self.step_index} (clamp z {z:.2f} mm, pressure {p:.0f} Pa)"
        if np.any(out):
            v = int(np.nonzero(out)[0][0])
            raise SolverError(
                f"{phase} phase diverged at {place}: {int(out.sum())} sheet vertices left the forming chamber "
                f"(vertex {v} at {np.array2string(x[v], precision=1)} mm; the chamber is |x|, |y| <= "
                f"{self.frame_half:.1f} mm between the bed and the clamp's start height); nothing was written")
        e = self.edges
        stretch = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1) / self.rest_edge_mm
        worst = int(np.argmax(stretch))
        if stretch[worst] > MAX_EDGE_STRETCH:
            mid = 0.5 * (x[e[worst, 0]] + x[e[worst, 1]])
            raise SolverError(
                f"{phase} phase diverged at {place}: a sheet edge near {np.array2string(mid, precision=1)} mm is "
                f"{stretch[worst]:.0f} times its rest length (more than {MAX_EDGE_STRETCH:g}, which no sheet "
                f"survives); nothing was written")

    def _friction_data(self, x: np.ndarray, fixed: np.ndarray):
        """Lagged normal force, normal and anchor of eq 4.9 at the step start."""
        if self.sdf is None or self.settings.friction <= 0 or self.settings.stick_on_contact:
            return None
        # the contact force of eq 4.8 from the mold and the bed, summed
        d, g = self.sdf.eval_mold(x)
        force = np.maximum(self.delta - d, 0.0)[:, None] * g
        if self.sdf.bed_z is not None:
            force[:, 2] += np.maximum(self.delta - (x[:, 2] - self.sdf.bed_z), 0.0)
        M = self._contact_area(x)
        force *= (self.settings.contact_stiffness_n_mm3 * M)[:, None]
        force[fixed] = 0.0
        lam = np.linalg.norm(force, axis=1)
        if not np.any(lam > 0):
            return None
        nrm = force / np.maximum(lam, 1e-300)[:, None]
        return lam, nrm, x.copy()

    # ---- attachment (vacuum phase, or stick-on-contact) ------------------
    def _attach(self, state: FormingState, x_prev: np.ndarray) -> int:
        """Vertices with d < h0/2 stick at the point between their previous and
        current positions where d = h0/2 (§4.3.1.3, 4.). Returns how many."""
        if self.sdf is None:
            return 0
        free = ~(state.attached | self.boundary)
        idx = np.nonzero(free)[0]
        if len(idx) == 0:
            return 0
        d_now, _ = self.sdf.eval(state.x[idx])
        hit = idx[d_now < self.delta]
        if len(hit) == 0:
            return 0
        # The attachment point is the current (equilibrium) position moved
        # onto the exact offset surface d = h0/2. The thesis takes the point of
        # the segment previous→current where d = h0/2; for the small moves of a
        # stiff sheet the two agree, but the yielded sheet moves millimetres in a
        # step and the segment point then lands far from its neighbours and folds
        # the mesh (seen on a truncated cone). The exact geometry (BVH) is used
        # because the grid's interpolation error near edges (~0.4 mm at 2 mm
        # voxels) exceeds h0/2 for thin sheets.
        b = self.sdf.project_to_offset(state.x[hit], self.delta)
        if self.self_contact is not None:
            hit, b = self._safe_attachment(state, hit, b)
        state.x[hit] = b
        state.attached[hit] = True
        state.attach_step[hit] = self.step_index
        return len(hit)

    # ---- one load step with sub-stepping ----------------------------------
    def _step(self, state: FormingState, phase: str, z_from: float, z_to: float, p_from: float, p_to: float,
              depth: int = 0) -> tuple[FormingState, dict, int]:
        """Advance from (z_from, p_from) to (z_to, p_to). Returns the new state,
        the last Newton info and the number of sub-steps used."""
        trial = state.copy()
        x_prev = state.x.copy()
        fixed = self.boundary | trial.attached
        contact = self.sdf is not None
        # boundary (clamp) moves rigidly in z
        dz = z_to - z_from
        guess = trial.x.copy()
        if dz != 0.0:
            guess[self.boundary, 2] += dz
            free = ~fixed
            cand = guess[free].copy()
            last = getattr(self, "_last_load_increment", None)
            if self.settings.predictor and last is not None and last[0] != 0.0:
                # linear predictor along the loading path: the last step's motion, scaled
                cand += (dz / last[0]) * last[1][free]
            else:
                cand[:, 2] += dz
            if contact:
                dc, _ = self.sdf.eval(cand)
                ok = dc >= self.delta
                sub = guess[free]
                sub[ok] = cand[ok]
                guess[free] = sub
            else:
                guess[free] = cand
        if self.self_contact is not None and dz != 0.0:
            guess = self._safe_guess(trial.x, guess, fixed, dz)
        if self.sdf is None and p_to > 0 and np.ptp(guess[:, 2]) < 1e-9:
            guess = self._inflation_guess(guess, p_to)
        friction = self._friction_data(trial.x, fixed) if phase == "loading" else None
        weight = None
        if contact and p_to > 0:
            folded = self._fold_faces(trial.x, fixed)
            if self.run is not None:
                self.run.max_fold_faces = max(self.run.max_fold_faces, int(folded.sum()))
            if folded.any():
                weight = (~folded).astype(np.float64)
            if self.air is not None:
                w_air = self.air.pressure_weight(trial.x, p_to)
                if w_air is not None:
                    weight = w_air if weight is None else weight * w_air
        x_new, info = self._converged_solve(guess, fixed, trial.Fp, p_to * PA_TO_MPA, contact, friction, weight)
        if contact and p_to > 0:
            x_new, info = self._unload_new_folds(x_new, info, fixed, trial.Fp, p_to, friction, weight)
        finite = bool(np.all(np.isfinite(x_new)))
        has_increment = z_to != z_from or p_to != p_from
        if not (info["converged"] and finite):
            if depth < self.settings.max_substep_depth and has_increment:
                # smaller increments: the load interpolated, each half from its own equilibrium
                zm, pm = 0.5 * (z_from + z_to), 0.5 * (p_from + p_to)
                mid, _, n1 = self._step(state, phase, z_from, zm, p_from, pm, depth + 1)
                end, info2, n2 = self._step(mid, phase, zm, z_to, pm, p_to, depth + 1)
                return end, info2, n1 + n2
            if not finite:
                raise SolverError(
                    f"{phase} phase diverged at step {self.step_index} (clamp z {z_to:.2f} mm, pressure "
                    f"{p_to:.1f} Pa): non-finite positions even after {2 ** depth} sub-steps ({info['reason']})")
            self._record_unconverged(phase, z_to, p_to, info, x_new)
        if phase == "loading":
            self._last_load_increment = (dz, x_new - state.x)
        trial.x = x_new
        if phase == "vacuum" or self.settings.stick_on_contact:
            self._attach(trial, x_prev)
        self._plastic(trial)
        return trial, info, 1

    def _converged_solve(self, guess: np.ndarray, fixed: np.ndarray, Fp: np.ndarray, pressure_mpa: float,
                         contact: bool, friction, weight) -> tuple[np.ndarray, dict]:
        """Newton from `guess`, continued while it makes progress, with the
        settings' linear solver and, if that does not converge, with the direct
        one (LDLᵀ) from the best iterate so far. Returns the best iterate (the
        smallest residual) and its solve info, measured against the first
        start's residual. Every round solves the problem of `guess`: where
        loaded triangles border unloaded ones (folds, trapped air) the pressure
        force depends on the start its swept volumes are measured from, and a
        round restarted from its own start solved a new problem, its residual
        jumping by 10^4 (the cat's step 68)."""
        x, info = self._newton(guess, fixed, Fp, pressure_mpa, contact, friction, weight, start=guess)
        g0 = float(info["grad_norm_initial"])
        atol = max(self.newton_atol, self.settings.newton_rtol * g0)
        x, info = self._continued(x, info, g0, atol, fixed, Fp, pressure_mpa, contact, friction, weight, guess)
        if info["converged"] or self.settings.linear_solver == "ldlt" or not np.all(np.isfinite(x)):
            return x, info
        # Block-Jacobi CG gives inexact directions along a slack sheet's flat
        # (wrinkled, tension-field) directions; there Newton wanders at a linear
        # rate, its residual even growing while the energy falls (the demo
        # dome's first vacuum step near the bed). An exact factorisation
        # converges there; it is slower per iteration, so only failing solves use it.
        if self.run is not None:
            self.run.direct_solver_retries += 1
        x2, more = self._newton(x, fixed, Fp, pressure_mpa, contact, friction, weight, atol=atol,
                                linear_solver="ldlt", start=guess)
        _add_counts(more, info, g0)
        x2, more = self._continued(x2, more, g0, atol, fixed, Fp, pressure_mpa, contact, friction, weight, guess,
                                   linear_solver="ldlt")
        if self.run is not None and more["converged"]:
            self.run.direct_solver_rescues += 1
        return (x2, more) if more["converged"] or more["grad_norm"] < info["grad_norm"] else (x, info)

    def _continued(self, x, info, g0, atol, fixed, Fp, pressure_mpa, contact, friction, weight, start,
                   linear_solver: str | None = None) -> tuple[np.ndarray, dict]:
        """A solve stopped at the iteration limit goes on from its last iterate
        (the same load and lagged data) while each round at least halves the
        residual; the best iterate is kept, since a round can end worse than it began."""
        best = (x, info)
        for _ in range(self.settings.newton_continuations):
            if info["converged"] or info["reason"] != "iteration limit" or not np.all(np.isfinite(x)):
                break
            before = float(info["grad_norm"])
            x, more = self._newton(x, fixed, Fp, pressure_mpa, contact, friction, weight, atol=atol,
                                   linear_solver=linear_solver, start=start)
            info = _add_counts(more, info, g0)
            if np.all(np.isfinite(x)) and (info["converged"] or info["grad_norm"] < best[1]["grad_norm"]):
                best = (x, info)
            if not (float(info["grad_norm"]) < PROGRESS_PER_CONTINUATION * before):
                break  # no longer making progress: smaller increments instead
        best[1]["iterations"], best[1]["linear_iterations"] = info["iterations"], info["linear_iterations"]
        return best

    def _unload_new_folds(self, x: np.ndarray, info: dict, fixed: np.ndarray, Fp: np.ndarray, p_pa: float,
                          friction, weight) -> tuple[np.ndarray, dict]:
        """A triangle that turned over during the solve still carried the
        pressure, now pushing it away from the solid: where no layer of sheet
        holds it (self-contact off, or no layer above) it is pumped further every
        step and a spike grows (seen at a clamp corner and between a cat's legs). Such a triangle
        is inside a fold, where no air reaches it: the step is solved again with
        it unloaded, until the set of folds holds still (the load stays a
        potential within each solve)."""
        for _ in range(FOLD_REFINEMENTS):
            if not (info["converged"] and np.all(np.isfinite(x))):
                break
            loaded = np.ones(len(self.faces), bool) if weight is None else weight > 0
            turned = self._fold_faces(x, fixed) & loaded
            if not turned.any():
                break
            weight = (loaded & ~turned).astype(np.float64) * (1.0 if weight is None else weight)
            if self.run is not None:
                self.run.max_fold_faces = max(self.run.max_fold_faces, int((weight == 0).sum()))
            iterations, linear = info["iterations"], info["linear_iterations"]
            x, info = self._converged_solve(x, fixed, Fp, p_pa * PA_TO_MPA, True, friction, weight)
            info["iterations"] += iterations
            info["linear_iterations"] += linear
        return x, info

    def _record_unconverged(self, phase: str, z: float, p: float, info: dict, x: np.ndarray) -> None:
        """A sub-step kept although Newton did not reach its tolerance at the deepest split."""
        if self.run is None:
            return
        g0 = max(float(info["grad_norm_initial"]), 1e3 * self.newton_atol)
        v = int(info.get("worst_vertex", -1))
        where = [round(float(c), 2) for c in x[v]] if 0 <= v < len(x) else None
        self.run.unconverged.append({
            "step": int(self.step_index), "phase": phase, "clamp_z_mm": float(z), "pressure_pa": float(p),
            "residual_relative": float(info["grad_norm"]) / g0, "residual_n": float(info["grad_norm"]),
            "reason": str(info["reason"]), "worst_vertex_mm": where})

    def _safe_guess(self, x: np.ndarray, guess: np.ndarray, fixed: np.ndarray, dz: float) -> np.ndarray:
        """The loading predictor if the sheet reaches it from x without a layer
        crossing another, else the step start with the clamp moved by dz."""
        base = x.copy()
        base[self.boundary, 2] += dz
        out, k = safe_start(x, [guess, base], self.faces, fixed, self.self_contact.dhat_mm)
        self.run.self_contact.predictor_fallbacks += int(k > 0)
        return out

    def _safe_attachment(self, state: FormingState, hit: np.ndarray, b: np.ndarray):
        """The vertices of `hit` whose projection b onto the offset surface
        crosses no other layer, and their targets; the others attach later."""
        keep = safe_moves(state.x, hit, b, self.faces, self.boundary | state.attached, self.self_contact.dhat_mm)
        if self.run is not None:
            self.run.self_contact.attachments_deferred += int((~keep).sum())
        return hit[keep], b[keep]

    def _inflation_guess(self, x: np.ndarray, pressure_pa: float) -> np.ndarray:
        """A flat, unstressed membrane has no stiffness across its plane, so Newton
        cannot start from it; start from a bubble of Hencky's size instead
        (w0 ~ 0.6 a (p a / E h)^(1/3)), along -n as the pressure pushes."""
        xy = self.sheet.rest_xy
        a = 0.5 * self.sheet.size_mm
        q = pressure_pa * PA_TO_MPA * a / (self.material.youngs_mpa * self.material.thickness_mm)
        w0 = 0.6 * a * q ** (1.0 / 3.0)
        if self.sheet.shape == "circle":
            shape = np.clip(1.0 - (xy ** 2).sum(1) / a ** 2, 0.0, None)
        else:
            shape = np.clip((1.0 - (xy[:, 0] / a) ** 2) * (1.0 - (xy[:, 1] / a) ** 2), 0.0, None)
        out = x.copy()
        out[~self.boundary, 2] -= w0 * shape[~self.boundary]
        return out

    def _plastic(self, state: FormingState) -> None:
        if not self.material.plastic:
            return
        Fp_new, gamma, sv, sy, yielded = _core.sheet_plastic_update(
            np.ascontiguousarray(state.x), self.faces, np.ascontiguousarray(self.Dm_inv),
            np.ascontiguousarray(state.Fp), self.material.ks, self.material.poisson,
            self.material.yield_resultant(), self.material.hardening_resultant())
        yielded = np.asarray(yielded)
        state.Fp = np.asarray(Fp_new)
        self._yielded_now = int(yielded.sum())
        if self.run is not None:
            self.run.yielded_ever |= yielded
            if np.any(yielded):
                res = np.abs(np.asarray(sv)[yielded] - np.asarray(sy)[yielded]) / np.asarray(sy)[yielded]
                self.run.max_plastic_residual = max(self.run.max_plastic_residual, float(res.max()))

    def _log(self, phase, z, p, info, nsub, state, x_before, t, unconverged_before: int):
        # relative to the step's own starting residual; a step that starts in
        # equilibrium (g0 at round-off) is measured against the absolute floor
        g0 = max(info["grad_norm_initial"], 1e3 * self.newton_atol)
        self.run.steps.append(StepLog(
            phase=phase, clamp_z_mm=float(z), pressure_pa=float(p), newton_iterations=int(info["iterations"]),
            residual_n=float(info["grad_norm"]), residual_relative=float(info["grad_norm"] / g0),
            converged=bool(info["converged"]) and len(self.run.unconverged) == unconverged_before,
            substeps=int(nsub), attached=int(state.attached.sum()),
            yielded=int(getattr(self, "_yielded_now", 0)),
            max_move_mm=float(np.abs(state.x - x_before).max()), linear_iterations=int(info["linear_iterations"]),
            time_s=float(t)))

    # ---- the phases ---------------------------------------------------------
    def initial_state(self, z0: float) -> FormingState:
        n = len(self.sheet.rest_xy)
        x = np.zeros((n, 3))
        x[:, :2] = self.sheet.rest_xy
        x[:, 2] = z0
        Fp = np.tile(np.eye(2), (len(self.faces), 1, 1))
        return FormingState(x, Fp, np.zeros(n, bool), np.full(n, -1, np.int64))

    def _begin_self_contact(self, pressure_pa: float) -> None:
        """Self-contact is on where a mold can fold the sheet (it always can, at a
        concave foot); a free bubble cannot touch itself."""
        if not self.settings.self_contact or self.sdf is None:
            self.self_contact = None
            return
        m = self.material
        self.self_contact = self_contact_scale(self.sheet.rest_xy, self.faces, m.thickness_mm,
                                               pressure_pa * PA_TO_MPA, m.youngs_mpa, self.rest_vertex_area)
        self.run.self_contact = SelfContactStats(self.self_contact.dhat_mm, self.self_contact.kappa_n_mm)

    def form(self, z_start: float, z_end: float, load_step_mm: float, pressure_pa: float, pressure_steps: int,
             hold_steps: int, initial: FormingState | None = None,
             on_step: Callable[[str, FormingState], None] | None = None, air=None) -> FormingRun:
        """Loading from z_start to z_end, then the vacuum phase. `air`, an
        AirPocketForest, tracks pockets after every vacuum step (and, in its
        trapped-air mode, lowers the load over them); the caller finishes it.
        `initial` (e.g. a previous run's `loaded_state`, with z_start = z_end)
        re-runs only the vacuum phase."""
        import time

        state = initial if initial is not None else self.initial_state(z_start)
        if initial is None and self.sdf is not None:
            self.ceiling_z = max(z_start, float(state.x[:, 2].max()))
        self.run = FormingRun(state=state, yielded_ever=np.zeros(len(self.faces), bool))
        self._begin_self_contact(pressure_pa)
        n_load = max(1, int(math.ceil(abs(z_start - z_end) / load_step_mm))) if z_start != z_end else 0
        total = n_load + pressure_steps + hold_steps
        done = 0
        # loading phase
        t_phase = time.perf_counter()
        for k in range(n_load):
            if self.cancel():
                raise Cancelled("cancelled during the loading phase")
            za = z_start + (z_end - z_start) * k / n_load
            zb = z_start + (z_end - z_start) * (k + 1) / n_load
            t = time.perf_counter()
            before, n_unc = state.x, len(self.run.unconverged)
            state, info, nsub = self._step(state, "loading", za, zb, 0.0, 0.0)
            self._log("loading", zb, 0.0, info, nsub, state, before, time.perf_counter() - t, n_unc)
            self.divergence_guard(state, "loading", zb, 0.0)
            self.step_index += 1
            done += 1
            self.progress(done / total, f"loading: clamp at {zb:.1f} mm")
            if on_step:
                on_step("loading", state)
        self.run.timings["loading_phase"] = time.perf_counter() - t_phase
        self.run.loaded_state = state.copy()
        self.air = air
        # vacuum phase: contacts from loading stick now
        t_phase = time.perf_counter()
        if self.sdf is not None:
            self._attach(state, state.x.copy())
        p_prev = 0.0
        settled = 0
        for k in range(pressure_steps + hold_steps):
            if self.cancel():
                raise Cancelled("cancelled during the vacuum phase")
            p = pressure_pa * min(1.0, (k + 1) / pressure_steps)
            t = time.perf_counter()
            before, n_unc = state.x, len(self.run.unconverged)
            state, info, nsub = self._step(state, "vacuum", z_end, z_end, p_prev, p)
            self._log("vacuum" if k < pressure_steps else "hold", z_end, p, info, nsub, state, before,
                      time.perf_counter() - t, n_unc)
            self.divergence_guard(state, "vacuum", z_end, p)
            if air is not None:
                air.update(self.step_index, state.x, state.attached, state.attach_step, p,
                           self._fold_faces(state.x, self.boundary | state.attached))
            self.step_index += 1
            p_prev = p
            done += 1
            self.progress(done / total, f"vacuum: {p:.0f} Pa, {int(state.attached.sum())} vertices attached")
            if on_step:
                on_step("vacuum", state)
            free = ~(state.attached | self.boundary)
            if self.sdf is not None and not np.any(free):
                break  # the whole sheet is on the mold: later steps cannot change anything
            if k >= pressure_steps - 1:
                last = self.run.steps[-1]
                settled = settled + 1 if last.max_move_mm < self.settings.settle_tol_mm else 0
                # a yielded sheet held by its bending stiffness in a concave
                # corner keeps creeping by tiny amounts: once nothing attaches
                # for a while and nothing moves visibly, the shape is final
                recent = self.run.steps[-self.settings.settle_steps:]
                stalled = (len(recent) == self.settings.settle_steps and recent[0].attached == last.attached
                           and max(s.max_move_mm for s in recent) < self.settings.settle_creep_mm)
                if settled >= 2 or stalled:
                    break
        self.run.timings["vacuum_phase"] = time.perf_counter() - t_phase
        self.run.state = state
        self.air = None
        return self.run
