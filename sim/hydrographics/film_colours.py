"""The pattern's colours (thesis §3.3.6, §3.3.4): the printer pixel grid over the
film, the colour each pixel takes from where its film landed on the model, the
model's own per-vertex colours, and the ink thickness the pattern gives the film.

Pixels: a PixelGrid (sim/hydrographics/pixel_map.py) in core order (row 0 =
smallest y); images are returned in image order (row 0 = largest y). Colours
uint8 RGB, or [0,1] floats where said; CMYK is plain (K = 1 - max(R,G,B)).
"""
from __future__ import annotations

import numpy as np

from fabsim import _core

from fabsim.sim import model_io
from fabsim.sim.hydrographics.film import FilmFrame
from fabsim.sim.hydrographics.pixel_map import LANDED, PixelGrid
from fabsim.sim.pattern_image import cmyk_to_rgb, rgb_to_cmyk

MM_PER_INCH = 25.4
# ink thickness per unit of total ink t = C+M+Y+K (§3.3.4)
INK_MM_PER_UNIT = 0.05


def pixel_grid(frame: FilmFrame, dpi: int) -> PixelGrid:
    """The printer pixels over the film frame at `dpi`, centred on the film centre."""
    px = MM_PER_INCH / float(dpi)
    cols = int(round(frame.width_mm / px))
    rows = int(round(frame.height_mm / px))
    return PixelGrid(rows, cols, px, (-0.5 * cols * px, -0.5 * rows * px))


def pattern_colours(mold, res, grid: PixelGrid, colour_weight=None) -> tuple[np.ndarray, np.ndarray]:
    """The pattern of one pass `res` (its per-pixel status, face, bary, point):
    (rows,cols,3) uint8 RGB in image order (row 0 = largest y;
    white where nothing lands) and the (n_px,) has-colour mask (core order).
    colour_weight(face (k,), bary (k,3)) -> (k,) in [0,1]: multi-immersion's
    hook (sim/hydrographics/multi_immersion.py, eq 3.7): the colour printed is w·c + (1 - w)·white
    in CMYK; None (single immersion): w = 1."""
    n = len(res.status)
    img = np.full((n, 3), 255, dtype=np.uint8)
    has = np.zeros(n, dtype=bool)
    li = np.flatnonzero(res.status == LANDED)
    if len(li):
        hc = ~mold.capped_faces[res.face[li]]
        if mold.colour_source == "uv-texture" and mold.projection is None:
            # (a mold simplified for the physics takes its colour from the full mesh)
            cmold, cface, cbary = model_io.full_resolution_site(mold, res.face[li], res.bary[li], res.point[li])
            hc &= ~cmold.capped_faces[cface]
            c = np.asarray(_core.film_texture_colours(cface.astype(np.int32), np.ascontiguousarray(cbary),
                                                      cmold.corner_uv,
                                                      np.ascontiguousarray(cmold.texture, dtype=np.uint8)))
        else:
            c, hc2 = model_io.mold_colors_at(mold, res.face[li], res.bary[li], res.point[li])
            hc &= hc2
            c = np.clip(np.round(c * 255), 0, 255).astype(np.uint8)
        if colour_weight is not None:  # multi-immersion hook (additive; None leaves the pattern as it was)
            w = np.clip(np.asarray(colour_weight(res.face[li], res.bary[li]), dtype=np.float64), 0.0, 1.0)
            cm = rgb_to_cmyk(c.astype(np.float64) / 255.0) * w[:, None]
            c = np.clip(np.round(cmyk_to_rgb(cm) * 255), 0, 255).astype(np.uint8)
        img[li[hc]] = c[hc]
        has[li] = hc
    return img.reshape(grid.rows, grid.cols, 3)[::-1].copy(), has


def model_vertex_colours(mold) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex texture colours (n,3) in [0,1] and has-colour mask."""
    nv = len(mold.vertices)
    f = mold.faces
    vf = np.empty(nv, dtype=np.int64)
    vc = np.empty(nv, dtype=np.int64)
    vf[f.reshape(-1)] = np.repeat(np.arange(len(f)), 3)
    vc[f.reshape(-1)] = np.tile(np.arange(3), len(f))
    bary = np.zeros((nv, 3))
    bary[np.arange(nv), vc] = 1.0
    return model_io.mold_colors_at(mold, vf, bary, mold.vertices)


def ink_thickness_field(pattern_rgb: np.ndarray, grid: PixelGrid, base_mm: float):
    """h0(x) = base + 0.05·t mm (§3.3.4), t = C+M+Y+K of the pattern pixel at film
    point x (nearest pixel; outside the pattern: base). Returns (callable, stats)."""
    cmyk = rgb_to_cmyk(pattern_rgb[::-1].astype(np.float64) / 255.0)  # back to core row order
    t = cmyk.sum(axis=2)
    h = base_mm + INK_MM_PER_UNIT * t

    def h0_at(xy):
        xy = np.asarray(xy, dtype=np.float64)
        c = np.floor((xy[:, 0] - grid.origin[0]) / grid.px).astype(np.int64)
        r = np.floor((xy[:, 1] - grid.origin[1]) / grid.px).astype(np.int64)
        ok = (c >= 0) & (c < grid.cols) & (r >= 0) & (r < grid.rows)
        out = np.full(len(xy), base_mm)
        out[ok] = h[r[ok], c[ok]]
        return out

    return h0_at, {"ink_total_max": float(t.max()), "ink_total_mean": float(t.mean()),
                   "delta_h_max_mm": float(INK_MM_PER_UNIT * t.max()), "blank": bool(t.max() <= 1e-9)}
