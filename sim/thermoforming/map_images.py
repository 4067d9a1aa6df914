"""The images of the undercut map and the web map (undercut.png, web.png),
drawn with sim/preview.py in panels: one from above as preview.png, and
views where the map's faces can be seen.

undercut.png  the mold, red where a sheet from above cannot reach it (blended
              by the face's undercut fraction), light grey elsewhere; right
              panel from below the bed, drawing only faces seen from their
              outside, so the mold's underside shows and its top is culled.
web.png       the formed sheet over the mold, web triangles yellow (low) to
              red (high above the bed), attached sheet blue-grey, free sheet
              light; three panels: from above, a low side view (webs hang
              under bellies and between legs) and from below without the sheet
              lying on the bed.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fabsim.sim import preview

MOLD_GREY = np.array([210, 210, 210])
UNDERCUT_RED = np.array([225, 45, 35])
SHEET_FREE = np.array([235, 235, 225])
SHEET_ATTACHED = np.array([150, 170, 200])
WEB_LOW, WEB_HIGH = np.array([250, 210, 40]), np.array([210, 20, 20])
ABOVE = (preview.CAMERA_TILT_DEG, preview.CAMERA_AZIMUTH_DEG)
FROM_BELOW = (125.0, preview.CAMERA_AZIMUTH_DEG + 180.0)
LOW_SIDE = (78.0, preview.CAMERA_AZIMUTH_DEG + 90.0)
# sheet triangles lower than this above the bed lie on it [mm]
SHEET_ON_BED_MM = 1.5


def undercut_colours(face_undercut: np.ndarray) -> np.ndarray:
    """(m,3) uint8: grey blended to red by each face's undercut fraction in [0,1]."""
    u = np.clip(np.asarray(face_undercut, float), 0.0, 1.0)[:, None]
    return np.round((1 - u) * MOLD_GREY + u * UNDERCUT_RED).astype(np.uint8)


def web_colours(face_web: np.ndarray, face_height: np.ndarray, face_attached: np.ndarray) -> np.ndarray:
    """(m,3) uint8: web triangles yellow to red over [0, highest web] above the
    bed, attached ones blue-grey, the rest light."""
    web = np.asarray(face_web, bool)
    col = np.where(np.asarray(face_attached, bool)[:, None], SHEET_ATTACHED, SHEET_FREE).astype(float)
    if web.any():
        h = np.asarray(face_height, float)
        t = np.clip(h / max(float(h[web].max()), 1e-9), 0.0, 1.0)[:, None]
        col = np.where(web[:, None], (1 - t) * WEB_LOW + t * WEB_HIGH, col)
    return np.round(col).astype(np.uint8)


def render_undercut_png(path: str | Path, vertices: np.ndarray, faces: np.ndarray, umap) -> None:
    """undercut.png of the placed mold (vertices (n,3) mm, faces (m,3)) and its
    UndercutMap; the faces on the bed are left out (they would hide the view from below)."""
    keep = np.asarray(umap.face_above_bed) > 0
    f = np.asarray(faces)[keep]
    col = undercut_colours(np.asarray(umap.face_undercut)[keep])
    caption = f"undercut {umap.area_mm2:.0f} mm^2 = {100 * umap.fraction:.1f} % of the surface above the bed"
    above = [preview.face_coloured_actor(vertices, f, col)]
    below = [preview.face_coloured_actor(vertices, f, col, cull_back=True)]
    preview.render_views(path, [(above, ABOVE, caption), (below, FROM_BELOW, "seen from below the bed")], vertices)


def render_web_png(path: str | Path, mold_vertices, mold_faces, x: np.ndarray, faces: np.ndarray, attached,
                   wmap) -> None:
    """web.png: the formed sheet x (n,3) mm, faces (m,3), attached (n,) bool, its
    WebMap, over the mold (mold_vertices None: no mold)."""
    f = np.asarray(faces)
    x = np.asarray(x, dtype=np.float64)
    on_mold = np.asarray(attached, bool)[f].all(axis=1)
    n = preview.vertex_normals(x, f)
    if n[:, 2].sum() < 0:  # lift towards the viewer, whatever the sheet's winding
        n = -n
    lifted = x + preview.SHEET_LIFT_MM * n
    col = web_colours(wmap.face_web, wmap.face_height, on_mold)
    sheet = [preview.face_coloured_actor(lifted, f, col)]
    # from below, the sheet lying on the bed would hide everything: only what stands above it
    up = np.asarray(wmap.face_height) > SHEET_ON_BED_MM
    sheet_up = [preview.face_coloured_actor(lifted, f[up], col[up])] if up.any() else []
    mold = []
    # framed on the mold and the webs: the flat rest of the sheet, or a stray vertex of
    # a failed step, would shrink what matters to a few pixels
    pts = [x[f[np.asarray(wmap.face_web, bool)]].reshape(-1, 3)]
    if mold_vertices is not None:
        mold = [preview.face_coloured_actor(mold_vertices, mold_faces, np.tile(MOLD_GREY, (len(mold_faces), 1)))]
        pts.append(np.asarray(mold_vertices))
    else:
        pts.append(x)
    if wmap.highest_at_mm is not None:
        at = ", ".join(f"{c:.0f}" for c in wmap.highest_at_mm)
        caption = f"web {wmap.area_mm2:.0f} mm^2, up to {wmap.height_max_mm:.1f} mm above the bed at ({at}) mm"
    else:
        caption = "no web: the sheet touches itself nowhere"
    panels = [(sheet + mold, ABOVE, caption), (sheet + mold, LOW_SIDE, "low side view"),
              (sheet_up + mold, FROM_BELOW, "from below (the sheet on the bed left out)")]
    preview.render_views(path, panels, np.concatenate(pts), size=(1800, 600))
