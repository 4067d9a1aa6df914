"""The floating film's 2D domain and its Stokes velocity (thesis §3.3.2, §3.3.5.1).

Ω = the film inside its taped frame Γv minus the object's cross-section, whose
boundary is the contact line Γs. Each step Ω is re-triangulated with Triangle
(Γs edges as given, 1 mm in the thesis; minimum angle 30°; maximum area
1 cm²) and each velocity component solves Laplace's equation (eq 3.2) with
u = 0 on Γv and eq 3.1 on Γs (P1 FEM in the core, `laplace_p1_dirichlet`).

Units: mm, mm/s; the film frame's origin is the film centre, z = 0 the water.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fabsim import _core

from fabsim.sim.errors import SolverError
from fabsim.sim.options import plain_decimal

MARK_FRAME = 1   # Triangle segment/vertex marker of Γv
MARK_LOOP0 = 2   # marker of the first Γs loop; loop i has MARK_LOOP0 + i


@dataclass
class FilmFrame:
    """The taped film outline Γv: a centred rectangle W x H mm or a circle of radius R mm."""

    kind: str = "rect"             # 'rect' | 'circle'
    width_mm: float = 210.0
    height_mm: float = 297.0
    radius_mm: float = 0.0

    def outline(self, spacing_mm: float = 10.0) -> np.ndarray:
        """(k,2) counter-clockwise polygon of Γv with edges <= spacing_mm."""
        if self.kind == "circle":
            n = max(16, int(np.ceil(2 * np.pi * self.radius_mm / spacing_mm)))
            a = 2 * np.pi * np.arange(n) / n
            return self.radius_mm * np.stack([np.cos(a), np.sin(a)], axis=1)
        hw, hh = 0.5 * self.width_mm, 0.5 * self.height_mm
        nx = max(1, int(np.ceil(self.width_mm / spacing_mm)))
        ny = max(1, int(np.ceil(self.height_mm / spacing_mm)))
        bottom = np.stack([np.linspace(-hw, hw, nx + 1)[:-1], np.full(nx, -hh)], axis=1)
        right = np.stack([np.full(ny, hw), np.linspace(-hh, hh, ny + 1)[:-1]], axis=1)
        top = np.stack([np.linspace(hw, -hw, nx + 1)[:-1], np.full(nx, hh)], axis=1)
        left = np.stack([np.full(ny, -hw), np.linspace(hh, -hh, ny + 1)[:-1]], axis=1)
        return np.concatenate([bottom, right, top, left])

    def contains(self, xy: np.ndarray, margin_mm: float = 0.0) -> np.ndarray:
        """(k,) bool: points at least margin_mm inside Γv."""
        xy = np.asarray(xy, dtype=np.float64)
        if self.kind == "circle":
            return np.hypot(xy[:, 0], xy[:, 1]) <= self.radius_mm - margin_mm
        return ((np.abs(xy[:, 0]) <= 0.5 * self.width_mm - margin_mm)
                & (np.abs(xy[:, 1]) <= 0.5 * self.height_mm - margin_mm))

    @property
    def area_mm2(self) -> float:
        return float(np.pi * self.radius_mm ** 2 if self.kind == "circle" else self.width_mm * self.height_mm)

    def describe(self) -> str:
        return (f"circle of radius {self.radius_mm:g} mm" if self.kind == "circle"
                else f"rectangle {self.width_mm:g} x {self.height_mm:g} mm")


@dataclass
class FilmMesh:
    """One step's triangulation of Ω.

    V2 (n,2) mm, F (m,3) int32 counter-clockwise; marker (n,) int: 0 interior,
    MARK_FRAME on Γv, MARK_LOOP0 + i on loop i of Γs.
    """

    V2: np.ndarray
    F: np.ndarray
    marker: np.ndarray


def inside_even_odd(points: np.ndarray, loops: list[np.ndarray]) -> np.ndarray:
    """(k,) bool: inside an odd number of the closed polygons (ray casting)."""
    inside = np.zeros(len(points), dtype=bool)
    for poly in loops:
        p0, p1 = poly, np.roll(poly, -1, axis=0)
        y0, y1 = p0[None, :, 1], p1[None, :, 1]
        py = points[:, None, 1]
        straddle = (y0 > py) != (y1 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = p0[None, :, 0] + (py - y0) * (p1[None, :, 0] - p0[None, :, 0]) / (y1 - y0)
        inside ^= (np.count_nonzero(straddle & (xc > points[:, None, 0]), axis=1) % 2) == 1
    return inside


def mesh_film_domain(frame_outline: np.ndarray, loops: list[np.ndarray], max_area_mm2: float = 100.0,
                     min_angle_deg: float = 30.0, points: np.ndarray | None = None) -> FilmMesh:
    """Triangulate Ω = inside `frame_outline` minus the polygons `loops` (Γs).

    frame_outline (k,2) closed polygon; loops: list of (k_i,2) closed polygons
    (even-odd: a loop inside a loop bounds film again, e.g. inside a cup's rim).
    Quality flags 'q{min_angle}a{max_area}' as §3.3.5.1. Triangle may add
    points on segments; they inherit the segment's marker.
    points (p,2), optional: interior vertices to keep (the previous step's film
    vertices, §3.3.5.1); they come right after the boundary vertices in the
    output, in order, marker 0. The caller keeps them inside Ω.
    """
    import triangle

    pieces = [frame_outline] + list(loops)
    verts = np.concatenate(pieces)
    segs, marks = [], []
    off = 0
    for i, p in enumerate(pieces):
        k = len(p)
        idx = off + np.arange(k)
        segs.append(np.stack([idx, np.roll(idx, -1)], axis=1))
        marks.append(np.full(k, MARK_FRAME if i == 0 else MARK_LOOP0 + i - 1))
        off += k
    segs = np.concatenate(segs).astype(np.int32)
    vmark = np.concatenate(marks).astype(np.int32)
    smark = vmark.copy()  # segment i starts at vertex i
    n_seg_v = len(verts)
    if points is not None and len(points):
        verts = np.concatenate([verts, np.asarray(points, dtype=np.float64).reshape(-1, 2)])
        vmark = np.r_[vmark, np.zeros(len(points), dtype=np.int32)]
    pslg = {"vertices": verts, "segments": segs, "segment_markers": smark[:, None].copy(),
            "vertex_markers": vmark[:, None].copy()}
    if loops:
        # hole seeds: centroids of the plain constrained triangulation's
        # triangles that lie inside the cross-section
        cdt = triangle.triangulate({"vertices": verts[:n_seg_v], "segments": segs}, "pQ")
        tv = np.asarray(cdt["vertices"])
        cen = tv[np.asarray(cdt["triangles"])].mean(axis=1)
        solid = inside_even_odd(cen, list(loops))
        if np.any(solid):
            pslg["holes"] = cen[solid]
    try:
        # (Triangle reads a switch's number as digits and '.' only: no exponent)
        out = triangle.triangulate(pslg, f"pq{plain_decimal(min_angle_deg)}a{plain_decimal(max_area_mm2)}Q")
    except Exception as exc:  # Triangle reports bad PSLGs (crossing loops) this way
        raise SolverError(f"film triangulation failed ({exc}): the contact line crosses itself or the frame")
    V2 = np.ascontiguousarray(out["vertices"], dtype=np.float64)
    F = np.ascontiguousarray(out["triangles"], dtype=np.int32)
    marker = np.asarray(out.get("vertex_markers", np.zeros((len(V2), 1)))).reshape(-1).astype(np.int64)
    if len(F) == 0:
        raise SolverError("film triangulation produced no triangles (is the object larger than the film?)")
    return FilmMesh(V2=V2, F=F, marker=marker)


def boundary_values(mesh: FilmMesh, n_frame: int, loops: list[np.ndarray],
                    loop_velocity: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Dirichlet data of eq 3.1 on the mesh's boundary vertices.

    Input vertices keep their order in Triangle's output (frame first, then the
    loops); vertices Triangle added on a Γs segment get the velocity
    interpolated linearly along that segment; Γv is 0.
    Returns (idx (b,) int32, values (b,2) mm/s).
    """
    idx = [np.flatnonzero(mesh.marker == MARK_FRAME)]
    vals = [np.zeros((len(idx[0]), 2))]
    off = n_frame
    for i, (poly, vel) in enumerate(zip(loops, loop_velocity)):
        k = len(poly)
        mine = np.flatnonzero(mesh.marker == MARK_LOOP0 + i)
        val = np.empty((len(mine), 2))
        orig = (mine >= off) & (mine < off + k)
        val[orig] = vel[mine[orig] - off]
        extra = mine[~orig]
        if len(extra):
            # project onto the loop's segments, take the nearest
            p = mesh.V2[extra]
            a, b = poly, np.roll(poly, -1, axis=0)
            ab = b - a
            t = np.einsum("kij,ij->ki", p[:, None, :] - a[None], ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
            t = np.clip(t, 0.0, 1.0)
            q = a[None] + t[..., None] * ab[None]
            j = np.argmin(np.einsum("kij,kij->ki", q - p[:, None], q - p[:, None]), axis=1)
            tj = t[np.arange(len(extra)), j][:, None]
            val[~orig] = (1 - tj) * vel[j] + tj * np.roll(vel, -1, axis=0)[j]
        idx.append(mine)
        vals.append(val)
        off += k
    return np.concatenate(idx).astype(np.int32), np.concatenate(vals)


def stokes_velocity(mesh: FilmMesh, fixed: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, float]:
    """Eq 3.2 per component on the mesh. Returns (U (n,2) mm/s, relative residual)."""
    U, residual, _ = _core.laplace_p1_dirichlet(mesh.V2, mesh.F, fixed, values)
    U = np.asarray(U)
    if not np.all(np.isfinite(U)):
        raise SolverError("the Stokes film solve produced non-finite velocities")
    return U, float(residual)
