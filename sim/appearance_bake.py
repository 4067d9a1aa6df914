"""The predicted appearance baked per texel into the model's texture space.

Both pipelines end with colour carried onto the object: hydrographics by film
pixels that landed on it (pixel map φ, thesis §3.3.6), thermoforming by pattern
pixels of the formed sheet lying on the mold (§4.3.3). Each carries a colour to
a surface point. Baking turns those samples into an image in the model's own
texture space, at the texture's resolution, so the artist sees the print at
print resolution and compares it texel by texel with the target texture:

1. texel map: every texel centre of the texture is located in its UV triangle
   (core `locate_pixels`, the same rasteriser as the sheet's pattern pixels),
   and that barycentric point is taken on the surface (core
   `interpolate_on_triangles`). A model without UVs and texture (vertex colours,
   a top projection, none) gets a face atlas instead: two faces per square cell
   of ATLAS_CELL_TEXELS texels, so the bake is still finer than the mesh.
2. target: the model's colour at each texel's surface point (model_io.mold_colors_at).
3. predicted: the colour of the nearest carried sample within reach_mm (scipy
   cKDTree, nearest neighbour); a texel no sample reaches is 'not reached'.
4. ΔE00 per texel (sim/colour_difference.py) where both exist.

Images are in image order (row 0 = v = 1, the OBJ convention of MoldMesh.corner_uv).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from fabsim import _core
from fabsim.sim import model_io
from fabsim.sim.colour_difference import delta_e_srgb, delta_e_stats

# the most texels baked: a larger texture is baked at a reduced resolution (and said so)
MAX_TEXELS = 2048 * 2048
# face atlas: its side at most (above 2 million faces, cells of 2 texels make it larger),
# and the texels along one square cell
ATLAS_MAX_SIDE = 2048
ATLAS_CELL_TEXELS = (2, 16)
# a texel takes the colour of the nearest sample within this distance; beyond,
# it is not reached. 1 mm is several landed pixels even where the film or sheet
# is stretched 5x at 300 dpi, and thinner than the features of a 60 mm model
REACH_MM = 1.0
# the predicted colour of a texel on the model that nothing reached: the bare object, dark grey
UNREACHED_RGB = (89, 89, 97)
UV_SOURCE_MODEL = "model UVs and texture"
UV_SOURCE_ATLAS = "face atlas (the model has no UV texture)"


@dataclass
class TexelMap:
    """Where every texel of the bake lies on the surface.

    mold       the MoldMesh the colours come from (the full-resolution one)
    corner_uv  (m,3,2) the UVs of mold.faces used (the model's, or the face atlas')
    face       (H,W) int32 face of mold.faces per texel centre, -1: no triangle
    bary       (H,W,3) barycentrics in that face (0 where face is -1)
    point      (H,W,3) mm the surface point (NaN where face is -1)
    uv_source  UV_SOURCE_MODEL or UV_SOURCE_ATLAS
    reduced_from  (H,W) of the texture when it was baked at a lower resolution, else None
    """

    mold: model_io.MoldMesh
    corner_uv: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    point: np.ndarray
    uv_source: str
    reduced_from: tuple | None = None


@dataclass
class AppearanceBake:
    """target, predicted (H,W,3) uint8 (light grey off the model; predicted
    UNREACHED_RGB where nothing reached),
    delta_e (H,W) ΔE00 (NaN where either is missing), on_model / reached (H,W) bool,
    the TexelMap and the report section (stats)."""

    target: np.ndarray
    predicted: np.ndarray
    delta_e: np.ndarray
    on_model: np.ndarray
    reached: np.ndarray
    texels: TexelMap
    stats: dict


def face_atlas_uv(n_faces: int, max_side: int = ATLAS_MAX_SIDE) -> tuple[np.ndarray, int]:
    """Per-face charts: face 2k the lower-left, face 2k+1 the upper-right half of
    square cell k (row-major from the bottom). Returns (corner_uv (n,3,2) in [0,1],
    v = 1 at image row 0, and the atlas side in texels)."""
    cells_per_side = max(1, math.ceil(math.sqrt(math.ceil(n_faces / 2))))
    t = int(np.clip(max_side // cells_per_side, *ATLAS_CELL_TEXELS))
    side = cells_per_side * t
    k = np.arange(n_faces)
    cell = k // 2
    x0, y0 = (cell % cells_per_side) * t, (cell // cells_per_side) * t
    x1, y1 = x0 + t, y0 + t
    lower = np.stack([np.c_[x0, y0], np.c_[x1, y0], np.c_[x0, y1]], axis=1)
    upper = np.stack([np.c_[x1, y0], np.c_[x1, y1], np.c_[x0, y1]], axis=1)
    corners = np.where((k % 2 == 0)[:, None, None], lower, upper).astype(np.float64)
    return corners / side, side


def _bake_size(mold: model_io.MoldMesh) -> tuple[np.ndarray, int, int, str, tuple | None]:
    """(corner_uv, width, height, uv_source, reduced_from) of the bake of `mold`."""
    if mold.corner_uv is not None and mold.texture is not None and mold.projection is None:
        h, w = mold.texture.shape[:2]
        k = max(1.0, math.sqrt(h * w / MAX_TEXELS))
        bw, bh = max(1, int(w / k)), max(1, int(h / k))
        return mold.corner_uv, bw, bh, UV_SOURCE_MODEL, ((h, w) if k > 1.0 else None)
    uv, side = face_atlas_uv(len(mold.faces))
    return uv, side, side, UV_SOURCE_ATLAS, None


def texel_map(mold: model_io.MoldMesh) -> TexelMap:
    """The texel map of `mold` (its full-resolution mesh when it was simplified for
    the physics): see the module doc, step 1. UVs outside [0,1] (a tiled texture)
    fall outside the image and are not baked."""
    cm = mold.full if mold.full is not None else mold
    uv, w, h, source, reduced = _bake_size(cm)
    m = len(cm.faces)
    corners = np.ascontiguousarray((uv * np.array([w, h], dtype=np.float64)).reshape(-1, 2))
    tri, bary = _core.locate_pixels(corners, np.arange(3 * m, dtype=np.int32).reshape(m, 3), (0.0, 0.0), 1.0, w, h)
    tri = np.ascontiguousarray(np.asarray(tri)[::-1])  # core rows from v = 0; images from v = 1
    bary = np.ascontiguousarray(np.asarray(bary)[::-1])
    point = np.asarray(_core.interpolate_on_triangles(np.ascontiguousarray(cm.vertices, dtype=np.float64),
                                                      np.ascontiguousarray(cm.faces, dtype=np.int32), tri, bary))
    return TexelMap(cm, np.asarray(uv, dtype=np.float64), tri, bary, point, source, reduced)


def carry_to_texels(tm: TexelMap, sample_points: np.ndarray, sample_rgb01: np.ndarray,
                    reach_mm: float = REACH_MM, workers: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The colour of the nearest sample within reach_mm at every texel on the model.

    sample_points (k,3) mm surface points colour was carried to, sample_rgb01 (k,3)
    in [0,1] their colours. Returns (rgb (H,W,3) float64, NaN where not reached;
    reached (H,W) bool)."""
    h, w = tm.face.shape
    rgb = np.full((h, w, 3), np.nan)
    reached = np.zeros((h, w), dtype=bool)
    on = tm.face >= 0
    pts = np.asarray(sample_points, dtype=np.float64).reshape(-1, 3)
    ok = np.all(np.isfinite(pts), axis=1)
    if not on.any() or not ok.any():
        return rgb, reached
    tree = cKDTree(pts[ok])
    d, i = tree.query(tm.point[on], distance_upper_bound=float(reach_mm), workers=workers)
    hit = np.isfinite(d)
    col = np.full((int(on.sum()), 3), np.nan)
    col[hit] = np.asarray(sample_rgb01, dtype=np.float64).reshape(-1, 3)[ok][i[hit]]
    rgb[on] = col
    reached[on] = hit
    return rgb, reached


def _to_uint8(rgb01: np.ndarray, where: np.ndarray, background: int) -> np.ndarray:
    out = np.full(rgb01.shape, background, dtype=np.uint8)
    out[where] = np.clip(np.round(rgb01[where] * 255.0), 0, 255).astype(np.uint8)
    return out


def bake_appearance(mold: model_io.MoldMesh, sample_points: np.ndarray, sample_rgb01: np.ndarray,
                    reach_mm: float = REACH_MM, workers: int = 1) -> AppearanceBake:
    """Bake carried colour samples (see carry_to_texels) into `mold`'s texture space
    and compare them with its own colours. The stats (the report's `appearance`):
    bake size and source, texel counts, the reached share, ΔE00 statistics
    (colour_difference.delta_e_stats) and the seconds the bake took."""
    t0 = time.perf_counter()
    tm = texel_map(mold)
    h, w = tm.face.shape
    on = tm.face >= 0
    target = np.full((h, w, 3), np.nan)
    has = np.zeros((h, w), dtype=bool)
    if on.any():
        rgb, ok = model_io.mold_colors_at(tm.mold, tm.face[on], tm.bary[on], tm.point[on])
        target[on] = rgb
        has[on] = ok
    predicted, reached = carry_to_texels(tm, sample_points, sample_rgb01, reach_mm, workers)
    both = has & reached
    de = np.full((h, w), np.nan)
    de[both] = delta_e_srgb(target[both], predicted[both])
    n_on = int(has.sum())
    stats = {"bake_texels": [int(w), int(h)], "uv_source": tm.uv_source,
             "texture_texels": None if tm.reduced_from is None else [int(tm.reduced_from[1]), int(tm.reduced_from[0])],
             "texels_on_model": n_on, "texels_reached": int(both.sum()),
             "reached_fraction": float(both.sum() / n_on) if n_on else None, "reach_mm": float(reach_mm),
             "delta_e_metric": "CIEDE2000 (colour-science), sRGB under D65, over the texels reached",
             "delta_e": delta_e_stats(de), "bake_s": time.perf_counter() - t0}
    pred8 = _to_uint8(predicted, both, 200)
    pred8[has & ~both] = UNREACHED_RGB
    return AppearanceBake(target=_to_uint8(target, has, 200), predicted=pred8, delta_e=de, on_model=has, reached=both, texels=tm, stats=stats)


def bake_notes(stats: dict) -> list[str]:
    """The limitations of a bake, for the report's warnings."""
    notes = []
    if stats["texture_texels"] is not None:
        tw, th = stats["texture_texels"]
        bw, bh = stats["bake_texels"]
        notes.append(f"the appearance is baked at {bw}x{bh} texels, below the texture's {tw}x{th} "
                     f"(at most {MAX_TEXELS} texels)")
    if stats["uv_source"] == UV_SOURCE_ATLAS:
        notes.append("the model has no UV texture: the appearance is baked into a face atlas (two faces per square "
                     "cell), so side_by_side.png shows texture space that is not the model's own")
    return notes
