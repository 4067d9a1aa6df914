"""The pre-distorted print of thermoforming (thesis §4.3.3).

For every printer pixel of the flat sheet: its triangle and barycentric
coordinates → the same point on the formed sheet → the closest point on the
mold → the texture colour there. Colour correction: the ink spreads over the
formed area, so CMYK is scaled by A'/A (formed over flat area); where that
exceeds full ink, the print needs more passes (split_print_passes).

Image convention: row 0 is the far edge (largest y) seen from above, column 0
the smallest x, so the printed sheet laid face-up on the clamp matches the
simulation. `mirror` flips columns for a decal applied face down.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fabsim import _core

from fabsim.sim import model_io
from fabsim.sim import pattern_image
from fabsim.sim.thermoforming.sheet_forming import triangle_areas
from fabsim.sim.thermoforming.sheet_mesh import SheetMesh, triangle_areas_mm2

MM_PER_INCH = 25.4


@dataclass
class PatternResult:
    passes_cmyk: list[np.ndarray]     # each (H, W, 4) float in [0, 1], image orientation
    rgb_preview: np.ndarray           # (H, W, 3) uint8 of pass 1 (what pattern.png shows)
    appearance_rgb: np.ndarray        # (H, W, 3) uint8: colour on the formed sheet, all passes, diluted
    mold_point: np.ndarray            # (H, W, 3) mm, closest mold point per pixel (NaN: not on the mold)
    on_mold: np.ndarray               # (H, W) bool
    pixel_mm: float
    width: int
    height: int
    origin_xy: tuple[float, float]    # flat-sheet xy of the image's lower-left corner
    stats: dict


def pixel_grid(sheet_size_mm: float, dpi: int) -> tuple[float, int, tuple[float, float]]:
    """Pixel size (mm), pixels per side, and the lower-left corner of a square print."""
    px = MM_PER_INCH / float(dpi)
    n = int(round(sheet_size_mm / px))
    half = 0.5 * n * px
    return px, n, (-half, -half)


def compute_pattern(sheet: SheetMesh, x_formed: np.ndarray, mold: "model_io.MoldMesh", bvh,
                    thickness_mm: float, sheet_size_mm: float, work_area_mm: float, dpi: int,
                    icc_path: str | None = None, mirror: bool = False, contact_tol_mm: float | None = None,
                    line_width_mm: float = 0.3, max_passes: int = 4) -> PatternResult:
    px, n, origin = pixel_grid(sheet_size_mm, dpi)
    faces = np.ascontiguousarray(sheet.faces, dtype=np.int32)
    tri, bary = _core.locate_pixels(np.ascontiguousarray(sheet.rest_xy, dtype=np.float64), faces,
                                    np.asarray(origin, dtype=np.float64), px, n, n)
    tri = np.asarray(tri)
    bary = np.asarray(bary)
    inside = tri >= 0
    tri_in = np.ascontiguousarray(tri[inside], dtype=np.int32)
    bary_in = np.ascontiguousarray(bary[inside], dtype=np.float64)
    p_formed = np.asarray(_core.interpolate_on_triangles(np.ascontiguousarray(x_formed, dtype=np.float64), faces,
                                                         tri_in, bary_in))
    dist, mface, mbary, mpoint = bvh.closest_points(np.ascontiguousarray(p_formed))
    dist, mface, mbary, mpoint = (np.asarray(a) for a in (dist, mface, mbary, mpoint))
    # a pixel is on the mold when the formed sheet lies on it: the sheet's
    # mid-surface sits h0/2 off the mold, plus the SDF's interpolation slack
    tol = thickness_mm if contact_tol_mm is None else contact_tol_mm
    rgb, has_colour = model_io.mold_colors_at(mold, mface, mbary, mpoint)
    on = (dist <= tol) & np.asarray(has_colour, bool)
    # colour correction by the area ratio A'/A of the pixel's triangle
    ratio_tri = triangle_areas(x_formed, faces) / np.maximum(np.abs(triangle_areas_mm2(sheet.rest_xy, faces)), 1e-300)
    ratio = ratio_tri[tri_in]
    if icc_path:
        rgb8 = np.clip(np.round(np.asarray(rgb) * 255), 0, 255).astype(np.uint8)
        cmyk = pattern_image.rgb_to_cmyk_icc(rgb8.reshape(-1, 1, 3), icc_path).reshape(-1, 4) / 255.0
    else:
        cmyk = pattern_image.rgb_to_cmyk(np.asarray(rgb, dtype=np.float64))
    cmyk = np.where(on[:, None], cmyk, 0.0)
    ink = cmyk * ratio[:, None]

    def to_image(values: np.ndarray, fill: float, channels: int) -> np.ndarray:
        img = np.full((n, n, channels), fill, dtype=np.float64)
        img[inside] = values.reshape(-1, channels)
        img = img[::-1]  # core row 0 is the smallest y; image row 0 is the far edge
        return img[:, ::-1] if mirror else img

    # More passes than the printer/decal can take make no sense: beyond
    # max_passes the ink is capped and the report says where colour will fade.
    over = (ink > max_passes + 1e-9).any(axis=1)
    ink_img = to_image(np.minimum(ink, float(max_passes)), 0.0, 4)
    passes = pattern_image.split_print_passes(ink_img)
    # alignment rectangle: the clamp's inner edge (§4.5.1), drawn on every pass
    half_w = 0.5 * work_area_mm
    c0 = int(round((-half_w - origin[0]) / px))
    c1 = int(round((half_w - origin[0]) / px)) - 1
    lw = max(1, int(round(line_width_mm / px)))
    passes = [_draw_rect_cmyk(p, (c0, c0, c1, c1), lw) for p in passes]
    rgb_pass1 = np.clip(np.round(pattern_image.cmyk_to_rgb(passes[0]) * 255), 0, 255).astype(np.uint8)
    # what the formed sheet shows: all passes' ink spread over A' (i.e. / ratio)
    ratio_img = to_image(ratio, 1.0, 1)[..., 0]
    total_ink = np.clip(np.sum(passes, axis=0) / np.maximum(ratio_img, 1e-12)[..., None], 0.0, 1.0)
    appearance = np.clip(np.round(pattern_image.cmyk_to_rgb(total_ink) * 255), 0, 255).astype(np.uint8)
    on_img = to_image(on.astype(np.float64), 0.0, 1)[..., 0] > 0.5
    mp = np.where(on[:, None], mpoint, np.nan)
    mold_point = to_image(mp, np.nan, 3)
    max_ink = float(ink.max()) if ink.size else 0.0
    needs = (ink > 1.0 + 1e-9).any(axis=1)
    stats = {
        "pixels": int(n * n),
        "pixel_mm": px,
        "pixels_on_sheet": int(inside.sum()),
        "pixels_coloured": int(on.sum()),
        "print_passes": len(passes),
        "needs_multiple_passes": bool(needs.any()),
        "multi_pass_pixel_fraction": float(needs.sum() / max(on.sum(), 1)),
        "max_ink_before_split": max_ink,
        "max_passes_allowed": int(max_passes),
        "ink_capped_pixel_fraction": float(over.sum() / max(on.sum(), 1)),
        "gap_to_mold_mm": {
            "mean": float(dist[on].mean()) if on.any() else None,
            "max": float(dist[on].max()) if on.any() else None,
        },
        "area_ratio_coloured": {
            "min": float(ratio[on].min()) if on.any() else None,
            "mean": float(ratio[on].mean()) if on.any() else None,
            "max": float(ratio[on].max()) if on.any() else None,
        },
        "colour_conversion": f"ICC profile {icc_path}" if icc_path else
        "plain: K = 1 - max(R,G,B), C = (1-R-K)/(1-K), M, Y likewise (no ICC profile given)",
        "mirrored": bool(mirror),
    }
    return PatternResult(passes_cmyk=passes, rgb_preview=rgb_pass1, appearance_rgb=appearance,
                         mold_point=mold_point, on_mold=on_img, pixel_mm=px, width=n, height=n,
                         origin_xy=origin, stats=stats)


def _draw_rect_cmyk(img: np.ndarray, rect: tuple[int, int, int, int], width: int) -> np.ndarray:
    """Black (K = 1) rectangle outline of `width` pixels, inside rect (x0, y0, x1, y1)."""
    out = img.copy()
    x0, y0, x1, y1 = rect
    h, w = out.shape[:2]
    x0, y0 = max(0, x0), max(0, y0)
    x1, y1 = min(w - 1, x1), min(h - 1, y1)
    black = np.array([0.0, 0.0, 0.0, 1.0])
    out[y0:y0 + width, x0:x1 + 1] = black
    out[y1 - width + 1:y1 + 1, x0:x1 + 1] = black
    out[y0:y1 + 1, x0:x0 + width] = black
    out[y0:y1 + 1, x1 - width + 1:x1 + 1] = black
    return out


def pattern_difference_mm(a: PatternResult, b: PatternResult) -> dict:
    """How far the pattern moved between two runs: per pixel, the distance
    between the mold points it lands on (mm), over pixels on the mold in both."""
    if a.mold_point.shape != b.mold_point.shape:
        raise ValueError("patterns differ in size; compare runs at the same DPI and sheet size")
    both = a.on_mold & b.on_mold
    d = np.linalg.norm(a.mold_point[both] - b.mold_point[both], axis=1)
    return {"mean_mm": float(d.mean()) if d.size else None,
            "p95_mm": float(np.percentile(d, 95)) if d.size else None,
            "max_mm": float(d.max()) if d.size else None,
            "pixels": int(both.sum())}
