"""The artist's preview: the target texture and the predicted result side by
side, per pattern pixel, with a colour-difference map (CIE76 ΔE*ab in CIELAB)
where the stretch fades the ink.

target     the mold texture's colour where the pixel lands on the formed sheet
           (sim.mold_io.mold_colors_at at PatternResult.mold_point)
predicted  PatternResult.appearance_rgb: all print passes' ink spread over the
           stretched area (what the formed sheet shows)
This is a comparison of two pipeline outputs (display, not physics); it could
move to sim/ if the CLI wants it too.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image
from fabsim.sim import model_io
from fabsim.sim.thermoforming.mold_sdf import mold_bvh

NOTICEABLE_DELTA_E = 5.0
# what write_artist_images writes: target, predicted, the ΔE map, its statistics
ARTIST_FILES = ("artist_target.png", "artist_predicted.png", "artist_delta_e.png", "artist_delta_e.json")


def srgb_to_lab(rgb01: np.ndarray) -> np.ndarray:
    """(…,3) sRGB in [0,1] → CIELAB (D65)."""
    c = np.asarray(rgb01, dtype=np.float64)
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750],
                  [0.0193339, 0.1191920, 0.9503041]])
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883])
    e, k = 216 / 24389, 24389 / 27
    f = np.where(xyz > e, np.cbrt(xyz), (k * xyz + 16) / 116)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], axis=-1)


def delta_e76(rgb_a01: np.ndarray, rgb_b01: np.ndarray) -> np.ndarray:
    return np.linalg.norm(srgb_to_lab(rgb_a01) - srgb_to_lab(rgb_b01), axis=-1)


def artist_images(result) -> dict | None:
    """target, predicted (H,W,3 uint8), delta_e (H,W float, NaN off the mold), stats;
    None when the run has no pattern."""
    pat, mold = result.pattern, result.mold
    if pat is None or mold is None:
        return None
    on = np.asarray(pat.on_mold, bool)
    target = np.full(pat.appearance_rgb.shape, 255, np.uint8)
    de = np.full(on.shape, np.nan)
    if on.any():
        bvh = mold_bvh(mold.vertices, mold.faces)
        pts = np.ascontiguousarray(pat.mold_point[on], dtype=np.float64)
        _, face, bary, point = (np.asarray(a) for a in bvh.closest_points(pts))
        rgb, has = model_io.mold_colors_at(mold, face, bary, point)
        target[on] = np.clip(np.round(rgb * 255), 0, 255).astype(np.uint8)
        de[on] = delta_e76(rgb, pat.appearance_rgb[on] / 255.0)
        de[on] = np.where(has, de[on], np.nan)
    vals = de[np.isfinite(de)]
    stats = {"pixels": int(vals.size),
             "delta_e_mean": float(vals.mean()) if vals.size else None,
             "delta_e_p95": float(np.percentile(vals, 95)) if vals.size else None,
             "delta_e_max": float(vals.max()) if vals.size else None,
             "noticeable_fraction": float((vals > NOTICEABLE_DELTA_E).mean()) if vals.size else None}
    return {"target": target, "predicted": np.asarray(pat.appearance_rgb, np.uint8), "delta_e": de, "stats": stats}


def delta_e_rgb(de: np.ndarray, vmax: float = 20.0) -> np.ndarray:
    """ΔE as colours (magma, 0..vmax), white off the mold."""
    from matplotlib import colormaps

    t = np.clip(np.nan_to_num(de, nan=0.0) / vmax, 0, 1)
    img = (colormaps["magma"](t)[..., :3] * 255).astype(np.uint8)
    img[~np.isfinite(de)] = 255
    return img


def write_artist_images(out_dir, images: dict) -> list[str]:
    """ARTIST_FILES into out_dir from artist_images(); returns their names."""
    out = Path(out_dir)
    target, predicted, delta_e, stats = (out / name for name in ARTIST_FILES)
    Image.fromarray(images["target"]).save(target)
    Image.fromarray(images["predicted"]).save(predicted)
    Image.fromarray(delta_e_rgb(images["delta_e"])).save(delta_e)
    stats.write_text(json.dumps(images["stats"], indent=2))
    return list(ARTIST_FILES)
