"""The web map of a formed sheet: where it touches itself (a fold between
legs, under a belly, around a thin part) and how high the web stands.

A triangle is in a web when its centroid lies within WEB_GAP_OVER_H0 h0 of
another part of the formed sheet (core/sheet/sheet_webs.h: a triangle sharing
no vertex with it that lies more than twice that far away on the flat rest
sheet, so a crease's own neighbours do not count) and it is not attached to the
mold. Two layers passing through each other (no self-contact) are such a pair
too. Both layers of a web count in its area.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fabsim import _core

from fabsim.sim.thermoforming.sheet_forming import triangle_areas

# two layers closer than this many sheet thicknesses touch (a web)
WEB_GAP_OVER_H0 = 1.5
# the rest-sheet distance beyond which a close point is another part of the sheet, in gaps
REST_SEPARATION_OVER_GAP = 2.0


@dataclass
class WebMap:
    """face_gap       (m,) mm, distance from each triangle's centroid to another part of the sheet (inf: none near)
    face_web       (m,) bool, triangles in a web (close to another part and not attached)
    face_height    (m,) mm, centroid height above the bed (all triangles)
    area_mm2       formed area of the web triangles (both layers)
    height_max_mm  the highest web centroid above the bed (0 without a web)
    highest_at_mm  (3,) where that centroid is, or None without a web
    on_mold_area_mm2  formed area of the attached triangles close to another part: layers
                   squeezed together on the mold (into a gap narrower than the sheet, or
                   through each other without self-contact)
    """

    face_gap: np.ndarray
    face_web: np.ndarray
    face_height: np.ndarray
    area_mm2: float
    height_max_mm: float
    highest_at_mm: np.ndarray | None
    on_mold_area_mm2: float = 0.0


def web_map(x: np.ndarray, rest_xy: np.ndarray, faces: np.ndarray, attached: np.ndarray, thickness_mm: float,
            bed_z: float = 0.0) -> WebMap:
    """The webs of a formed sheet: x (n,3) mm formed, rest_xy (n,2) mm the flat
    sheet, faces (m,3), attached (n,) bool per vertex, thickness_mm h0."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    rest = np.ascontiguousarray(np.c_[rest_xy, np.zeros(len(rest_xy))], dtype=np.float64)
    radius = WEB_GAP_OVER_H0 * float(thickness_mm)
    formed = _core.MeshBVH(x, f)
    gap = np.asarray(_core.sheet_web_gaps(formed, rest, radius, REST_SEPARATION_OVER_GAP * radius)[0])
    on_mold = np.asarray(attached, bool)[f].all(axis=1)
    web = np.isfinite(gap) & ~on_mold
    height = x[f].mean(axis=1)[:, 2] - bed_z
    area = triangle_areas(x, f)
    top = int(np.argmax(np.where(web, height, -np.inf))) if web.any() else -1
    return WebMap(face_gap=gap, face_web=web, face_height=height, area_mm2=float(area[web].sum()),
                  height_max_mm=float(height[top]) if top >= 0 else 0.0,
                  highest_at_mm=x[f[top]].mean(axis=0) if top >= 0 else None,
                  on_mold_area_mm2=float(area[np.isfinite(gap) & on_mold].sum()))
