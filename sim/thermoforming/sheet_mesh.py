"""Rest mesh of the clamped plastic sheet (thesis §4.3.2).

The sheet is flat at rest, in the xy plane, centred at the origin. Its outline
is the clamp: a square of side `size_mm` or a circle of diameter `size_mm`.
Inside the outline Jonathan Shewchuk's Triangle (python package `triangle`)
builds a quality Delaunay mesh with switches `p q<min angle> a<max area>`;
the thesis uses min angle 30°, max area 2 mm².

Outline choices (why):
- square: only the four corners are given. Triangle splits the sides itself,
  and since a split point is `x1 + t (x2 - x1)` on an axis-aligned side, the
  constant coordinate stays exactly ±size/2, so every clamped vertex is exactly
  on the clamp.
- circle: a polygon with vertices exactly on the circle and chord length equal
  to the interior edge length implied by `max_area` (equilateral triangle of
  that area: L = sqrt(4 A / sqrt 3)). With that chord Triangle has no reason to
  split the boundary; if it ever did, the split points would lie on a chord,
  inside the circle, so we refine the polygon and retry, and as a last resort
  forbid boundary Steiner points (switch `Y`). The meshed area is the polygon's,
  which is below pi R^2 by a relative ~ (2 pi^2 / 3) / n_boundary^2
  (about 2.5e-4 for 110 mm at 2 mm^2).

Units: mm throughout.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import triangle

from fabsim.sim.errors import InputError
from fabsim.sim.options import plain_decimal

SHAPES = ("square", "circle")

# Triangle guarantees termination only for min angles up to about 33.8° (its
# documentation); above that it may run forever, so we refuse.
MAX_MIN_ANGLE_DEG = 34.0


@dataclass
class SheetMesh:
    """The sheet at rest.

    rest_xy:  (n, 2) float64, vertex positions in mm, sheet centred at the origin.
    faces:    (m, 3) int32, vertex indices, counter-clockwise seen from +z.
    boundary: (n,) bool, True for vertices on the clamp outline (held fixed).
    shape:    'square' or 'circle'.
    size_mm:  square side or circle diameter, mm.
    """

    rest_xy: np.ndarray
    faces: np.ndarray
    boundary: np.ndarray
    shape: str
    size_mm: float


def target_edge_length(max_area_mm2: float) -> float:
    """Edge length (mm) of the equilateral triangle of area `max_area_mm2` (mm²)."""
    return math.sqrt(4.0 * max_area_mm2 / math.sqrt(3.0))


def _validate(shape: str, size_mm: float, max_area_mm2: float, min_angle_deg: float) -> None:
    if shape not in SHAPES:
        raise InputError(None, f"sheet shape must be one of {', '.join(SHAPES)}, got {shape!r}")
    for name, value in (("sheet size", size_mm), ("max triangle area", max_area_mm2),
                        ("min angle", min_angle_deg)):
        if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value):
            raise InputError(None, f"{name} must be a finite number, got {value!r}")
    if size_mm <= 0:
        raise InputError(None, f"sheet size must be > 0 mm, got {size_mm}")
    if max_area_mm2 <= 0:
        raise InputError(None, f"max triangle area must be > 0 mm², got {max_area_mm2}")
    if not 0 < min_angle_deg <= MAX_MIN_ANGLE_DEG:
        raise InputError(None, f"min angle must be in (0, {MAX_MIN_ANGLE_DEG:g}] degrees, "
                               f"got {min_angle_deg} (Triangle may not terminate above)")


def _ring(points: np.ndarray) -> dict:
    n = len(points)
    idx = np.arange(n, dtype=np.int32)
    return dict(vertices=points, segments=np.column_stack([idx, (idx + 1) % n]))


def _triangulate(pslg: dict, min_angle_deg: float, max_area_mm2: float, extra: str = "") -> dict:
    # Triangle reads a switch's number as digits and '.' only (no exponent)
    return triangle.triangulate(pslg, f"pq{plain_decimal(min_angle_deg)}a{plain_decimal(max_area_mm2)}{extra}")


def mesh_sheet(shape: str = "square", size_mm: float = 110.0, max_area_mm2: float = 2.0,
               min_angle_deg: float = 30.0) -> SheetMesh:
    """Quality triangle mesh of the flat sheet inside the clamp outline.

    shape:         'square' (side size_mm) or 'circle' (diameter size_mm), centred at 0.
    size_mm:       > 0, mm.
    max_area_mm2:  > 0, largest triangle area, mm².
    min_angle_deg: in (0, 34], smallest triangle angle Triangle must reach, degrees.
    Returns a SheetMesh; raises InputError(None, ...) on bad arguments.
    """
    _validate(shape, size_mm, max_area_mm2, min_angle_deg)
    size_mm = float(size_mm)
    half = 0.5 * size_mm

    if shape == "square":
        corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
        out = _triangulate(_ring(corners), min_angle_deg, max_area_mm2)
    else:
        n = max(8, math.ceil(math.pi * size_mm / target_edge_length(max_area_mm2)))
        for attempt in range(4):
            theta = 2.0 * math.pi * np.arange(n) / n
            ring = half * np.column_stack([np.cos(theta), np.sin(theta)])
            # No boundary split allowed on the last attempt: quality may suffer
            # there, but clamped vertices stay on the circle (mesh_quality shows it).
            out = _triangulate(_ring(ring), min_angle_deg, max_area_mm2,
                               "Y" if attempt == 3 else "")
            # Triangle appends new vertices after the input ones.
            on_boundary = out["vertex_markers"].ravel() != 0
            if not on_boundary[n:].any():
                break
            n *= 2

    xy = np.ascontiguousarray(out["vertices"], dtype=np.float64)
    faces = np.ascontiguousarray(out["triangles"], dtype=np.int32)
    # Triangle emits CCW triangles; enforce it anyway since the pressure force
    # direction (normal orientation) depends on it.
    e1 = xy[faces[:, 1]] - xy[faces[:, 0]]
    e2 = xy[faces[:, 2]] - xy[faces[:, 0]]
    cw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    faces[cw] = faces[cw][:, [0, 2, 1]]
    boundary = out["vertex_markers"].ravel() != 0
    return SheetMesh(rest_xy=xy, faces=faces, boundary=boundary, shape=shape, size_mm=size_mm)


def triangle_angles_deg(xy: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) interior angles in degrees of triangles `faces` (m,3) over points `xy` (n,2)."""
    p = xy[faces]
    angles = np.empty(faces.shape, dtype=np.float64)
    for i in range(3):
        a = p[:, (i + 1) % 3] - p[:, i]
        b = p[:, (i + 2) % 3] - p[:, i]
        # atan2 of cross and dot is accurate for small and near-180° angles alike.
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        angles[:, i] = np.degrees(np.arctan2(np.abs(cross), (a * b).sum(axis=1)))
    return angles


def triangle_areas_mm2(xy: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) signed areas in mm² (positive for counter-clockwise triangles)."""
    e1 = xy[faces[:, 1]] - xy[faces[:, 0]]
    e2 = xy[faces[:, 2]] - xy[faces[:, 0]]
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def mesh_quality(sheet: SheetMesh) -> dict:
    """Sizes and quality for the run report: min_angle_deg, max_area_mm2, n_vertices, n_faces."""
    return dict(
        min_angle_deg=float(triangle_angles_deg(sheet.rest_xy, sheet.faces).min()),
        max_area_mm2=float(triangle_areas_mm2(sheet.rest_xy, sheet.faces).max()),
        n_vertices=int(len(sheet.rest_xy)),
        n_faces=int(len(sheet.faces)),
    )
