"""The side-by-side image of a bake (sim/appearance_bake.py): target texture |
predicted appearance | ΔE00 map with its colour bar, in the model's texture space,
and the predicted texture on its own. Both pipelines write them (side_by_side.png,
predicted_texture.png); the GUI's artist preview shows side_by_side.png.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

# the ΔE00 map's scale: magma from 0 (black, no difference) to DELTA_E_MAP_MAX and above
DELTA_E_MAP_MAX = 20.0
DELTA_E_TICKS = (0, 2, 5, 10, 20)
# each panel's longest side at most (the bake itself keeps full resolution)
PANEL_MAX_PX = 1024
OFF_MODEL_RGB = (200, 200, 200)   # no texel of the model there (the bake's background)
NOT_REACHED_RGB = (120, 170, 230)  # on the model, but no colour arrived (ΔE map)
BAND_PX, BAR_PX, GAP_PX = 30, 22, 10
FONT_PX = 18


def delta_e_rgb(de: np.ndarray, vmax: float = DELTA_E_MAP_MAX) -> np.ndarray:
    """ΔE values (H,W) as (H,W,3) uint8 colours (magma, 0..vmax); NaN white."""
    from matplotlib import colormaps  # (lazily: the command line's start-up does not pay for matplotlib)

    d = np.asarray(de, dtype=np.float64)
    t = np.clip(np.nan_to_num(d, nan=0.0) / vmax, 0, 1)
    img = (colormaps["magma"](t)[..., :3] * 255).astype(np.uint8)
    img[~np.isfinite(d)] = 255
    return img


def delta_e_map(bake) -> np.ndarray:
    """The bake's ΔE00 map (H,W,3) uint8: magma where compared, NOT_REACHED_RGB on
    the model where nothing arrived, OFF_MODEL_RGB off it."""
    img = delta_e_rgb(bake.delta_e)
    img[~bake.on_model] = OFF_MODEL_RGB
    img[bake.on_model & ~bake.reached] = NOT_REACHED_RGB
    return img


def _panel(rgb: np.ndarray) -> Image.Image:
    im = Image.fromarray(np.ascontiguousarray(rgb))
    k = max(im.size) / PANEL_MAX_PX
    return im if k <= 1 else im.resize((max(1, round(im.width / k)), max(1, round(im.height / k))), Image.BOX)


def _font():
    """Pillow's own scalable font (no font file of ours)."""
    return ImageFont.load_default(size=FONT_PX)


def _colour_bar(draw: ImageDraw.ImageDraw, x: int, y: int, height: int) -> None:
    """A vertical ΔE00 scale at (x, y), 0 at the bottom, ticks DELTA_E_TICKS."""
    values = np.linspace(DELTA_E_MAP_MAX, 0.0, max(2, height))
    bar = delta_e_rgb(values[:, None])
    for r in range(len(values)):
        draw.line([(x, y + r), (x + BAR_PX, y + r)], fill=tuple(int(c) for c in bar[r, 0]))
    for tick in DELTA_E_TICKS:
        ty = y + int(round((1 - tick / DELTA_E_MAP_MAX) * (height - 1)))
        draw.line([(x + BAR_PX, ty), (x + BAR_PX + 4, ty)], fill=(0, 0, 0))
        draw.text((x + BAR_PX + 6, ty - FONT_PX // 2), f"{tick:g}" + ("+" if tick == DELTA_E_MAP_MAX else ""),
                  fill=(0, 0, 0), font=_font())


def side_by_side(bake, title: str) -> Image.Image:
    """target | predicted | ΔE00 map (+ colour bar and legend), a title band above
    and the ΔE figures below."""
    panels = [_panel(bake.target), _panel(bake.predicted), _panel(delta_e_map(bake))]
    pw, ph = panels[0].size
    legend_w = 210
    width = 3 * pw + 4 * GAP_PX + legend_w
    out = Image.new("RGB", (width, ph + 3 * BAND_PX), "white")
    d = ImageDraw.Draw(out)
    font = _font()
    d.text((GAP_PX, 5), title, fill=(0, 0, 0), font=font)
    captions = ("target texture", "predicted appearance", "dE00 (CIEDE2000)")
    for n, (p, cap) in enumerate(zip(panels, captions)):
        x = GAP_PX + n * (pw + GAP_PX)
        out.paste(p, (x, 2 * BAND_PX))
        d.text((x, BAND_PX + 5), cap, fill=(0, 0, 0), font=font)
    bx = GAP_PX + 3 * (pw + GAP_PX)
    _colour_bar(d, bx, 2 * BAND_PX, ph // 2)
    for k, (rgb, label) in enumerate(((NOT_REACHED_RGB, "not reached"), (OFF_MODEL_RGB, "off the model"))):
        y = 2 * BAND_PX + ph // 2 + 20 + (FONT_PX + 8) * k
        d.rectangle([bx, y, bx + FONT_PX, y + FONT_PX], fill=rgb, outline=(0, 0, 0))
        d.text((bx + FONT_PX + 6, y), label, fill=(0, 0, 0), font=font)
    d.text((GAP_PX, 2 * BAND_PX + ph + 5), stats_line(bake.stats), fill=(0, 0, 0), font=font)
    return out


def stats_line(stats: dict) -> str:
    """One line of the bake's ΔE00 figures (the report's `appearance` section)."""
    de = stats["delta_e"]
    w, h = stats["bake_texels"]
    if de["mean"] is None:
        return f"{w}x{h} texels; no texel was reached"
    return (f"{w}x{h} texels, {100 * stats['reached_fraction']:.1f} % of the model's reached; dE00 mean "
            f"{de['mean']:.2f}, median {de['median']:.2f}, 95 % {de['p95']:.2f}, max {de['max']:.1f}; "
            f"{100 * de['share_above_2']:.1f} % above 2, {100 * de['share_above_5']:.1f} % above 5")


def write_appearance_images(out_dir, bake, title: str) -> list[str]:
    """side_by_side.png and predicted_texture.png into out_dir; returns their names."""
    out = Path(out_dir)
    side_by_side(bake, title).save(out / "side_by_side.png")
    Image.fromarray(np.ascontiguousarray(bake.predicted)).save(out / "predicted_texture.png")
    return ["side_by_side.png", "predicted_texture.png"]
