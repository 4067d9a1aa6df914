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

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from fabsim import _core

from fabsim.sim.thermoforming.sheet_forming import triangle_areas

# two layers closer than this many sheet thicknesses touch (a web)
WEB_GAP_OVER_H0 = 1.5
# the rest-sheet distance beyond which a close point is another part of the sheet, in gaps
REST_SEPARATION_OVER_GAP = 2.0
# the report lists this many of the largest webs
LISTED_WEBS = 5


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
    face_region    (m,) int, the web each triangle belongs to (-1: none); a web's
                   triangles are joined through shared vertices and across to the other layer
    regions        the webs, largest first: dicts of area_mm2, triangles, height_max_mm, highest_at_mm
    """

    face_gap: np.ndarray
    face_web: np.ndarray
    face_height: np.ndarray
    area_mm2: float
    height_max_mm: float
    highest_at_mm: np.ndarray | None
    on_mold_area_mm2: float = 0.0
    face_region: np.ndarray | None = None
    regions: list = field(default_factory=list)


def web_map(x: np.ndarray, rest_xy: np.ndarray, faces: np.ndarray, attached: np.ndarray, thickness_mm: float,
            bed_z: float = 0.0) -> WebMap:
    """The webs of a formed sheet: x (n,3) mm formed, rest_xy (n,2) mm the flat
    sheet, faces (m,3), attached (n,) bool per vertex, thickness_mm h0."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    rest = np.ascontiguousarray(np.c_[rest_xy, np.zeros(len(rest_xy))], dtype=np.float64)
    radius = WEB_GAP_OVER_H0 * float(thickness_mm)
    formed = _core.MeshBVH(x, f)
    gap, partner = (np.asarray(a) for a in _core.sheet_web_gaps(formed, rest, radius,
                                                                 REST_SEPARATION_OVER_GAP * radius))
    on_mold = np.asarray(attached, bool)[f].all(axis=1)
    web = np.isfinite(gap) & ~on_mold
    height = x[f].mean(axis=1)[:, 2] - bed_z
    area = triangle_areas(x, f)
    top = int(np.argmax(np.where(web, height, -np.inf))) if web.any() else -1
    region = web_regions(f, web, partner, len(x))
    centroid = x[f].mean(axis=1)
    return WebMap(face_gap=gap, face_web=web, face_height=height, area_mm2=float(area[web].sum()),
                  height_max_mm=float(height[top]) if top >= 0 else 0.0,
                  highest_at_mm=centroid[top] if top >= 0 else None,
                  on_mold_area_mm2=float(area[np.isfinite(gap) & on_mold].sum()),
                  face_region=region, regions=region_figures(region, area, height, centroid))


def web_regions(faces: np.ndarray, face_web: np.ndarray, partner: np.ndarray, n_vertices: int) -> np.ndarray:
    """(m,) int: each web triangle's web (0, 1, …), -1 off the webs. Web triangles
    sharing a vertex are one web, and so are a triangle and its partner on the
    other layer when both are web (partner (m,) int: the face its gap was
    measured to, -1 none)."""
    m = len(faces)
    w = np.flatnonzero(face_web)
    region = np.full(m, -1, np.int64)
    if w.size == 0:
        return region
    # graph nodes: faces 0..m-1, then vertices m..m+n-1
    rows = [np.repeat(w, 3)]
    cols = [m + faces[w].reshape(-1)]
    p = partner[w]
    both = (p >= 0) & face_web[np.maximum(p, 0)]
    rows.append(w[both])
    cols.append(p[both])
    r, c = np.concatenate(rows), np.concatenate(cols)
    g = coo_matrix((np.ones(len(r)), (r, c)), shape=(m + n_vertices, m + n_vertices))
    _, labels = connected_components(g, directed=False)
    _, region[w] = np.unique(labels[w], return_inverse=True)
    return region


def region_figures(region: np.ndarray, area: np.ndarray, height: np.ndarray, centroid: np.ndarray) -> list:
    """The LISTED_WEBS largest webs of `region` (web_regions), largest first:
    area_mm2, triangles, height_max_mm and highest_at_mm (x, y, z) of each."""
    k = int(region.max()) + 1 if region.size else 0
    if k == 0:
        return []
    on = region >= 0
    sums = np.bincount(region[on], weights=area[on], minlength=k)
    counts = np.bincount(region[on], minlength=k)
    out = []
    for r in np.argsort(-sums, kind="stable")[:LISTED_WEBS]:
        idx = np.flatnonzero(region == r)
        top = idx[np.argmax(height[idx])]
        out.append({"area_mm2": float(sums[r]), "triangles": int(counts[r]), "height_max_mm": float(height[top]),
                    "highest_at_mm": [float(c) for c in centroid[top]]})
    return out
