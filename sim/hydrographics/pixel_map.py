"""The pixel map φ: film pixel -> point on the object (thesis §3.3.6).

Two ways, the same answer where the film lands in one piece:

* ``particles``: one particle per printer pixel moved through every time step
  (the thesis' method; A4 at 300 dpi is 8.7 million particles).
* ``lattice`` (default): a Lagrangian lattice of film particles (spacing
  ``track_spacing_mm``, 0.5 mm) is moved through the simulation and the flow of
  every step is recorded; afterwards each pixel takes the barycentric blend of
  the landing points of the lattice triangle around it, projected onto the
  surface (core `film_lattice_to_pixels`). Where that triangle is torn (its
  corners landed more than ``max_edge_mm`` apart: a seam, very strong stretch)
  or only partly landed (the edge of the film that reached the object), the
  pixel gets its own particle, replayed through the recorded flow — i.e. the
  thesis' method exactly where interpolation could be wrong.

Frames: film xy in mm (film centre at 0,0); pixel (r, c) in core order (row 0
at the smallest y) has its centre at origin + ((c+0.5)·px, (r+0.5)·px).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fabsim import _core

# status of a film particle / pixel (shared with core film_particles and film_pixel_map)
FLOATING, LANDED, LEFT, LOST, NEEDS_PARTICLE = 0, 1, 2, 3, 4


@dataclass
class PixelGrid:
    """The printer's pixel grid over the film: rows x cols pixels of px mm."""

    rows: int
    cols: int
    px: float
    origin: tuple  # film xy of pixel (0,0)'s lower-left corner [mm]

    def centres(self, r: np.ndarray | None = None) -> np.ndarray:
        """(rows*cols, 2) pixel centres, core order (or those of the flat indices r)."""
        if r is None:
            r = np.arange(self.rows * self.cols)
        r = np.asarray(r)
        return np.stack([self.origin[0] + (r % self.cols + 0.5) * self.px,
                         self.origin[1] + (r // self.cols + 0.5) * self.px], axis=1)


@dataclass
class Lattice:
    """Tracked film particles on a regular grid spanning the pixel centres.

    node (j, i) starts at (x0 + i·sx, y0 + j·sy) mm; ny x nx nodes.
    """

    x0: float
    y0: float
    sx: float
    sy: float
    nx: int
    ny: int

    @staticmethod
    def over(grid: PixelGrid, spacing_mm: float) -> "Lattice":
        # from the first to the last pixel centre: every pixel centre lies in a cell
        x0 = grid.origin[0] + 0.5 * grid.px
        y0 = grid.origin[1] + 0.5 * grid.px
        wx = (grid.cols - 1) * grid.px
        wy = (grid.rows - 1) * grid.px
        nx = max(2, int(np.ceil(wx / spacing_mm - 1e-9)) + 1)
        ny = max(2, int(np.ceil(wy / spacing_mm - 1e-9)) + 1)
        return Lattice(x0, y0, wx / (nx - 1) if wx > 0 else 1.0, wy / (ny - 1) if wy > 0 else 1.0, nx, ny)

    def points(self) -> np.ndarray:
        """(ny*nx, 2) start positions, row-major (j, i)."""
        xs = self.x0 + np.arange(self.nx) * self.sx
        ys = self.y0 + np.arange(self.ny) * self.sy
        return np.stack([np.tile(xs, self.ny), np.repeat(ys, self.nx)], axis=1)


def _grid_triangles(pt: np.ndarray, landed: np.ndarray, sx: float, sy: float, max_edge_mm: float):
    """The lower-left triangle (node, right, up) of every grid cell: (ok (ny-1,nx-1)
    where all three landed and no 3D edge exceeds max_edge_mm, and the affine map's
    columns dx = (p_right - p)/sx, dy = (p_up - p)/sy), or None on a grid too small."""
    ny, nx = landed.shape
    if ny < 2 or nx < 2:
        return None
    ok = landed[:-1, :-1] & landed[:-1, 1:] & landed[1:, :-1]
    p0, pr, pu = pt[:-1, :-1], pt[:-1, 1:], pt[1:, :-1]
    with np.errstate(invalid="ignore"):
        e = np.maximum.reduce([np.linalg.norm(pr - p0, axis=2), np.linalg.norm(pu - p0, axis=2),
                               np.linalg.norm(pu - pr, axis=2)])
        ok &= e <= max_edge_mm
    return ok, (pr - p0) / sx, (pu - p0) / sy


def stretch_on_grid(pt: np.ndarray, landed: np.ndarray, sx: float, sy: float, max_edge_mm: float) -> np.ndarray:
    """Largest singular value σ1 of the film->surface Jacobian (eq 3.6) on a grid.

    pt (ny,nx,3) landing points [mm], landed (ny,nx) bool. For each node whose
    right and upper neighbours landed too, the triangle (node, right, up) gives
    the affine map's 3x2 Jacobian [(p_right - p)/sx, (p_up - p)/sy]; triangles
    with a 3D edge longer than max_edge_mm are torn (a seam, not stretch) and
    left out. Returns (ny,nx) float64, NaN where undefined.
    """
    out = np.full(landed.shape, np.nan)
    tri = _grid_triangles(pt, landed, sx, sy, max_edge_mm)
    if tri is None:
        return out
    ok, dx, dy = tri
    a = np.einsum("ijk,ijk->ij", dx, dx)
    b = np.einsum("ijk,ijk->ij", dx, dy)
    c = np.einsum("ijk,ijk->ij", dy, dy)
    root = np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b * b, 0.0))
    s1 = np.sqrt(np.maximum(0.5 * (a + c) + root, 0.0))
    sub = out[:-1, :-1]
    sub[ok] = s1[ok]
    return out


def area_ratio_on_grid(pt: np.ndarray, landed: np.ndarray, sx: float, sy: float, max_edge_mm: float) -> np.ndarray:
    """Area ratio A'/A = σ1·σ2 of the same triangles as `stretch_on_grid` (ink
    spreads over A'/A times its printed area: the colour fades by that factor)."""
    out = np.full(landed.shape, np.nan)
    tri = _grid_triangles(pt, landed, sx, sy, max_edge_mm)
    if tri is None:
        return out
    ok, dx, dy = tri
    cr = np.cross(dx, dy)
    out[:-1, :-1][ok] = np.linalg.norm(cr, axis=2)[ok]
    return out


def lattice_to_pixels(bvh, lattice: Lattice, node_status: np.ndarray, node_point: np.ndarray,
                      node_face: np.ndarray, node_bary: np.ndarray, grid: PixelGrid, max_edge_mm: float):
    """Core `film_lattice_to_pixels` on (ny*nx,) node arrays. Returns flat pixel
    arrays (status (k,) uint8, point (k,3), face (k,) int32, bary (k,3))."""
    ny, nx = lattice.ny, lattice.nx
    st, pt, fc, bc = _core.film_lattice_to_pixels(
        bvh, node_status.reshape(ny, nx).astype(np.int32), np.nan_to_num(node_point, nan=0.0).reshape(ny, nx, 3),
        node_face.reshape(ny, nx).astype(np.int32), node_bary.reshape(ny, nx, 3),
        lattice.x0, lattice.y0, lattice.sx, lattice.sy, grid.origin[0], grid.origin[1], grid.px,
        grid.rows, grid.cols, float(max_edge_mm))
    k = grid.rows * grid.cols
    return (np.asarray(st).reshape(k), np.asarray(pt).reshape(k, 3), np.asarray(fc).reshape(k),
            np.asarray(bc).reshape(k, 3))
