"""Print output of the thermoforming pattern (thesis §4.3.3).

The formed sheet is stretched, so ink gets thinner by the area ratio A'/A;
the caller scales CMYK by it. Where that exceeds full ink the sheet is printed
more than once (`split_print_passes`). Images are written with their DPI so they
print at physical size, with the clamp rectangle drawn for alignment.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fabsim.sim.errors import InputError
from fabsim.sim.files import check_input_file, PROFILE_FILE_LIMIT


def rgb_to_cmyk(rgb: np.ndarray) -> np.ndarray:
    """Naive device CMYK from RGB.

    rgb (...,3) float in [0,1]. Returns (...,4) float in [0,1]:
    K = 1 - max(R,G,B), C = (1-R-K)/(1-K) (same for M, Y), and C=M=Y=0 for black.
    """
    rgb = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
    k = 1.0 - rgb.max(axis=-1)
    denom = 1.0 - k
    with np.errstate(divide="ignore", invalid="ignore"):
        cmy = np.where(denom[..., None] > 0, (1.0 - rgb - k[..., None]) / denom[..., None], 0.0)
    return np.concatenate([np.clip(cmy, 0.0, 1.0), k[..., None]], axis=-1)


def cmyk_to_rgb(cmyk: np.ndarray) -> np.ndarray:
    """Inverse of `rgb_to_cmyk`: R = (1-C)(1-K) etc. (...,4) -> (...,3) float in [0,1]."""
    cmyk = np.clip(np.asarray(cmyk, dtype=np.float64), 0.0, 1.0)
    return (1.0 - cmyk[..., :3]) * (1.0 - cmyk[..., 3:4])


def open_cmyk_profile(icc_path: str | Path):
    """The ICC output profile at `icc_path` (ImageCms profile), checked to be a
    readable CMYK profile; InputError naming the file otherwise. Called before a
    run starts, so a bad --icc stops it at once, not after the simulation."""
    from PIL import ImageCms

    p = check_input_file(icc_path, "ICC profile", PROFILE_FILE_LIMIT)
    try:
        prof = ImageCms.getOpenProfile(str(p))
    except (ImageCms.PyCMSError, OSError, ValueError) as exc:
        raise InputError(p, f"not a readable ICC profile ({exc})") from None
    space = prof.profile.xcolor_space.strip()
    if space != "CMYK":
        raise InputError(p, f"ICC profile is for {space or 'an unknown colour space'}, a CMYK printer profile is needed")
    return prof


def rgb_to_cmyk_icc(rgb_uint8: np.ndarray, icc_path: str | Path) -> np.ndarray:
    """Colour-managed sRGB -> printer CMYK through an ICC output profile.

    rgb_uint8 (H,W,3) uint8 sRGB; icc_path a CMYK output profile (.icc/.icm).
    Perceptual intent. Returns (H,W,4) uint8, 255 = full ink.
    Raises InputError naming the profile if it is unreadable or not CMYK.
    """
    from PIL import Image, ImageCms

    p = Path(icc_path)
    prof = open_cmyk_profile(p)
    rgb = np.ascontiguousarray(np.asarray(rgb_uint8, dtype=np.uint8))
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb_uint8 must be (H,W,3), got {rgb.shape}")
    try:
        xf = ImageCms.buildTransform(
            ImageCms.createProfile("sRGB"), prof, "RGB", "CMYK",
            renderingIntent=ImageCms.Intent.PERCEPTUAL,
        )
        out = ImageCms.applyTransform(Image.fromarray(rgb, "RGB"), xf)
    except ImageCms.PyCMSError as exc:
        raise InputError(p, f"ICC profile cannot convert sRGB to CMYK ({exc})") from None
    return np.asarray(out, dtype=np.uint8).reshape(rgb.shape[0], rgb.shape[1], 4)


def split_print_passes(cmyk: np.ndarray) -> list[np.ndarray]:
    """Split ink amounts above 1 (after the area-ratio correction) into passes.

    cmyk (...,4) float >= 0, possibly > 1. Pass k (1-based) prints
    clip(c - (k-1), 0, 1); the passes sum to the input exactly. At least one pass.
    """
    c = np.asarray(cmyk, dtype=np.float64)
    if c.size and not np.all(np.isfinite(c)):
        raise ValueError("ink amounts must be finite")
    if c.size and c.min() < 0:
        raise ValueError("ink amounts must be >= 0")
    n = max(1, int(np.ceil(c.max()))) if c.size else 1
    return [np.clip(c - k, 0.0, 1.0) for k in range(n)]


def write_pattern_png(path: str | Path, rgb: np.ndarray, dpi: float) -> None:
    """Write an RGB uint8 (H,W,3) image as PNG with its DPI in pHYs (prints at physical size)."""
    from PIL import Image

    rgb = np.ascontiguousarray(np.asarray(rgb, dtype=np.uint8))
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H,W,3), got {rgb.shape}")
    if not dpi > 0:
        raise ValueError("dpi must be positive")
    Image.fromarray(rgb, "RGB").save(str(path), format="PNG", dpi=(float(dpi), float(dpi)))


def write_pattern_tiff_cmyk(path: str | Path, cmyk: np.ndarray, dpi: float) -> None:
    """Write a CMYK uint8 (H,W,4) image (255 = full ink) as LZW TIFF with its DPI."""
    from PIL import Image

    cmyk = np.ascontiguousarray(np.asarray(cmyk, dtype=np.uint8))
    if cmyk.ndim != 3 or cmyk.shape[2] != 4:
        raise ValueError(f"cmyk must be (H,W,4), got {cmyk.shape}")
    if not dpi > 0:
        raise ValueError("dpi must be positive")
    Image.fromarray(cmyk, "CMYK").save(str(path), format="TIFF", dpi=(float(dpi), float(dpi)), compression="tiff_lzw")


def draw_clamp_rectangle(image: np.ndarray, rect_px, width_px: int) -> np.ndarray:
    """Return a copy of `image` with the clamp rectangle drawn in black.

    image    (H,W,3) RGB (black = 0) or (H,W,4) CMYK (black = K full, CMY 0),
             uint8 or float in [0,1]
    rect_px  (x0, y0, x1, y1) pixel bounds, half-open: columns x0..x1-1, rows y0..y1-1
    width_px line width, drawn inside the rectangle; parts off the image are clipped
    """
    img = np.array(image, copy=True)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ValueError(f"image must be (H,W,3) or (H,W,4), got {img.shape}")
    full = 255 if np.issubdtype(img.dtype, np.integer) else 1.0
    black = np.zeros(img.shape[2], dtype=img.dtype)
    if img.shape[2] == 4:
        black[3] = full
    x0, y0, x1, y1 = (int(round(t)) for t in rect_px)
    w = max(1, int(width_px))
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"empty rectangle {rect_px}")
    h_img, w_img = img.shape[:2]

    def fill(ya, yb, xa, xb):
        ya, yb = max(ya, 0), min(yb, h_img)
        xa, xb = max(xa, 0), min(xb, w_img)
        if ya < yb and xa < xb:
            img[ya:yb, xa:xb] = black

    fill(y0, min(y0 + w, y1), x0, x1)  # top
    fill(max(y1 - w, y0), y1, x0, x1)  # bottom
    fill(y0, y1, x0, min(x0 + w, x1))  # left
    fill(y0, y1, max(x1 - w, x0), x1)  # right
    return img
